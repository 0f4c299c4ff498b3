; node.asm -- routines every impctl node firmware shares (bring-up and axis).
;
; They use the RAM names both firmwares define: node_id, tick_flag, in_tick, tick_count,
; overruns, ping_pending, tx_buf, r_crc (the last committed set's SET_CRC); and FW_VERSION.

; ---------------------------------------------------------------------------------------------
; isr_timer -- control-rate timer interrupt: ask the main loop for a tick, counting an overrun
; when the previous request is still unserved or the previous tick still runs (in_tick).
;   clobbers: nothing;  T-states: 88 (+31 on an overrun), RETI included
; ---------------------------------------------------------------------------------------------
isr_timer:
        push af
        ld a, (tick_flag)
        or a
        jr nz, isr_timer_over
        ld a, (in_tick)
        or a
        jr z, isr_timer_set
isr_timer_over:
        ld a, (overruns)
        inc a
        ld (overruns), a
isr_timer_set:
        ld a, 1
        ld (tick_flag), a
        pop af
        ei
        reti

; ---------------------------------------------------------------------------------------------
; answer_ping -- queue PONG_<node> (node, firmware version, tick count) if a PING for this
; node arrived since the last tick.
;   in: ping_pending;  out: ping_pending = 0;  clobbers: AF, BC, DE, HL
; ---------------------------------------------------------------------------------------------
answer_ping:
        ld a, (ping_pending)
        or a
        ret z
        xor a
        ld (ping_pending), a
        ld a, (node_id)
        ld (tx_buf + OFS_PONG_NODE), a
        ld a, FW_VERSION
        ld (tx_buf + OFS_PONG_FW_VERSION), a
        ld a, (tick_count)
        ld (tx_buf + OFS_PONG_TICK), a
        ld a, (r_crc)                   ; the last committed set's SET_CRC
        ld (tx_buf + OFS_PONG_SET_CRC), a
        ld hl, ID_PONG_BASE
        call node_id_plus
        ld b, DLC_PONG
        jp can_send

; ---------------------------------------------------------------------------------------------
; take_ping -- the PING at the head of the RX FIFO: note it if it is a data frame of DLC_PING
; addressed to this node or to every node (TARGET 0).
;   in:       C = DLC as the controller reads it (bit 7 set: a remote frame, never taken)
;   out:      ping_pending = 1 when taken;  clobbers: AF, HL
; ---------------------------------------------------------------------------------------------
take_ping:
        ld a, c
        cp DLC_PING
        ret nz
        in a, (PORT_CAN_RX_DATA + OFS_PING_TARGET)
        or a
        jr z, tp_ours
        ld hl, node_id
        cp (hl)
        ret nz
tp_ours:
        ld a, 1
        ld (ping_pending), a
        ret

; ---------------------------------------------------------------------------------------------
; node_id_plus -- identifier of this node's member of a message family.
;   in:       HL = family base identifier
;   out:      HL = base + node_id
;   clobbers: AF, DE
;   T-states: 35
; ---------------------------------------------------------------------------------------------
node_id_plus:
        ld a, (node_id)
        ld e, a
        ld d, 0
        add hl, de
        ret

; ---------------------------------------------------------------------------------------------
; VECTOR_TABLE -- the IM 2 vector table in the ROM's last page (VECTOR_PAGE, which init loads
; into I): isr_timer, isr_can_rx and isr_can_tx, which every node firmware defines.
; ---------------------------------------------------------------------------------------------
VECTOR_TABLE MACRO
        ORG VECTOR_PAGE * 256 + VEC_TIMER
        DW isr_timer
        ORG VECTOR_PAGE * 256 + VEC_CAN_RX
        DW isr_can_rx
        ORG VECTOR_PAGE * 256 + VEC_CAN_TX
        DW isr_can_tx
        ENDM
