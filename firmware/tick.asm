; tick.asm -- one control tick, from the encoder sample to the DAC write.
;
; Take the own encoder's sample, broadcast JOINT_STATE, adopt a committed set if the heartbeat said
; so, the own joint's part of the law, wait (bounded) for the other axes' states, the safety
; checks (safety.asm), X = L(q), this axis's share of F broadcast as PARTIAL (partials.asm),
; the others' shares (bounded wait to PART_DEADLINE), the sum, the projection, damping
; (law.asm), the local loop's coefficients, the limits and the DAC write with the local
; loop's new base (local.asm), AXIS_STATUS (status.asm), the watchdog. The own encoder is
; the local loop's sample 0, taken at the edge.
;   RAM owned: part_mask (cleared each tick), rx_age and hb_age (aged), last_pos, in_dq,
;   in_th/in_ph/in_rho, tick_count, prev_counts, the adoption (p_u, p_r, u_crc, fresh,
;   arm_req, activate cleared)

; ---------------------------------------------------------------------------------------------
; tick -- one control tick.
;   in: -;  out: DAC written, JOINT_STATE, AXIS_STATUS (and PONG) queued, watchdog kicked
;   clobbers: AF, BC, DE, HL, IX, IY
; ---------------------------------------------------------------------------------------------
tick:
        xor a
        ld (part_mask), a               ; this tick's partials are still to come
        ; age every axis's state first (saturating at 255): this tick's frames arrive after it
        ld hl, rx_age                   ; (RAM's first page: no carry out of L)
        AGE_HL
        inc l
        AGE_HL
        inc l
        AGE_HL
        ld hl, hb_age
        AGE_HL
        ld hl, (l_s0)                   ; the encoder as the local loop's sample 0 took it
        ld de, (last_pos)               ; at the edge (the only reads of the port)
        ld (last_pos), hl
        ld (tx_buf + OFS_JOINT_STATE_POSITION), hl
        push hl
        or a
        sbc hl, de
        ld (in_dq), hl
        ld hl, (own_age)                ; own position into its slot of rx_pos, age 0
        ld (hl), 0
        ld hl, (own_pos)
        pop de
        ld (hl), e
        inc hl
        ld (hl), d
        ld hl, tick_count
        inc (hl)
        ld a, (hl)
        ld (tx_buf + OFS_JOINT_STATE_TICK), a
        ld a, (ci_js)                   ; E2E: CRC-8 over the identifier and the bytes before
        ld hl, tx_buf                   ; the CRC
        ld d, crc_table >> 8
        REPT OFS_JOINT_STATE_CRC
        CRC_HL
        ENDM
        xor 0FFh
        ld (hl), a                      ; OFS_JOINT_STATE_CRC
        ld hl, (id_js)
        call can_send_js
        ; adopt a freshly committed parameter set (interrupts off: two pointer swaps), once the
        ; supervisor's HEARTBEAT said so: every axis has it then, and all adopt it at this tick
        di
        ld hl, activate
        ld a, (hl)
        ld (hl), 0                      ; an activation is for this tick only
        or a
        jr z, tick_no_swap
        ld a, (fresh)
        or a
        jr z, tick_no_swap
        ld hl, (p_u)
        ld de, (p_r)
        ld (p_u), de
        ld (p_r), hl
        ld a, (r_crc)
        ld (u_crc), a                   ; the identity of the set in use, in every partial
        xor a
        ld (fresh), a
        ex de, hl
        ld de, P_FLAGS
        add hl, de
        ld a, (hl)
        and FLAG_ARM
        ld (arm_req), a                 ; a re-arm, if this tick finds nothing wrong
tick_no_swap:
        ei
        call law_own                    ; what the own joint gives, while the others come
        ; wait for this tick's joint states of the other axes, at most WAIT_LOOPS polls
        ; (about 2000 T): an axis that stays silent leaves its last state, with its age
        ld b, WAIT_LOOPS
tick_wait:
        ld hl, rx_age
        ld a, (hl)
        inc hl
        or (hl)
        inc hl
        or (hl)
        jr z, tick_fresh
        djnz tick_wait
tick_fresh:
        call safety
        ld ix, (p_u)
        ld a, (safe)
        or a
        jr z, tick_armed
        ld ix, safe_set                 ; the safe impedance (ROM)
tick_armed:
        ld hl, (rx_pos)
        ld (in_th), hl
        ld hl, (rx_pos + 2)
        ld (in_ph), hl
        ld hl, (rx_pos + 4)
        ld (in_rho), hl
        call law_x
        ld a, (safe)
        or a
        jr nz, tick_safe_f
        call law_part
        call send_partial
        ld a, (axis_no)
        cp STIFF_AXIS
        call nz, law_pre                ; the hill axes: while the stiffness share is coming
        ld a, (part_need)
        ld b, a
        ld de, PART_DEADLINE
tick_pwait:                             ; the other axes' partials of this tick (checked by
        ld a, (part_mask)               ; the receive interrupt), until the deadline
        and b
        cp b
        jr z, tick_sum
        in a, (PORT_TICK_TIME_LO)
        ld l, a
        in a, (PORT_TICK_TIME_HI)
        ld h, a
        or a
        sbc hl, de
        jr c, tick_pwait
tick_ptimeout:
        ld a, (safe)                    ; missing: the rest of this tick on the safe set
        or SAFE_PARTIAL
        ld (safe), a
        ld ix, safe_set
        call safe_force
        ld a, (axis_no)                 ; the hill axes have v already: the safe damping only
        cp STIFF_AXIS
        jr z, tick_safe_pre
        call law_dmp
        jr tick_out
tick_safe_f:                            ; safe from the start of the tick
        call safe_force
tick_safe_pre:
        call law_pre
        jr tick_out
tick_sum:                               ; F = sat(sat(P1 + P2) + P3), component by component
        call sum_partials
        ld a, (axis_no)
        cp STIFF_AXIS
        call z, law_pre
tick_out:
        call law_out                    ; the command before the limits
        call local_coef                 ; the local loop's coefficients from the same set
        call local_install              ; limited, written, and the local loop's new base
        call send_status
        ld a, (ping_pending)
        or a
        call nz, send_e2e
        call answer_ping
        out (PORT_WDT), a
        ret
