; rx.asm -- the CAN receive interrupt: heartbeats, the other axes' joint states and partial
; forces checked straight from the controller's ports, command frames queued for the main line
; (commands.asm), PING. Works in the alternate registers.
;   RAM owned: hb_age (reset), hb_last, hb_hist, hb_broken, activate (set), rx_pos and rx_age
;   (the others' slots), js_tick, js_bad, js_raw, rx_part (the others' slots), part_mask (set),
;   cq_buf, cq_tail, cq_count (pushed), cq_lost, ping_pending

; RX_STATE n -- the receive interrupt's JOINT_STATE_n (C = DLC): its DLC, CRC-8 read straight
;   from the controller's data ports and a TICK other than the last one taken, then
;   rx_pos[n] = POSITION, js_tick[n] = TICK, rx_age[n] = 0; else js_bad counts it (a remote
;   frame is ignored).  clobbers: AF, DE, HL (the alternate set)
RX_STATE MACRO n
        bit 7, c
        jp nz, rx_pop                   ; a remote frame: not a state, ignored
        ld a, c
        cp DLC_JOINT_STATE
        jp nz, rx_js_bad
        ld a, (crc_ids + n - 1)         ; the CRC register after the identifier
        ld d, crc_table >> 8
        ld c, PORT_CAN_RX_DATA
        REPT OFS_JOINT_STATE_CRC        ; the bytes before the CRC, from the ports through it
        in e, (c)
        CRC_STEP e
        inc c
        ENDM
        xor 0FFh
        in e, (c)
        cp e
        jp nz, rx_js_bad
        in a, (PORT_CAN_RX_DATA + OFS_JOINT_STATE_TICK)
        ld hl, js_tick + n - 1
        cp (hl)
        jp z, rx_js_bad                 ; the TICK it took last: not a new state
        ld (hl), a
        xor a
        ld (rx_age + n - 1), a
        ld hl, rx_pos + 2 * (n - 1)
        in a, (PORT_CAN_RX_DATA + OFS_JOINT_STATE_POSITION)
        ld (hl), a
        inc hl
        in a, (PORT_CAN_RX_DATA + OFS_JOINT_STATE_POSITION + 1)
        ld (hl), a
        jp rx_pop
        ENDM

; RX_PARTIAL n -- the receive interrupt's PARTIAL_n (C = DLC), checked from the controller's
;   ports as it is copied into slot n - 1 of rx_part: DLC 8, TICK of the sender's latest state
;   taken or that TICK plus the state's age (the axes tick together: a state of this tick
;   refused or lost leaves the sender's tick known), CRC-8 over (id, data 0..6, u_crc: a share
;   of another set fails). The first good one of a tick sets bit n - 1 of part_mask; the rest
;   are ignored.  clobbers: AF, BC, DE, HL (the alternate set)
RX_PARTIAL MACRO n
        LOCAL tick_ok
        ld a, c
        cp DLC_PARTIAL
        jp nz, rx_pop                   ; not a partial this firmware sent: ignored
        ld a, (part_mask)
        and 1 << (n - 1)
        jp nz, rx_pop                   ; this tick's partial of axis n is here already
        ld a, (rx_age + n - 1)
        ld b, a                         ; B = the age of the sender's state
        in a, (PORT_CAN_RX_DATA + 6)
        ld hl, js_tick + n - 1
        sub (hl)                        ; TICK - the state's TICK: 0 or the age
        jr z, tick_ok
        cp b
        jp nz, rx_pop
tick_ok:
        ld a, (crc_ids + 3 + n - 1)     ; the CRC register after PARTIAL_n's identifier
        ld hl, rx_part + 8 * (n - 1)
        ld d, crc_table >> 8
        ld c, PORT_CAN_RX_DATA
        REPT 7                          ; CRC over data 0..6, each byte into the slot
        in e, (c)
        ld (hl), e
        inc hl
        CRC_STEP e
        inc c
        ENDM
        ld hl, u_crc
        CRC_STEP (hl)
        xor 0FFh
        in e, (c)
        cp e
        jp nz, rx_pop
        ld a, (part_mask)               ; good: this tick's share of axis n
        or 1 << (n - 1)
        ld (part_mask), a
        jp rx_pop
        ENDM

