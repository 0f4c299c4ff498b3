; commands.asm -- command acceptance in the main line, one bounded step at a time: the
; queue's head record or COMMIT checked (E2E, limits, sequence, completeness, set CRC) and,
; accepted, taken (golden model: impctl.firmware.acceptance).
;   RAM owned: cq_head, cq_count (popped), c_stage, h_stage, rx_frame, rx_mask, rx_bad,
;   exp_alive, last_seq, seq_valid, rej_counts, commits, r_crc, fresh (set), p_w/p_r (the
;   commit's swap), the written set (set_a/b/c through p_w)

; ---------------------------------------------------------------------------------------------
; cmd_step -- one step of command acceptance, in the main line between ticks: the frame at the
; head of the command queue (records in one step, a hill's record in two: E2E and the field
; limits, then the peak-force check and the record taken; a COMMIT in four: checks and the
; staircase's row limit at the set's damping; the rows of |K| and the force the valley may
; pull; set CRC and, accepted, the swap; the written set restarted from the committed one). Every step fits CMD_STEP_T (tests/test_acceptance.py), so the main loop starts none
; within it of the next timer edge and a tick is never held off.
;   CMD record k: checked by rx_e2e (DLC 8, alive counter of the pending set, CRC) and
;     rec_limits, then six bytes into the written set at 6k and bit k of rx_mask
;   COMMIT: checked by rx_e2e, then SEQ = last + 1, rx_mask = RECORDS, no record out of
;     limits, row_limits, set_crc = SET_CRC; accepted: written <-> committed, fresh = 1.
;     Accepted or not, the written set then starts again from the committed one
;     (impctl.firmware.acceptance is the golden model)
;   in: cq_*, c_stage;  out: the queue's head consumed (the COMMIT after its last stage)
;   clobbers: AF, BC, DE, HL, IX
; ---------------------------------------------------------------------------------------------
cmd_step:
        ld a, (c_stage)
        cp 2
        jp z, cs_stage2
        cp 3
        jp z, cs_stage3
        cp 4
        jp z, cs_rows
        ld a, (h_stage)
        or a
        jr nz, cs_hill                  ; a hill record's second step
        ld a, (cq_head)                 ; the head entry: k, DLC, 8 data bytes
        CQ_OFFSET                       ; HL = 10 i: the entry's offset in cq_buf
        ld de, cq_buf
        add hl, de
        ld a, (hl)                      ; k
        inc hl
        ld c, (hl)                      ; DLC
        inc hl
        ld de, rx_frame
        push bc
        ld bc, 8
        ldir
        pop bc
        ld l, a
        ld h, 0                         ; HL = k = identifier - ID_CMD_BASE
        cp N_CMD_RECORDS
        jr nc, cs_commit
        push hl
        call rx_e2e                     ; DLC, CRC and alive counter; counted if rejected
        pop hl
        jp nz, cmd_pop
        push hl
        ld a, l
        call rec_limits                 ; the record's values inside the build-time limits?
        pop hl
        jr c, cs_hill_next              ; a hill's record: its peak-force check comes next
cmd_rec_judged:
        jr z, cmd_rec_ok
        ld a, 1
        ld (rx_bad), a                  ; the pending set cannot be committed
        ld a, REJ_LIMIT
        call rej_count
        jp cmd_pop
cmd_rec_ok:
        ld a, l                         ; ---- a record of the pending set: k = L
        add a, a
        ld c, a
        ld b, 0                         ; BC = 2k
        ld hl, rec_bits
        add hl, bc
        ld a, (rx_mask)                 ; bit k of rx_mask
        or (hl)
        ld (rx_mask), a
        inc hl
        ld a, (rx_mask + 1)
        or (hl)
        ld (rx_mask + 1), a
        ld a, c
        add a, c
        add a, c                        ; 6k
        ld e, a
        ld d, b
        ld hl, (p_w)
        add hl, de
        ex de, hl
        ld hl, rx_frame
        ld c, 6                         ; (B = 0)
        ldir                            ; six payload bytes into the written set
        jp cmd_pop
cs_hill_next:                           ; the entry stays at the head, rx_frame keeps it
        inc l
        ld a, l
        ld (h_stage), a                 ; k + 1
        ret
cs_hill:                                ; ---- a hill's record, step 2: A = k + 1
        dec a
        ld l, a
        ld h, 0                         ; HL = k
        xor a
        ld (h_stage), a
        push hl
        call rec_peak                   ; the peak force the record's iota and gain give
        pop hl
        jr cmd_rec_judged
cs_commit:                              ; ---- COMMIT, stage 1
        ld a, 1
        ld (c_stage), a
        ld hl, ID_COMMIT - ID_CMD_BASE
        call rx_e2e
        jp nz, cs_to3
        ld a, (seq_valid)
        or a
        jr z, cs_seq_ok                 ; before the first commit: any sequence
        ld hl, (rx_frame + OFS_COMMIT_SEQ)
        ld de, (last_seq)
        inc de
        or a
        sbc hl, de
        ld a, REJ_SEQ
        jr nz, rx_commit_reject
cs_seq_ok:
        ld hl, (rx_mask)
        ld de, (rx_frame + OFS_COMMIT_RECORDS)
        or a
        sbc hl, de
        ld a, REJ_INCOMPLETE
        jr nz, rx_commit_reject         ; not exactly the records the COMMIT names
        ld a, (rx_bad)
        or a
        ld a, REJ_LIMIT
        jr nz, rx_commit_reject
        ld ix, (p_w)
        call stair_k                    ; the row-sum limit at the set's damping
        ld a, 4                         ; the rows next
        ld (c_stage), a
        ret
cs_rows:                                ; ---- COMMIT, stage 1b: the rows of |K|
        ld ix, (p_w)
        call row_limits
        ld a, REJ_LIMIT
        jr nz, rx_commit_reject
        ld a, 2                         ; stage 2 next
        ld (c_stage), a
        ret
cs_stage2:
        call set_crc                    ; the whole written set is the one the COMMIT means?
        ld hl, rx_frame + OFS_COMMIT_SET_CRC
        cp (hl)
        jr nz, cs_incomplete
        ld (r_crc), a                   ; the committed set's identity (its SET_CRC)
        ld hl, (p_w)                    ; ---- accepted: written <-> committed
        ld de, (p_r)
        ld (p_r), hl
        ld (p_w), de
        ld a, 1
        ld (fresh), a
        ld (seq_valid), a
        ld hl, commits
        inc (hl)
        ld hl, (rx_frame + OFS_COMMIT_SEQ)
        ld (last_seq), hl
        ld a, l                         ; the next set's alive counter: SEQ mod 15
        add a, h                        ; (256 = 1 mod 15)
        adc a, 0
cs_mod15:
        sub ALIVE_MOD
        jr nc, cs_mod15
        add a, ALIVE_MOD
        ld (exp_alive), a
        jr cs_to3
cs_incomplete:                          ; not the set the COMMIT names
        ld a, REJ_INCOMPLETE
rx_commit_reject:
        call rej_count
cs_to3:
        ld a, 3                         ; stage 3 next
        ld (c_stage), a
        ret
cs_stage3:                              ; the next set starts from the committed one: p_r,
        ld hl, (p_r)                    ; or p_u if a tick adopted it since stage 2
        ld a, (fresh)
        or a
        jr nz, cs_from
        ld hl, (p_u)
cs_from:
        ld de, (p_w)
        ld bc, PARAM_SIZE
        ldir
        ld hl, 0
        ld (rx_mask), hl
        xor a
        ld (rx_bad), a
        ld (c_stage), a
cmd_pop:                                 ; the head entry is done
        ld a, (cq_head)
        inc a
        and CQ_DEPTH - 1
        ld (cq_head), a
        ld hl, cq_count
        dec (hl)
        ret

; ---------------------------------------------------------------------------------------------
; rx_e2e -- E2E check of the command frame in rx_frame (cmd_step copied it from the queue).
;   in:       HL = identifier - ID_CMD_BASE, C = DLC, rx_frame = the eight data bytes
;   out:      Z: DLC 8, the alive counter (data 6) is the pending set's (any before the first
;             commit), and CRC-8 SAE J1850 over (id lo, id hi, data 0..6) equals data 7 --
;             checked in this order.  NZ: rejected, the reason counted.
;   clobbers: AF, BC, DE, HL;  T-states: about 650 for a frame that passes
; ---------------------------------------------------------------------------------------------
rx_e2e:
        ld a, c
        cp 8
        ld a, REJ_DLC
        jr nz, rej_count
        ld a, (seq_valid)               ; the alive counter first: one compare rejects a
        or a                            ; replayed frame before the CRC is computed
        jr z, e2e_any_alive
        ld a, (exp_alive)
        ld de, rx_frame + 6
        ex de, hl
        cp (hl)
        ex de, hl
        ld a, REJ_ALIVE
        jr nz, rej_count
e2e_any_alive:
        ld de, ID_CMD_BASE
        add hl, de                      ; HL = identifier
        ld d, crc_table >> 8
        ld a, 0FFh
        CRC_STEP l
        CRC_STEP h
        ld hl, rx_frame
        ld b, 7
e2e_crc:
        xor (hl)
        inc hl
        ld e, a
        ld a, (de)
        djnz e2e_crc
        xor 0FFh                        ; HL -> rx_frame + 7, the CRC byte
        cp (hl)
        ret z
        ld a, REJ_CRC
rej_count:                              ; count reason A (saturating at 255); return NZ
        ld hl, rej_counts
        ld e, a
        ld d, 0
        add hl, de
        inc (hl)
        jr nz, rej_counted
        dec (hl)
rej_counted:
        or 1
        ret
