; can.asm -- CAN controller routines shared by every impctl firmware.
;
; The controller (see impctl.firmware.hardware) has a single TX buffer: identifier, DLC and up
; to eight data bytes at consecutive ports, queued by CAN_CMD_TX_SEND. TX_BUSY stays set while
; the frame waits for, and occupies, the bus.

; ---------------------------------------------------------------------------------------------
; CAN_SEND_FIXED name, dlc -- a routine `name`: can_send for frames of one DLC known when
; assembling (the unrolled OUTIs entered at their place, no entry point to compute).
;   in: HL = identifier, data bytes at tx_buf;  out, clobbers: as can_send
;   T-states: 74 + 20 per data byte when the buffer is free at once (RET included); +38 per
;   busy poll
; ---------------------------------------------------------------------------------------------
CAN_SEND_FIXED MACRO name, dlc
        LOCAL poll, free
name:
        ld c, 0                 ; poll budget: 256
poll:
        in a, (PORT_CAN_STATUS)
        and CAN_ST_TX_BUSY
        jr z, free
        dec c
        jr nz, poll
        jp cs_drop
free:
        ld a, h
        out (PORT_CAN_TX_IDH), a
        ld a, l
        out (PORT_CAN_TX_IDL), a
        ld a, dlc
        out (PORT_CAN_TX_DLC), a
        ld hl, tx_buf
        ld c, PORT_CAN_TX_DATA
        jp cs_outs + 3 * (8 - dlc)
        ENDM

; ---------------------------------------------------------------------------------------------
; can_send -- queue one frame from tx_buf.
;   The data bytes go out by an unrolled OUTI per byte (each byte has its own port), entered
;   at the point that leaves B of them.
;   in:       HL = identifier (11 bits), B = DLC (0..8), data bytes at tx_buf
;   out:      CF clear = queued; CF set = TX buffer stayed busy for 256 polls (frame dropped,
;             tx_dropped incremented)
;   clobbers: AF, BC, HL
;   T-states: 195 + 20 per data byte when the buffer is free at once (RET included); +38
;             per busy poll
; ---------------------------------------------------------------------------------------------
can_send:
        ld c, 0                 ; poll budget: 256
cs_wait:
        in a, (PORT_CAN_STATUS)
        and CAN_ST_TX_BUSY
        jr z, cs_free
        dec c
        jr nz, cs_wait
cs_drop:
        ld hl, tx_dropped
        inc (hl)
        scf
        ret
cs_free:
        ld a, h
        out (PORT_CAN_TX_IDH), a
        ld a, l
        out (PORT_CAN_TX_IDL), a
        ld a, b
        out (PORT_CAN_TX_DLC), a
        push de
        ld a, 8
        sub b                   ; bytes to skip; each OUTI + INC C is three bytes of code
        ld e, a
        add a, a
        add a, e
        ld e, a
        ld d, 0
        ld hl, cs_outs
        add hl, de
        ex (sp), hl             ; the entry point on the stack, DE restored
        ex de, hl
        ld hl, tx_buf
        ld c, PORT_CAN_TX_DATA
        ret                     ; into cs_outs: B bytes, byte i to port PORT_CAN_TX_DATA + i
cs_outs:
        REPT 8
        outi
        inc c
        ENDM
        ld a, CAN_CMD_TX_SEND
        out (PORT_CAN_CMD), a
        or a                    ; CF clear: queued
        ret
