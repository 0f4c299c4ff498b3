; main.asm -- reset, init and the main loop: what the CPU does between interrupts.
;
; init zeroes RAM, holds the safe impedance (SAFE_BOOT), reads the node-ID jumpers into the
; node's slots, identifiers and CRC starts, points the three parameter sets, centres the DAC,
; sets IM 2 and the CAN controller's acceptance ranges. The main loop then runs a tick when the
; timer flagged one, else one command step (commands.asm) if it ends before the next edge, else
; HALTs until an interrupt.
;   RAM owned: node_id, axis_no, own_age, own_pos, own_part, part_need, id_js, id_part,
;   id_stat, ci_js, ci_part, p_w/p_r/p_u (their first values), last_pos (its first value),
;   in_tick, tick_flag (cleared)

reset:
        di
        ld sp, STACK_TOP
        jp init

; ---------------------------------------------------------------------------------------------
init:                                   ; RAM variables to zero, eight bytes per loop by
        ld sp, RAM_START + 8 * ((RAM_CLEAR + 7) / 8)    ; PUSH (interrupts are off)
        ld hl, 0
        ld b, (RAM_CLEAR + 7) / 8
init_clr:
        push hl
        push hl
        push hl
        push hl
        djnz init_clr
        ld sp, STACK_TOP
        ld a, SAFE_BOOT
        ld (safe), a                    ; the safe impedance until a valid command re-arms
        in a, (PORT_NODE_ID)
        ld (node_id), a
        ld (axis_no), a
        dec a                           ; this node's slots of rx_age and rx_pos (a node ID
        cp 3                            ; outside 1..3 takes axis 1's)
        jr c, init_slot
        xor a
init_slot:
        ld c, a
        ld b, 0
        ld hl, rx_age
        add hl, bc
        ld (own_age), hl
        ld hl, rx_pos
        add hl, bc
        add hl, bc
        ld (own_pos), hl
        ld a, c
        add a, a
        add a, a
        add a, a
        ld c, a
        ld hl, rx_part
        add hl, bc
        ld (own_part), hl
        ld a, (node_id)
        ld b, a
        ld a, 80h                       ; bits of the other two axes: 7 less bit (node - 1)
init_need:
        rlca
        djnz init_need
        xor 7
        ld (part_need), a
        ld hl, ID_JOINT_STATE_BASE      ; this node's identifiers and their CRC-8 starts
        call node_id_plus
        ld (id_js), hl
        ld hl, ID_PARTIAL_BASE
        call node_id_plus
        ld (id_part), hl
        ld hl, ID_AXIS_STATUS_BASE
        call node_id_plus
        ld (id_stat), hl
        ld hl, crc_ids - 1
        call node_id_plus
        ld a, (hl)
        ld (ci_js), a
        inc hl
        inc hl
        inc hl
        ld a, (hl)
        ld (ci_part), a
        out (PORT_WDT), a
        ld hl, set_a
        ld (p_w), hl
        ld hl, set_b
        ld (p_r), hl
        ld hl, set_c
        ld (p_u), hl
        in a, (PORT_ENC_LO)
        ld l, a
        in a, (PORT_ENC_HI)
        ld h, a
        ld (last_pos), hl
        ld (l_s0), hl
        ld (l_prev), hl
        xor a                           ; the local loop's first sample at the first edge
        out (PORT_CMP_LO), a            ; (tick time 0: behind, so in the next period)
        out (PORT_CMP_HI), a
        xor a
        out (PORT_DAC_LO), a
        ld a, 2048 >> 8
        out (PORT_DAC_HI), a
        ld a, VECTOR_PAGE
        ld i, a
        im 2
        ld hl, filters                  ; accept only what an axis reads: the rest costs
        ld b, 0                         ; the CPU nothing (a flood on another identifier)
init_filter:
        ld a, b
        out (PORT_CAN_FILT), a
        ld c, PORT_CAN_FILT + 1
        ld a, (hl)
        out (c), a
        inc hl
        inc c
        ld a, (hl)
        out (c), a
        inc hl
        inc c
        ld a, (hl)
        out (c), a
        inc hl
        inc c
        ld a, (hl)
        out (c), a                      ; stages slot B
        inc hl
        inc b
        ld a, b
        cp CAN_FILTER_SLOTS
        jr nz, init_filter
        ld a, 80h
        out (PORT_CAN_FILT), a          ; all ranges take effect at once
        ld a, CAN_IE_RX
        out (PORT_CAN_IE), a

main:
        di
        in a, (PORT_TICK_TIME_LO)       ; the time in the period first, then the flag: an
        ld l, a                         ; edge between the two finds the old period's time,
        in a, (PORT_TICK_TIME_HI)       ; which the guard below refuses (the other order let
        ld h, a                         ; an edge there start a step that held the tick off)
        ld a, (tick_flag)
        or a
        jr nz, main_tick
        ld a, (cq_count)
        or a
        jr nz, main_cmd
main_halt:
        ei
        halt
        jr main
main_cmd:                               ; command frames wait: one step, if it ends before
        ld de, CMD_DEADLINE             ; the next timer edge (a tick is never held off)
        or a
        sbc hl, de                      ; HL = the time read at main
        jr nc, main_halt
        ei
        call cmd_step
        jr main
main_tick:
        xor a
        ld (tick_flag), a
        inc a
        ld (in_tick), a
        ei
        call tick
        xor a
        ld (in_tick), a
        out (PORT_TICK_DONE), a
        jr main
