; partials.asm -- the superposition over the bus: this axis's share of F sealed and sent as
; PARTIAL_<node>, the safe set's F, and the sum of the three shares.
;   RAM owned: the own slot of rx_part (the others' are rx.asm's), v_f (from the shares),
;   tx_buf while a PARTIAL is queued

; PART_SEAL off -- the word at v_part + off into tx_buf + off and at (HL), the own slot
;   (HL + 2 on exit), the CRC-8 register A continued over its two bytes (D = crc_table >> 8).
;   clobbers: BC, E
PART_SEAL MACRO off
        ld bc, (v_part+off)
        ld (tx_buf+off), bc
        ld (hl), c
        inc hl
        ld (hl), b
        inc hl
        CRC_STEP c
        CRC_STEP b
        ENDM

; ---------------------------------------------------------------------------------------------
; send_partial -- queue PARTIAL_<node>: v_part, the TICK of this tick's JOINT_STATE, CRC-8 SAE
; J1850 over (id lo, id hi, data 0..6) and the in-use set's identity (u_crc) as a ninth byte,
; so that a share of another set fails the receiver's check; and keep v_part in this axis's
; slot of rx_part.
;   in: v_part, tick_count, u_crc;  out: frame queued;  clobbers: AF, BC, DE, HL
; ---------------------------------------------------------------------------------------------
send_partial:
        ld hl, (own_part)
        ld d, crc_table >> 8
        ld a, (ci_part)                 ; the CRC register after the identifier (crc_ids)
        PART_SEAL 0
        PART_SEAL 2
        PART_SEAL 4
        ld c, a
        ld a, (tick_count)
        ld (tx_buf + 6), a
        CRC_STEP c
        ld hl, u_crc
        CRC_STEP (hl)
        xor 0FFh
        ld (tx_buf + 7), a
        ld hl, (id_part)
        jp can_send_part

; safe_force -- v_f = the safe impedance's F (no stiffness, no hills, gravity on): the sliding
; mass's weight along z, which needs no other axis's partial (golden.safe_force).
;   clobbers: HL;  T-states: 74
safe_force:
        ld hl, 0
        ld (v_f), hl
        ld (v_f+2), hl
        ld hl, GMS_Q
        ld (v_f+4), hl
        ret

; SUM_PART ofs -- v_f + ofs = sat16(sat16(P1 + P2) + P3) for the component at byte ofs of each slot.
;   clobbers: AF, DE, HL
SUM_PART MACRO ofs
        ld hl, (rx_part+ofs)
        ld de, (rx_part+8+ofs)
        or a
        adc hl, de
        call pe, sat16_ovf
        ld de, (rx_part+16+ofs)
        or a
        adc hl, de
        call pe, sat16_ovf
        ld (v_f+ofs), hl
        ENDM

; ---------------------------------------------------------------------------------------------
; sum_partials -- v_f = sat16(sat16(P1 + P2) + P3) per component (golden.tick).
;   in: rx_part (all three slots);  out: v_f;  clobbers: AF, DE, HL
;   T-states: about 400 (measured: `impctl cycles --profile`)
; ---------------------------------------------------------------------------------------------
sum_partials:
        SUM_PART 0
        SUM_PART 2
        SUM_PART 4
        ret