; ---------------------------------------------------------------------------------------------
; isr_can_rx -- CAN receive: the frame at the head of the RX FIFO (the interrupt stays asserted
; while the FIFO holds frames, so each frame has its own entry). It works in the alternate
; registers (the main line never uses them), so it saves nothing on the stack.
;   HEARTBEAT (data frame): hb_age = 0; COUNTER into the break window; HB_ACTIVATE -> activate
;   JOINT_STATE_n (n = 1..3): its DLC, CRC-8 (read straight from the controller's data ports)
;     and a TICK other than the last one taken: rx_pos[n] = POSITION, js_tick[n], rx_age[n] = 0;
;     else js_bad counts it and the last good state stays (and ages)
;   PARTIAL_n: DLC 8, CRC-8 over (id, data 0..6, u_crc) and TICK the TICK of the sender's
;     latest state taken or that TICK plus the state's age (RX_PARTIAL): copied into slot
;     n - 1 of rx_part while it is checked; the first good one of a tick sets bit n - 1 of
;     part_mask
;   CMD record k or COMMIT (data frames): queued for cmd_step (k, DLC, data)
;   PING (DLC 1, TARGET 0 or ours): ping_pending
;   anything else, remote frames included: popped and ignored
;   clobbers: nothing (AF', BC', DE', HL')
;   T-states: 440 to 775 a frame, acknowledge to RETI (the worst workload's five frames of a
;     tick; `impctl cycles --profile` gives their sum)
; ---------------------------------------------------------------------------------------------
isr_can_rx:
        ex af, af'
        exx
        in a, (PORT_CAN_STATUS)
        rrca                            ; CF = CAN_ST_RX_AVAIL (bit 0)
        jp nc, rx_exit
        in a, (PORT_CAN_RX_DLC)
        ld c, a                         ; C = DLC (bit 7 set: a remote frame)
        in a, (PORT_CAN_RX_IDH)
        or a
        jp nz, rx_high
        in a, (PORT_CAN_RX_IDL)
        sub ID_JOINT_STATE_BASE + 1     ; each sender's state and partial have their own path
        jp z, rx_state1
        dec a
        jp z, rx_state2
        dec a
        jp z, rx_state3
        sub ID_PARTIAL_BASE - ID_JOINT_STATE_BASE - 2
        jp z, rx_part1
        dec a
        jp z, rx_part2
        dec a
        jp z, rx_part3
        cp (ID_HEARTBEAT - ID_PARTIAL_BASE - 3) & 0FFh
        jp nz, rx_pop
        bit 7, c                        ; ---- HEARTBEAT: the supervisor is alive
        jp nz, rx_pop
        xor a
        ld (hb_age), a
        ld a, c                         ; COUNTER the last + 1, or a break (two senders?)
        or a
        jr z, rx_hb_counted
        in a, (PORT_CAN_RX_DATA + OFS_HEARTBEAT_COUNTER)
        ld hl, hb_last
        ld e, (hl)
        ld (hl), a
        dec a
        sub e                           ; Z: the last counter + 1
        ld hl, hb_hist
        sla (hl)                        ; the oldest heartbeat leaves the window
        ld hl, hb_broken
        jr nc, rx_hb_kept
        dec (hl)
rx_hb_kept:
        or a
        jr z, rx_hb_counted
        inc (hl)                        ; a break: counted, and bit 0 of the window
        ld hl, hb_hist
        inc (hl)
rx_hb_counted:
        ld a, c
        cp OFS_HEARTBEAT_STATE + 1
        jp c, rx_pop
        in a, (PORT_CAN_RX_DATA + OFS_HEARTBEAT_STATE)
        and HB_ACTIVATE
        jp z, rx_pop
        ld (activate), a                ; the committed set takes effect at the next tick
        jp rx_pop
rx_state1:
        RX_STATE 1
rx_state2:
        RX_STATE 2
rx_state3:
        RX_STATE 3
rx_js_bad:
        ld hl, js_bad
        inc (hl)
        jp nz, rx_pop
        dec (hl)                        ; saturates at 255
        jp rx_pop
rx_part1:
        RX_PARTIAL 1
rx_part2:
        RX_PARTIAL 2
rx_part3:
        RX_PARTIAL 3
rx_high:                                ; ---- identifiers from 256: commands, PING
        bit 7, c
        jp nz, rx_pop                   ; remote frames are never taken
        ld h, a
        in a, (PORT_CAN_RX_IDL)
        ld l, a
        ld de, -ID_CMD_BASE
        add hl, de                      ; HL = id - ID_CMD_BASE
        ld a, h
        or a
        jr nz, rx_not_cmd
        ld a, l
        cp N_CMD_RECORDS
        jr c, rx_queue
        cp ID_COMMIT - ID_CMD_BASE
        jr nz, rx_not_cmd
rx_queue:                               ; a command frame: queued for cmd_step (main line)
        ld e, a                         ; E = k (ID_COMMIT - ID_CMD_BASE for the COMMIT)
        ld a, (cq_count)
        cp CQ_DEPTH
        jr c, rx_q_room
        ld hl, cq_lost                  ; the queue is full: the frame is lost (counted);
        inc (hl)                        ; its set then fails as incomplete
        jp nz, rx_pop
        dec (hl)
        jp rx_pop
rx_q_room:
        ld a, (cq_tail)                 ; entry = cq_buf + 10 tail: k, DLC, 8 data bytes
        CQ_OFFSET                       ; HL = 10 i: the entry's offset in cq_buf
        push de
        ld de, cq_buf
        add hl, de
        pop de
        ld (hl), e
        inc hl
        ld (hl), c
        inc hl
        ld c, PORT_CAN_RX_DATA
        REPT 8                          ; (HL) = in (C), HL++: each data byte has its own port
        ini
        inc c
        ENDM
        ld a, (cq_tail)
        inc a
        and CQ_DEPTH - 1
        ld (cq_tail), a
        ld hl, cq_count
        inc (hl)
        jr rx_pop
rx_not_cmd:
        ld de, ID_CMD_BASE - ID_PING
        add hl, de                      ; HL = id - ID_PING
        ld a, h
        or l
        call z, take_ping
rx_pop:
        ld a, CAN_CMD_RX_POP
        out (PORT_CAN_CMD), a
rx_exit:
        exx
        ex af, af'
        ei
        reti
