; acceptance.asm -- the checks a command must pass, and their tables: a record's field
; limits (rec_limits), a hill's peak force (rec_peak), the written set's CRC-8 (set_crc), the
; rows of |K| (row_limits), the build-time limit tables (LIM_* from impctl.inc).
;   RAM owned: none (reads rx_frame and the written set)

; ---------------------------------------------------------------------------------------------
; rec_limits -- are the values of command record k inside the build-time limits (LIM_*)?
;   (impctl.firmware.acceptance.record_within_limits: for a hill's record with rec_peak)
;   in:       A = k, rx_frame = the record
;   out:      NC: Z inside, NZ outside; a hill's record inside its field limits: C,
;             its peak-force check (rec_peak) still to come, as cmd_step's next step
;   clobbers: AF, BC, DE, HL, IX;  T-states: up to about 900
; ---------------------------------------------------------------------------------------------
rec_limits:
        ld ix, rx_frame
        add a, a
        ld l, a
        ld h, 0
        ld de, rec_lim_ptrs
        add hl, de
        ld e, (hl)
        inc hl
        ld d, (hl)
        ex de, hl                       ; HL -> the record's field limits
        ld a, (hl)
        cp 0FEh                         ; a hill's record: iota, gain, and the peak force
        jr z, rec_hill
        jp lim_table
rec_hill:
        inc hl
        call lim_table
        ret nz                          ; (lim_table leaves CF clear)
        scf
        ret

; ---------------------------------------------------------------------------------------------
; rec_peak -- a hill's record inside its field limits: is the peak force its iota and gain
;   give at most the limit (gain^2 <= LIM_HILL_C iota)?
;   in:       rx_frame = the record;  out: Z inside, NZ outside
;   clobbers: AF, BC, DE, HL, IX;  T-states: about 1 700 (two mul16s)
; ---------------------------------------------------------------------------------------------
rec_peak:
        ld ix, rx_frame
        ld a, 0
        call abs_at                     ; HL = iota (> 0)
        ld de, LIM_HILL_C
        call mul16s                     ; DE:HL = C iota (both positive here)
        push de
        push hl
        ld a, 2
        call abs_at                     ; HL = gain (>= 0)
        ld d, h
        ld e, l
        call mul16s                     ; DE:HL = gain^2
        pop bc
        ex de, hl
        ex (sp), hl                     ; HL = (C iota) high word, stack: gain^2 high word
        ex de, hl                       ; DE = (C iota) high, HL = gain^2 low
        push de
        ld d, b
        ld e, c                         ; DE = (C iota) low
        ex de, hl
        or a
        sbc hl, de                      ; low words: C iota - gain^2
        pop hl                          ; (C iota) high
        pop de                          ; gain^2 high
        sbc hl, de
        jp c, lim_out
        xor a
        ret

; ---------------------------------------------------------------------------------------------
; set_crc -- A = CRC-8 SAE J1850 of the PARAM_SIZE bytes of the written set (p_w).
;   The three sets lie in one 256-byte page (tests/test_board.py checks), so INC L steps
;   through a set.
;   clobbers: AF, DE, HL;  T-states: 22 per byte, unrolled (1 3xx in all)
; ---------------------------------------------------------------------------------------------
set_crc:
        ld hl, (p_w)
        ld d, crc_table >> 8
        ld a, 0FFh
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        inc l
        ld e, a
        ld a, (de)
        xor (hl)
        ld e, a
        ld a, (de)
        xor 0FFh
        ret

; ---------------------------------------------------------------------------------------------
; row_limits -- does every row of |K| of a parameter set sum to at most the staircase's limit
;   at its damping (v_klim: stair_k, a step before), and the stiffest row times its error
;   clamp below LIM_KE
;   (the force the valley may pull: acceptance.rows_within_limits)?
;   The sums are unsigned 16-bit: a carry out of one is past any limit (a stiff K's rows of
;   three entries of up to 32768 counts can pass 65535).
;   in: IX -> parameter set;  out: Z yes, NZ no;  clobbers: AF, BC, DE, HL
;   T-states: about 700
; ---------------------------------------------------------------------------------------------
row_limits:
        ld hl, 0
        ld (v_krow), hl
        call row_sums
        ret nz
        ld hl, (v_krow)                 ; the stiffest row times the error clamp
        ld e, (ix+P_ELIM)
        ld d, (ix+P_ELIM+1)
        call mul16s
        ld a, d                         ; DE:HL < LIM_KE, the first product refused (both
        cp LIM_KE_HI >> 8               ; >= 0: elim is inside its limits), byte by byte
        jr nz, rl_ke
        ld a, e
        cp LIM_KE_HI & 0FFh
        jr nz, rl_ke
        ld a, h
        cp LIM_KE_LO >> 8
        jr nz, rl_ke
        ld a, l
        cp LIM_KE_LO & 0FFh
rl_ke:
        jr nc, rl_no                    ; not below
        xor a
        ret
rl_no:
        or 1
        ret

; stair_k -- v_klim = the row-sum limit of the staircase at the set's damping: the largest of
;   the bands (LIM_S<i>_BLO .. LIM_S<i>_BHI, LIM_S<i>_K) holding b; 0 where none does.
;   in: IX -> parameter set;  out: v_klim;  clobbers: AF, BC, DE, HL;  T-states: about 500
stair_k:
        ld hl, 0
        ld (v_klim), hl
        ld e, (ix+P_B)
        ld d, (ix+P_B+1)                ; DE = b (>= 0: the record's limits)
        ld hl, stair_tab
        ld b, STAIR_STEPS
sk_band:
        push bc
        ld c, (hl)
        inc hl
        ld b, (hl)
        inc hl                          ; BC = b_lo
        push hl
        ld h, d
        ld l, e
        or a
        sbc hl, bc                      ; b - b_lo
        pop hl
        ld c, (hl)
        inc hl
        ld b, (hl)
        inc hl                          ; BC = b_hi
        jr c, sk_skip                   ; b < b_lo
        push hl
        ld h, b
        ld l, c
        or a
        sbc hl, de                      ; b_hi - b
        pop hl
        jr c, sk_skip                   ; b > b_hi
        ld c, (hl)
        inc hl
        ld b, (hl)
        inc hl                          ; BC = the band's limit
        push hl
        ld hl, (v_klim)
        or a
        sbc hl, bc
        jr nc, sk_kept
        ld (v_klim), bc
sk_kept:
        pop hl
        jr sk_next
sk_skip:
        inc hl
        inc hl
sk_next:
        pop bc
        djnz sk_band
        ret

stair_tab:                              ; (b_lo, b_hi, row-sum limit) of each damping band
        DW LIM_S0_BLO, LIM_S0_BHI, LIM_S0_K
        DW LIM_S1_BLO, LIM_S1_BHI, LIM_S1_K
        DW LIM_S2_BLO, LIM_S2_BHI, LIM_S2_K
        DW LIM_S3_BLO, LIM_S3_BHI, LIM_S3_K
        DW LIM_S4_BLO, LIM_S4_BHI, LIM_S4_K

; row_sums -- every row of |K| at most v_klim, the largest in v_krow (row_limits).
;   in: IX -> parameter set;  out: Z all within;  clobbers: AF, BC, DE, HL
row_sums:
        ld l, (ix+P_KO)
        ld h, (ix+P_KO+1)
        call abs16
        ld b, h
        ld c, l                         ; BC = |k12|
        ld l, (ix+P_KO+2)
        ld h, (ix+P_KO+3)
        call abs16
        ex de, hl                       ; DE = |k13|
        ld l, (ix+P_KD)
        ld h, (ix+P_KD+1)
        call abs16
        add hl, bc
        jr c, lim_out                   ; (unsigned sums: a carry is past any limit)
        add hl, de
        jr c, lim_out
        call rl_check                   ; row 1: |k11| + |k12| + |k13|
        ret nz
        push de                         ; |k13|
        ld l, (ix+P_KO+4)
        ld h, (ix+P_KO+5)
        call abs16
        ex de, hl                       ; DE = |k23|
        ld l, (ix+P_KD+2)
        ld h, (ix+P_KD+3)
        call abs16
        add hl, bc
        pop bc                          ; BC = |k13|
        jr c, lim_out
        add hl, de
        jr c, lim_out
        call rl_check                   ; row 2: |k12| + |k22| + |k23|
        ret nz
        ld l, (ix+P_KD+4)
        ld h, (ix+P_KD+5)
        call abs16
        add hl, bc
        jr c, lim_out
        add hl, de                      ; row 3: |k13| + |k23| + |k33|
        jr c, lim_out
rl_check:                               ; Z if HL <= v_klim, and v_krow = the largest
        push de                         ; row so far;  clobbers AF, HL
        ex de, hl
        ld hl, (v_krow)
        or a
        sbc hl, de
        jr nc, rl_max
        ld (v_krow), de
rl_max:
        ld hl, (v_klim)
        or a
        sbc hl, de
        pop de
        jr c, lim_out
        xor a
        ret
abs16:                                  ; HL = |HL|;  clobbers AF
        bit 7, h
        ret z
        jp neg16
lim_out:
        or 1
        ret

; lim_table -- HL -> entries (offset, lo, hi - lo), ended by 0FFh: every s16 field of the
; record in rx_frame at offset must satisfy lo <= v <= hi (rx_frame + 4 stays in its page).
; out: Z all inside, NZ one outside;  clobbers AF, BC, DE, HL;  T-states: about 150 per entry
lim_table:
        ld a, (hl)
        cp 0FFh
        ret z
        inc hl
        push hl
        add a, rx_frame & 0FFh
        ld l, a
        ld h, rx_frame >> 8
        ld e, (hl)
        inc hl
        ld d, (hl)                      ; DE = v
        pop hl
        ld c, (hl)
        inc hl
        ld b, (hl)
        inc hl                          ; BC = lo
        ex de, hl
        or a
        sbc hl, bc
        ex de, hl                       ; DE = v - lo
        ld c, (hl)
        inc hl
        ld b, (hl)
        inc hl                          ; BC = hi - lo
        push hl
        ld h, b
        ld l, c
        or a
        sbc hl, de                      ; borrow: v - lo > hi - lo (unsigned): outside
        pop hl
        jr nc, lim_table
        or 1
        ret

; abs_at -- HL = |s16 at IX + A|;  abs_at_raw -- HL = s16 at IX + A.  clobbers: AF, DE
; T-states: at most 155 / 81
abs_at:
        call abs_at_raw
        bit 7, h
        ret z
        jp neg16
abs_at_raw:
        push ix
        pop de
        ld l, a
        ld h, 0
        add hl, de
        ld e, (hl)
        inc hl
        ld d, (hl)
        ex de, hl
        ret

rec_bits:                               ; bit k of rx_mask, records 0..9 (PARAM_RECORDS)
        DW 1, 2, 4, 8, 16, 32, 64, 128, 256, 512
rec_lim_ptrs:                           ; field limits of records 0..9 (PARAM_RECORDS)
        DW lim_any, lim_kdiag, lim_koff, lim_damp, lim_force
        DW lim_any, lim_hill, lim_any, lim_hill, lim_lims
lim_any:
        DB 0FFh
lim_kdiag:
        DB 0
        DW 0, LIM_K_ROW
        DB 2
        DW 0, LIM_K_ROW
        DB 4
        DW 0, LIM_K_ROW
        DB 0FFh
lim_koff:
        DB 0
        DW -LIM_K_ROW, 2 * LIM_K_ROW
        DB 2
        DW -LIM_K_ROW, 2 * LIM_K_ROW
        DB 4
        DW -LIM_K_ROW, 2 * LIM_K_ROW
        DB 0FFh
lim_damp:
        DB 0
        DW LIM_B_MIN, LIM_B - LIM_B_MIN
        DB 2
        DW 1, LIM_ELIM - 1
        DB 4
        DW 0, LIM_FLAGS
        DB 0FFh
lim_force:
        DB 0
        DW -LIM_F, 2 * LIM_F
        DB 2
        DW -LIM_F, 2 * LIM_F
        DB 4
        DW -LIM_F, 2 * LIM_F
        DB 0FFh
lim_hill:
        DB 0FEh                         ; marker: then the peak-force check
        DB 0
        DW LIM_IOTA_MIN, LIM_IOTA_MAX - LIM_IOTA_MIN
        DB 2
        DW 0, LIM_GAIN
        DB 0FFh
lim_lims:
        DB 0
        DW 0, LIM_RL
        DB 2
        DW 0, LIM_TL
        DB 0FFh
lim_rows:
        DB P_KD, P_KO, P_KO + 2         ; row 1: k11 k12 k13
        DB P_KO, P_KD + 2, P_KO + 4     ; row 2: k12 k22 k23
        DB P_KO + 2, P_KO + 4, P_KD + 4 ; row 3: k13 k23 k33
