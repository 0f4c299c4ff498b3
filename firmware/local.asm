; local.asm -- the fast local impedance loop (golden models: impctl.firmware.golden
; local_coefficients, correction, limit_write).
;
; The full law forms a torque about the state it sampled and, with it, the own diagonal of
; its derivative: kc (stiffness: the valley's j^T K M j times lever^2, M the components of
; the error not clamped) and bc (damping: b lever^2). The compare channel interrupts
; LOCAL_NS times a tick, every LOCAL_STEP (16 T units), the first at the timer's edge: the
; interrupt samples the own encoder and, with LOCAL_N corrections a tick, writes the last
; full-law command corrected by kc and bc for the motion since its sample:
;
;   counts = limits(base - rnd_F(kc (q - q_base) + bc (N dw - dq_base)))
;
; dw the encoder difference over the window since the previous sample (the Z-80 has no
; divide: the window is fixed), dq_base the full law's own difference over its tick. Every
; write, the full law's and each correction's, is rate- and torque-limited against the one
; before it (limit_out). Sample 0 is also the full law's encoder sample (l_s0): the encoder
; port is read in this interrupt only, and a DAC write never tears (the main line writes
; with interrupts off). A base older than LOCAL_STALE samples (the full law stalled) is
; corrected by damping alone; the interrupt does not kick the watchdog.
;   RAM owned: l_* (l_k, l_age, l_at, l_s0, l_prev, the base l_base/l_q/l_dq/l_kc/l_bc/
;   l_rl/l_tl, l_dqs, l_counts, local_coef's l_nkc/l_nbc/l_lev2/l_j/l_m/l_acc), v_busy
;   (local_install), v_base (read), prev_counts (every write)

; ---------------------------------------------------------------------------------------------
; isr_local -- the compare channel's interrupt: one sample of the own encoder, the next
;   sample armed, and with LOCAL_N > 0 one correction written to the DAC (golden.correction).
;   Works in the alternate registers (as isr_can_rx: neither interrupts the other).
;   in: l_k, l_at, l_prev, the base;  out: l_s0 (sample 0), l_prev, l_age, DAC, prev_counts,
;   l_counts
;   T-states: see `impctl cycles` (routine "isr_local")
; ---------------------------------------------------------------------------------------------
isr_local:
        ex af, af'
        exx
        in a, (PORT_ENC_LO)
        ld l, a
        in a, (PORT_ENC_HI)
        ld h, a                         ; HL = q, this sample
        ld a, (l_k)
        or a
        jr nz, il_arm
        ld (l_s0), hl                   ; sample 0: the full law's sample of this tick
il_arm:                                 ; the next sample: k + 1 (mod LOCAL_NS), at k LOCAL_STEP
        ex de, hl                       ; DE = q
        inc a
        cp LOCAL_NS
        ld hl, 0
        jr nc, il_at0
        ld (l_k), a
        ld hl, (l_at)
        ld bc, LOCAL_STEP
        add hl, bc
        jr il_at
il_at0:
        xor a
        ld (l_k), a
il_at:
        ld (l_at), hl
        ld a, l
        out (PORT_CMP_LO), a
        ld a, h
        out (PORT_CMP_HI), a            ; 0 is behind: the next period's edge
        ld a, LOCAL_N
        or a
        jp z, il_prev                   ; no loop: the sample only
        ld hl, l_age
        inc (hl)
        jr nz, il_aged
        dec (hl)                        ; saturating at 255
il_aged:
        ld hl, (l_q)
        ex de, hl                       ; HL = q, DE = q_base
        push hl
        or a
        sbc hl, de
        ld (l_dqs), hl                  ; q - q_base (s16, wrapping)
        pop hl
        ld de, (l_prev)
        ld (l_prev), hl                 ; the next window starts at this sample
        or a
        sbc hl, de                      ; dw (s16, wrapping)
        ld de, LOCAL_DW_MAX
        call clamp16
        REPT LOCAL_LOG2N                ; N dw: at most 8 x 4095, no overflow
        add hl, hl
        ENDM
        ld de, (l_dq)
        call sub_sat16                  ; D = sat16(N dw - dq_base)
        ld de, (l_bc)
        MUL16S                          ; bc D, inline
        push de
        push hl                         ; bc D
        ld hl, 0
        ld d, h
        ld e, l
        ld a, (l_age)
        cp LOCAL_STALE
        jp nc, il_sum                   ; stale base: no stiffness correction
        ld hl, (l_dqs)
        ld de, (l_kc)
        MUL16S                          ; kc (q - q_base), inline
il_sum:
        pop bc
        or a
        adc hl, bc
        ex de, hl
        pop bc
        adc hl, bc
        ex de, hl
        call pe, add32_ovf
        call rnd_frac                   ; the correction, DAC counts (math.asm)
        ex de, hl
        ld hl, (l_base)
        call sub_sat16                  ; s = sat16(base - correction)
        call limit_out
        ld (l_counts), hl
        ld (prev_counts), hl
        ld de, 2048
        add hl, de
        ld a, l
        out (PORT_DAC_LO), a
        ld a, h
        out (PORT_DAC_HI), a
        exx
        ex af, af'
        ei
        reti
il_prev:
        ld (l_prev), de
        exx
        ex af, af'
        ei
        reti

; ---------------------------------------------------------------------------------------------
; limit_out -- one DAC write's limits (golden.limit_write): the rate limit against the
;   previous write, then the torque limit (the output never exceeds it). The change from the
;   previous write saturates: as |prev| <= 2047 and the torque limit <= 2047, a saturated
;   change gives the output an exact one would.
;   in: HL (s16), prev_counts, l_rl (0..4095), l_tl (0..2047);  out: HL
;   clobbers: AF, DE;  T-states: about 250
; ---------------------------------------------------------------------------------------------
limit_out:
        ld de, (prev_counts)
        call sub_sat16                  ; the change from the previous write
        ld de, (l_rl)
        call clamp16
        ld de, (prev_counts)
        add hl, de
        ld de, (l_tl)
        jp clamp16

; ---------------------------------------------------------------------------------------------
; local_install -- the tick's DAC write and the local loop's new base, with interrupts off
;   (a correction never falls between them, nor between the DAC's two bytes): the limits of
;   the set in use, v_base limited against the last write, and base, sample, dq, kc, bc.
;   in: v_base, l_nkc, l_nbc, last_pos (the tick's sample), in_dq, IX -> parameter set
;   out: v_counts, v_dac, prev_counts, DAC, v_busy (the tick time just after the write),
;        the base (l_age = 0)
;   clobbers: AF, DE, HL;  T-states: about 620
; ---------------------------------------------------------------------------------------------
local_install:
        ld l, (ix+P_RL)
        ld h, (ix+P_RL+1)
        LIMIT_U 4095                    ; the rate limit, 0..4095
        ex de, hl
        ld l, (ix+P_TL)
        ld h, (ix+P_TL+1)
        LIMIT_U 2047                    ; the torque limit, 0..2047
        di
        ld (l_tl), hl
        ld (l_rl), de
        ld hl, (l_nkc)
        ld (l_kc), hl
        ld hl, (l_nbc)
        ld (l_bc), hl
        ld hl, (last_pos)
        ld (l_q), hl
        ld hl, (in_dq)
        ld (l_dq), hl
        xor a
        ld (l_age), a
        ld hl, (v_base)
        ld (l_base), hl
        call limit_out
        ld (v_counts), hl
        ld (prev_counts), hl
        ld de, 2048
        add hl, de
        ld (v_dac), hl
        ld a, l
        out (PORT_DAC_LO), a
        ld a, h
        out (PORT_DAC_HI), a
        in a, (PORT_TICK_TIME_LO)       ; the tick time at the write (AXIS_STATUS BUSY),
        ld l, a                         ; with no interrupt between them
        in a, (PORT_TICK_TIME_HI)
        ld h, a
        ld (v_busy), hl
        ei
        ret

; LC_DIAG ca -- l_acc += hi(k_aa, rnd15(j_a^2)), a = ca, where component a is not clamped
;   (hi: mul16s_hi).
;   clobbers: AF, BC, DE, HL
LC_DIAG MACRO ca
        LOCAL skip
        ld a, (l_m + ca)
        or a
        jr z, skip
        ld l, (ix+P_KD+2*ca)
        ld h, (ix+P_KD+2*ca+1)
        ld a, h
        or l
        jr z, skip                      ; k_aa = 0: the term is 0
        ld hl, (l_j + 2*ca)
        call sq16
        call rnd15
        ld e, (ix+P_KD+2*ca)
        ld d, (ix+P_KD+2*ca+1)
        call mul16s_hi
        call lc_acc
skip:
        ENDM

; LC_OFF ca, cb, ko -- l_acc += (m_a + m_b) hi(k_ab, rnd15(hi(j_a, j_b))) (a, b = ca, cb), k_ab at
;   P_KO + ko: the term added once, doubled when both are 1 (sat32(acc + 2t) is the golden
;   model's two saturating sums: the same t twice).
;   clobbers: AF, BC, DE, HL
LC_OFF  MACRO ca, cb, ko
        LOCAL skip, once
        ld a, (l_m + ca)
        ld hl, l_m + cb
        or (hl)
        jr z, skip                      ; both clamped
        ld l, (ix+P_KO+ko)
        ld h, (ix+P_KO+ko+1)
        ld a, h
        or l
        jr z, skip                      ; k_ab = 0
        ld hl, (l_j + 2*ca)
        ld de, (l_j + 2*cb)
        call mul16s_hi
        call rnd15
        ld e, (ix+P_KO+ko)
        ld d, (ix+P_KO+ko+1)
        call mul16s_hi
        ld a, (l_m + ca)
        ld b, a
        ld a, (l_m + cb)
        and b
        jr z, once
        add hl, hl                      ; both 1: twice the term (|k_ab jj_ab| < 2^30)
        ex de, hl
        adc hl, hl
        ex de, hl
once:
        call lc_acc
skip:
        ENDM

; LC_MASK ca -- l_m + ca = 1 if the error component HL is inside its clamp (|e| < E8 =
;   v_lim), else 0.  clobbers: AF, DE, HL
LC_MASK MACRO ca
        LOCAL lm_out
        ld de, (v_lim)
        push hl
        or a
        sbc hl, de                      ; e - E8
        pop hl
        ld a, 0
        jr z, lm_out
        or a
        adc hl, de                      ; e + E8
        ld a, 0
        jr z, lm_out
        inc a
lm_out:
        ld (l_m + ca), a
        ENDM

; LC_ERR ca -- HL = e = clamp(rnd12(X0 - X)) of component ca (err_j), then LC_MASK ca.
;   clobbers: AF, BC, DE, HL, IY
LC_ERR  MACRO ca
        ld l, (ix+P_X0+2*ca)
        ld h, (ix+P_X0+2*ca+1)
        ld iy, v_x + 4*ca
        call err_j
        LC_MASK ca
        ENDM

; ---------------------------------------------------------------------------------------------
; local_coef -- the local loop's coefficients from this tick's geometry and the set in use
;   (golden.local_coefficients): the own column j (Q1.15), the linear mask M, the quadratic
;   form qf = rnd15(j^T K M j) (1/16 N/m), lever^2, kq = rnd15(qf lever^2), bq =
;   rnd15(b lever^2), then kc, bc by the build's constants (LOCAL_KC*, LOCAL_BC*, shift
;   LOCAL_SH).
;   in:  law_x's products, v_x, v_r, v_rc (law_pre), v_e (STIFF_AXIS, law_part), axis_no,
;        IX -> parameter set;  out: l_nkc, l_nbc (local_install takes them; 0 without a
;        loop, LOCAL_N = 0)
;   clobbers: AF, BC, DE, HL, IY
;   T-states: see `impctl cycles` (routine "local_coef")
; ---------------------------------------------------------------------------------------------
local_coef:
        ld a, LOCAL_N
        or a
        ret z                           ; no loop: none (they stay 0)
        call elim_e8                    ; v_lim of this set
        ld hl, 0
        ld (l_acc), hl
        ld (l_acc+2), hl
        ld a, (axis_no)
        cp 2
        jp z, lc_col2
        jp nc, lc_col3
        ld hl, (v_sth)                  ; ---- axis 1: j = (-sin th, cos th, 0) ----
        call neg16
        ld (l_j), hl
        ld hl, (v_cth)
        ld (l_j+2), hl
        LC_ERR 0
        LC_ERR 1
        LC_DIAG 0
        LC_DIAG 1
        LC_OFF 0, 1, 0
        ld hl, (v_rc)                   ; lever r cos(phi)
        jp lc_lever
lc_col2:                                ; ---- axis 2: j = (-sc, -ss, cos ph) ----
        ld hl, (v_sc)
        call neg16
        ld (l_j), hl
        ld hl, (v_ss)
        call neg16
        ld (l_j+2), hl
        ld hl, (v_cph)
        ld (l_j+4), hl
        LC_ERR 0
        LC_ERR 1
        LC_ERR 2
        call lc_terms
        ld hl, (v_r)                    ; lever r
lc_lever:
        call sq16
        call rnd14
        jp lc_lev2
lc_col3:                                ; ---- axis 3: j = (cc, cs, sin ph) ----
        ld hl, (v_cc)
        ld (l_j), hl
        ld hl, (v_cs)
        ld (l_j+2), hl
        ld hl, (v_sph)
        ld (l_j+4), hl
        ld hl, (v_e)                    ; the stiffness share's own clamped error
        LC_MASK 0
        ld hl, (v_e+2)
        LC_MASK 1
        ld hl, (v_e+4)
        LC_MASK 2
        call lc_terms
        ld hl, 4000h                    ; lever 1: lever^2 = 2^14 (2^-14 m^2), and
        ld (l_lev2), hl                 ; rnd15(v 2^14) = (v + 1) >> 1, no product
        ld hl, (l_acc)
        ld de, (l_acc+2)
        call rnd15                      ; qf
        call lc_half                    ; kq
        jr lc_kq
lc_lev2:
        ld (l_lev2), hl
        ld hl, (l_acc)
        ld de, (l_acc+2)
        call rnd15                      ; qf
        ld de, (l_lev2)
        call mul16s
        call rnd15                      ; kq
lc_kq:
        ld bc, lc_kc_tab
        call lc_page
        call mulk
        call lc_round                   ; kc = rnd_sh(kq KC)
        ld (l_nkc), hl
        ld hl, (l_lev2)
        ld bc, lc_bc_tab
        call lc_page
        call mulk
        call rnd15                      ; lb = rnd15(lev2 BC)
        ld e, (ix+P_B)
        ld d, (ix+P_B+1)
        call mul16s
        call lc_round                   ; bc = rnd_sh(b lb)
        ld (l_nbc), hl
        ret

lc_terms:                               ; the six terms of a full column (axes 2 and 3)
        LC_DIAG 0
        LC_DIAG 1
        LC_DIAG 2
        LC_OFF 0, 1, 0
        LC_OFF 0, 2, 2
        LC_OFF 1, 2, 4
        ret

; lc_half -- HL = rnd15(HL 2^14) = (HL + 1) >> 1 (arithmetic; 7FFFh gives 4000h).
;   clobbers: AF
lc_half:
        inc hl
        ld a, h
        cp 80h
        jr nz, lh_shift
        ld a, l
        or a
        jr nz, lh_shift
        ld hl, 4000h                    ; 7FFFh + 1: 8000h taken as +32768
        ret
lh_shift:
        sra h
        rr l
        ret

; lc_page -- B = the page of the own axis's constant's products (mulk) from the table at BC.
;   clobbers: AF, BC
lc_page:
        ld a, (axis_no)
        dec a
        and 3
        add a, c
        ld c, a
        ld a, b
        adc a, 0
        ld b, a
        ld a, (bc)
        ld b, a
        ret

; lc_round -- HL = rnd_LOCAL_SH(DE:HL) (10..15).  clobbers: AF, DE
lc_round:
        ld a, LOCAL_SH
        cp 15
        jp z, rnd15
        cp 14
        jp z, rnd14
        cp 13
        jp z, rnd13
        cp 12
        jp z, rnd12
        cp 11
        jp z, rnd11
        jp rnd10

; lc_acc -- l_acc = sat32(l_acc + DE:HL).  clobbers: AF, BC, DE, HL
lc_acc:
        ACC32 l_acc, adc
        ld (l_acc), hl
        ld (l_acc+2), de
        ret

lc_kc_tab:                              ; the pages of each axis's products (mulk)
        DB MK_LOCAL_KC1, MK_LOCAL_KC2, MK_LOCAL_KC3, MK_LOCAL_KC1
lc_bc_tab:
        DB MK_LOCAL_BC1, MK_LOCAL_BC2, MK_LOCAL_BC3, MK_LOCAL_BC1
