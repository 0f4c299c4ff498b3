; law.asm -- the impedance law of one axis, in fixed point (formats: impctl.firmware.formats).
;
;   tau_i = lever_i * ( j_i . (K (X0 - X)clamped + sum of hills + F) - b * v_i )  (+ g_i(q))
;
; X = L(q) from the joint counts, j_i the unit direction of this axis's Jacobian column,
; lever_i its length (r cos(phi), r, 1), v_i = lever_i * qdot_i the end-point speed along it.
; Because the spherical arm's Jacobian columns are mutually orthogonal, isotropic damping
; b (V0 - V) needs only this axis's own rate: j_i . V = lever_i * qdot_i.

; SRA_AHL n -- the 24-bit A:HL shifted right arithmetically by n.  clobbers: F
SRA_AHL MACRO n
        REPT n
        sra a
        rr h
        rr l
        ENDM
        ENDM

; The law's products of two stored operands (mul16s, DE:HL = a b), inlined.

; PROD_TO u, w, dst -- the 32-bit product of the words at u and w, stored at dst (low word
;   first).  clobbers: AF, BC, DE, HL
PROD_TO MACRO u, w, dst
        ld hl, (u)
        ld de, (w)
        call mul16s
        ld (dst), hl
        ld (dst+2), de
        ENDM

; LIMIT_U top -- HL (s16) clamped to [0, top], top a constant in 1..32767 (a limit from the
;   parameter set, as golden.output clamps it).  clobbers: AF
LIMIT_U MACRO top
        LOCAL below0, done
        bit 7, h
        jr nz, below0
        ld a, l
        sub top & 0FFh
        ld a, h
        sbc a, top >> 8
        jr c, done              ; below top: kept
        ld hl, top
        jr done
below0: ld hl, 0
done:
        ENDM

; ACC32 src, op -- DE:HL = sat32(DE:HL + the s32 at src) (op adc) or sat32(DE:HL - it) (op sbc),
;   inline: the top word's overflow flag tells a sum that does not fit (add32_ovf).
;   clobbers: AF, BC
ACC32   MACRO src, op
        ld bc, (src)
        or a
        op hl, bc
        ex de, hl
        ld bc, (src+2)
        op hl, bc
        ex de, hl
        call pe, add32_ovf
        ENDM

; PROD_PUSH u, w -- the product of the words at u and w (mul16s) pushed, high word first.
;   clobbers: AF, BC, DE, HL
PROD_PUSH MACRO u, w
        ld hl, (u)
        ld de, (w)
        call mul16s
        push de
        push hl
        ENDM

; PROD_POP u, w, op -- DE:HL = sat32(u w + the s32 PROD_PUSH left on the stack) (op adc) or
;   sat32(u w - it) (op sbc), the s32 popped.  clobbers: AF, BC
PROD_POP MACRO u, w, op
        ld hl, (u)
        ld de, (w)
        call mul16s
        pop bc
        or a
        op hl, bc
        ex de, hl
        pop bc
        op hl, bc
        ex de, hl
        call pe, add32_ovf
        ENDM

; ---------------------------------------------------------------------------------------------
; law_own -- what this axis can form before the other axes' states arrive: the sin and cos
;   of its own angle (axis 1: theta, axis 2: phi; law_x computes the rest), or on axis 3
;   (STIFF_AXIS) what its stiffness share takes from the set in use alone (stiff_pre).
;   in: rx_pos (own slot), axis_no, p_u;  out: v_sth, v_cth or v_sph, v_cph; axis 3: v_lim,
;   v_a;  clobbers: AF, BC, DE, HL (axis 3: IX = p_u)
; ---------------------------------------------------------------------------------------------
law_own:
        ld a, (axis_no)
        cp 2
        jr z, lo_ph
        jr c, lo_th
        ld ix, (p_u)
        jp stiff_pre
lo_th:
        ld hl, (rx_pos)
        call sin16
        ld (v_sth), hl
        ld hl, (rx_pos)
        call cos16
        ld (v_cth), hl
        ret
lo_ph:
        ld hl, (rx_pos + 2)
        call sin16
        ld (v_sph), hl
        ld hl, (rx_pos + 2)
        call cos16
        ld (v_cph), hl
        ret

; ---------------------------------------------------------------------------------------------
; law_x -- the geometry every axis needs: r, sin/cos of theta and phi, cos(phi) cos(theta),
;   cos(phi) sin(theta), r cos(phi) and X = L(q) (golden.geometry).
;   in:       in_th, in_ph, in_rho (joint counts), law_own's pair
;   out:      v_r, v_sph, v_cc, v_cs, v_x (3 x s32, Q3.29) on every axis; v_sth, v_cth on
;             axis 1 (its column), v_cph on axes 1 (its lever) and 2 (column, gravity), v_sc,
;             v_ss on axis 2: what an axis does not use is left as it was; r cos(phi) is
;             formed by law_pre on axis 1, the only axis that needs it
;   clobbers: AF, BC, DE, HL
;   T-states: see `impctl cycles` (routine "law_x")
; ---------------------------------------------------------------------------------------------
law_x:
        ld hl, (in_rho)
        bit 7, h
        jr z, law_r
        ld hl, 7FFFh
law_r:
        ld (v_r), hl
        ld a, (axis_no)                 ; law_own has the own angle's pair already, and
        dec a                           ; each axis forms only what it uses:
        jr z, law_x_ph                  ; axis 1 both of phi (X, its lever r cos phi),
        dec a
        jr z, law_x_pr                  ; axis 2 neither of theta (its column: sc, ss),
        ld hl, (in_ph)                  ; axis 3 sin phi alone (X_z, its column)
        call sin16
        ld (v_sph), hl
        jr law_x_pr
law_x_ph:
        ld hl, (in_ph)
        call sin16
        ld (v_sph), hl
        ld hl, (in_ph)
        call cos16
        ld (v_cph), hl
law_x_pr:                               ; cc, cs by the product-to-sum identities:
        ld hl, (in_th)                  ; cos phi cos theta = (cos(th-ph) + cos(th+ph)) / 2,
        ld de, (in_ph)                  ; cos phi sin theta = (sin(th+ph) + sin(th-ph)) / 2,
        or a                            ; from the unrounded Q1.17 interpolations
        sbc hl, de
        ld (v_d), hl                    ; th - ph
        ld hl, (in_th)
        add hl, de
        ld (v_d+2), hl                  ; th + ph
        ld hl, (v_d)
        call cos17
        ld (v_t32), hl
        ld (v_t32+2), a
        ld hl, (v_d+2)
        call cos17
        call half_pair
        ld (v_cc), hl
        ld (v_ss), de                   ; axis 2: sin phi sin theta = (cos(th-ph) - cos(th+ph)) / 2
        ld hl, (v_d+2)
        call sin17
        ld (v_t32), hl
        ld (v_t32+2), a
        ld hl, (v_d)
        call sin17
        call half_pair
        ld (v_cs), hl
        ld (v_sc), de                   ; axis 2: sin phi cos theta = (sin(th+ph) - sin(th-ph)) / 2
        ; X = (r cc, r cs, h + r sin phi), Q3.29
        PROD_TO v_r, v_cc, v_x
        PROD_TO v_r, v_cs, v_x+4
        ld hl, (v_r)
        ld de, (v_sph)
        call mul16s
        ld bc, H_Q29_LO
        add hl, bc
        ld (v_x+8), hl
        ex de, hl
        ld bc, H_Q29_HI
        adc hl, bc
        ld (v_x+10), hl
        ret

; The stiffness share's repeated steps (law_part), inlined.

; STIFF_A row, ka, kb -- v_a + row = sat16(k_ii - k_a - k_b): K's modified diagonal, entry row/2
STIFF_A MACRO row, ka, kb
        ld l, (ix+P_KD+row)
        ld h, (ix+P_KD+row+1)
        ld e, (ix+P_KO+ka)
        ld d, (ix+P_KO+ka+1)
        call sub_sat16
        ld e, (ix+P_KO+kb)
        ld d, (ix+P_KO+kb+1)
        call sub_sat16
        ld (v_a+row), hl
        ENDM

; STIFF_T e1, e2, ko, t -- v_t3 + t = k_ij (e_i + e_j), the off-diagonal entry at P_KO + ko
STIFF_T MACRO e1, e2, ko, t
        ld hl, (v_e+e1)
        ld de, (v_e+e2)
        call add_sat16
        ld e, (ix+P_KO+ko)
        ld d, (ix+P_KO+ko+1)
        call mul16s
        ld (v_t3+t), hl
        ld (v_t3+t+2), de
        ENDM

; STIFF_ROW row, ta, tb -- v_part + row = sat16(rnd12(a_i e_i + t_a + t_b) + F_cmd,row)
;   (k 2^-2 N/m times e 2^-17 m is 2^-19 N: golden.STIFF_SHIFT = 12 to the share's 2^-7 N)
STIFF_ROW MACRO row, ta, tb
        ld hl, (v_a+row)
        ld de, (v_e+row)
        call mul16s
        ACC32 v_t3+ta, adc
        ACC32 v_t3+tb, adc
        call rnd12
        ld e, (ix+P_FORCE+row)
        ld d, (ix+P_FORCE+row+1)
        call add_sat16                  ; + the commanded force
        ld (v_part+row), hl
        ENDM

; ---------------------------------------------------------------------------------------------
; law_part -- this axis's share of F (golden.partial): STIFF_AXIS the stiffness
;   K clamp(X0 - X), the commanded force and, with FLAG_GRAVITY, the sliding mass's weight
;   along z; HILL0_AXIS hill 0, HILL1_AXIS hill 1 (each only with its FLAG_OBS bit).
;   in:       v_x (law_x), IX -> parameter set; STIFF_AXIS: v_lim, v_a (stiff_pre, which
;             law_own ran on the same set)
;   out:      v_part (3 x s16, 2^-7 N); STIFF_AXIS: v_e (2^-17 m), v_t3; hills: v_f32 (the
;             force before its rounding, inside the hill)
;   clobbers: AF, BC, DE, HL, IY
;   T-states: see `impctl cycles` (routine "law_part")
; ---------------------------------------------------------------------------------------------
law_part:
        ld a, (axis_no)
        cp HILL0_AXIS
        jp z, lp_hill0
        cp HILL1_AXIS
        jp z, lp_hill1
        jp lp_stiff

; ---------------------------------------------------------------------------------------------
; stiff_pre -- what the stiffness share takes from the parameter set alone, formed while the
;   other axes' states are on their way (law_own): the error clamp in e's units and K's
;   modified diagonal.
;   in: IX -> parameter set;  out: v_lim, v_a (3 x s16);  clobbers: AF, DE, HL
; ---------------------------------------------------------------------------------------------
stiff_pre:
        call elim_e8
        STIFF_A 0, 0, 2                 ; a_i = k_ii - k_ij - k_ik (golden.stiffness_force)
        STIFF_A 2, 0, 4
        STIFF_A 4, 2, 4
        ret
; elim_e8 -- the error clamp in e's units: v_lim = E8 = 8 max(0, elim), at most 32760
;   (clamping X0 - X to +-elim << 15 and then rounding equals rounding and then clamping to
;   +-E8: the rounding is monotonic and keeps multiples of 2^12).
;   in: IX -> parameter set;  out: v_lim;  clobbers: AF, HL
elim_e8:
        ld l, (ix+P_ELIM)
        ld h, (ix+P_ELIM+1)
        bit 7, h
        jr z, law_lim
        ld hl, 0
law_lim:
        ld a, h
        and 0F0h
        jr z, law_lim8
        ld hl, 0FFFh
law_lim8:
        add hl, hl
        add hl, hl
        add hl, hl
        ld (v_lim), hl
        ret
lp_stiff:
        ; e = clamp(rnd12(X0 - X)) (golden.clamped_error)
        ld l, (ix+P_X0)
        ld h, (ix+P_X0+1)
        ld iy, v_x
        call err_j
        ld (v_e), hl
        ld l, (ix+P_X0+2)
        ld h, (ix+P_X0+3)
        ld iy, v_x+4
        call err_j
        ld (v_e+2), hl
        ld l, (ix+P_X0+4)
        ld h, (ix+P_X0+5)
        ld iy, v_x+8
        call err_j
        ld (v_e+4), hl
        ; K e by six products (golden.stiffness_force): with a_i = k_ii - k_ij - k_ik
        ; (stiff_pre), t_ij = k_ij (e_i + e_j), F_i = a_i e_i + t_ij + t_ik  (2^-21 N)
        STIFF_T 0, 2, 0, 0
        STIFF_T 0, 4, 2, 4
        STIFF_T 2, 4, 4, 8
        STIFF_ROW 0, 0, 4
        STIFF_ROW 2, 0, 8
        STIFF_ROW 4, 4, 8
        ld a, (ix+P_FLAGS)
        and FLAG_GRAVITY
        ret z
        ld de, GMS_Q                    ; the sliding mass's weight, 2^-7 N, along z
        call add_sat16
        ld (v_part+4), hl
        ret
lp_hill0:
        call lp_clr
        ld a, (ix+P_FLAGS)
        and FLAG_OBS0
        ret z
        push ix
        pop hl
        ld de, P_O0C
        add hl, de
        jp obstacle                     ; v_part = rnd15 of the hill's force, inside it
lp_hill1:
        call lp_clr
        ld a, (ix+P_FLAGS)
        and FLAG_OBS1
        ret z
        push ix
        pop hl
        ld de, P_O1C
        add hl, de
        jp obstacle
lp_clr:                                 ; v_part = 0 (outside the hill, or no hill)
        ld hl, 0
        ld (v_part), hl
        ld (v_part+2), hl
        ld (v_part+4), hl
        ret

; ---------------------------------------------------------------------------------------------
; law_pre -- what the output needs besides F (golden.output): v, this axis's end-point speed
;   along its column, the damping force b v along it, and axis 2's boom gravity torque. It
;   needs no partial force: the hill axes run it while the stiffness share is on its way.
;   in:       in_dq, v_r, v_rc (law_x), axis_no, IX -> parameter set
;   out:      v_v (2^-13 m/s), v_dmp = sat32((b v) << 2) (2^-22 N), v_grv (axis 2 with
;             FLAG_GRAVITY: cos(phi) gp0, 2^-21 N m; else 0)
;   clobbers: AF, BC, DE, HL
;   T-states: see `impctl cycles` (routine "law_pre")
; ---------------------------------------------------------------------------------------------
law_pre:
        ld a, (axis_no)
        cp 3
        jr z, pre_v3
        dec a
        jr nz, pre_no_rc
        ld hl, (v_r)                    ; axis 1's lever: r cos(phi)
        ld de, (v_cph)
        call mul16s
        call rnd15
        ld (v_rc), hl
pre_no_rc:
        ld hl, (in_dq)                  ; omega = rnd8(dq CW_Q) (2^-12 rad/s)
        ld b, MK_CW_Q
        call mulk
        call rnd8
        ex de, hl
        ld hl, (v_rc)                   ; v = rnd13(lever omega): lever r cos(phi) or r
        ld a, (axis_no)
        dec a
        jr z, pre_lev
        ld hl, (v_r)
pre_lev:
        call mul16s
        call rnd13
        jr pre_v
pre_v3:
        ld hl, (in_dq)                  ; v = rnd8(dq CR_Q)
        ld b, MK_CR_Q
        call mulk
        call rnd8
pre_v:
        ld (v_v), hl
; law_dmp -- law_pre's second half: v_dmp and v_grv from v_v (with IX's set: the safe set's
;   damping when a tick falls back to it after v was formed).  clobbers: AF, BC, DE, HL
law_dmp:
        ld de, (v_v)
        ld l, (ix+P_B)
        ld h, (ix+P_B+1)
        call mul16s
        ld a, d                         ; (b v) << 2, saturated: bits 31..29 all equal fit
        add a, 20h
        and 0C0h
        jr z, dmp_fit
        ld b, 2
        call shl_sat                    ; saturates
        jr dmp_st
dmp_fit:
        add hl, hl
        rl e
        rl d
        add hl, hl
        rl e
        rl d
dmp_st:
        ld (v_dmp), hl
        ld (v_dmp+2), de
        ld hl, 0
        ld (v_grv), hl
        ld (v_grv+2), hl
        ld a, (axis_no)
        cp 2
        ret nz
        ld a, (ix+P_FLAGS)
        and FLAG_GRAVITY
        ret z
        ld hl, (v_cph)
        ld b, MK_GP0_Q
        call mulk
        ld (v_grv), hl
        ld (v_grv+2), de
        ret

; ---------------------------------------------------------------------------------------------
; law_out -- this tick's torque command from F (golden.output): the projection of F onto this
;   axis's Jacobian column less the damping force, times the lever (+ the boom's gravity
;   torque on axis 2), DAC scaling and the clamp to +-4096 (the limits are the write's:
;   local_install).
;   in:       v_f (3 x s16, 2^-7 N: the sum of the three partials), law_x's and law_pre's
;             outputs, axis_no, IX -> parameter set
;   out:      v_base (s16, DAC counts - 2048, +-4096), v_p, v_tau32, v_tau16
;   clobbers: AF, BC, DE, HL
;   T-states: see `impctl cycles` (routine "law_out")
; ---------------------------------------------------------------------------------------------
law_out:
        ld hl, (v_f)                    ; F = (0, 0, Fz) (the safe impedance's): the
        ld a, h                         ; horizontal products are zero, skipped
        or l
        ld hl, (v_f+2)
        or h
        or l
        jp z, out_vert
        ld a, (axis_no)
        cp 2
        jr z, out2
        jr nc, out3
        PROD_PUSH v_sth, v_f            ; ---- axis 1: p32 = c_th F_y - s_th F_x ----
        PROD_POP v_cth, v_f+2, sbc
        jp out_d
out2:                                   ; ---- axis 2: p32 = c_ph F_z - (sc F_x + ss F_y) ----
        PROD_PUSH v_sc, v_f             ; sc = sin phi cos theta, ss = sin phi sin theta
        PROD_POP v_ss, v_f+2, adc       ; (law_x: the identities, no product of products)
        push de
        push hl
        PROD_POP v_cph, v_f+4, sbc
        jp out_d
out3:                                   ; ---- axis 3: p32 = cc F_x + cs F_y + s_ph F_z ----
        PROD_PUSH v_cc, v_f
        PROD_POP v_cs, v_f+2, adc
        push de
        push hl
        PROD_POP v_sph, v_f+4, adc
        jr out_d
out_vert:                               ; F = (0, 0, Fz): p32 = 0, c_ph Fz or s_ph Fz
        ld a, (axis_no)
        ld hl, (v_cph)
        cp 2
        jr z, out_v2
        ld hl, 0
        ld d, h
        ld e, l
        jr c, out_d
        ld hl, (v_sph)
out_v2:
        ld de, (v_f+4)
        call mul16s
out_d:                                  ; p32 -= the damping force
        ACC32 v_dmp, sbc
        ld a, (axis_no)
        cp 3
        jr z, law_tau                   ; axis 3: the force is its torque
        call rnd15                      ; tau32 = lever rnd15(p32) (+ v_grv)
        ld (v_p), hl
        ex de, hl
        ld hl, (v_rc)
        ld a, (axis_no)
        dec a
        jr z, out_lev
        ld hl, (v_r)
out_lev:
        call mul16s
        ACC32 v_grv, adc
law_tau:        ; to DAC counts
        ld (v_tau32), hl
        ld (v_tau32+2), de
        ld a, (axis_no)
        cp 1
        jr nz, law_tau2
        call rnd12
        ld b, MK_DAC_K1
        jr law_dac
law_tau2:
        cp 2
        jr nz, law_tau3
        call rnd13
        ld b, MK_DAC_K2
        jr law_dac
law_tau3:
        call rnd14
        ld b, MK_DAC_K3
law_dac:
        ld (v_tau16), hl
        call mulk
        call rnd16
        ld de, 4096
        call clamp16            ; |counts| <= 4096, so that a write's change fits
        ld (v_base), hl         ; before the limits: local_install limits and writes it
        ret


; ---------------------------------------------------------------------------------------------
; err_j -- one component of the clamped equilibrium error (golden.clamped_error):
;   e_j = clamp(rnd12(sat32((X0_j << 15) - X_j)), +-E8), where rnd12(d) = (d >> 12) + bit 11 of d
;   (no carry out of the top: d may be the saturated extreme).
;   in:       HL = X0_j (Q2.14), IY -> X_j (Q3.29), v_lim = E8 (0..32767)
;   out:      HL = e_j (2^-17 m)
;   clobbers: AF, BC, DE
;   T-states: about 330
; ---------------------------------------------------------------------------------------------
err_j:
        call s16_shl15
        call sub32_iy                   ; DE:HL = d = sat32((X0 << 15) - X)
        ld a, h
        and 08h
        ld c, a                         ; C = bit 11 of d (the rounding bit)
        ld l, h
        ld h, e
        ld a, d                         ; A:HL = d >> 8
        SRA_AHL 4                       ; A:HL = d >> 12 (A the sign and top bits)
        ld b, a
        ld a, c
        or a
        jr z, ej_r
        inc hl
        ld a, h
        or l
        jr nz, ej_r
        inc b                           ; B:HL = rnd12(d), 24-bit signed
ej_r:                                   ; clamp B:HL to +-E8
        ld de, (v_lim)
        ld a, b
        or a
        jr z, ej_b0
        inc a
        jr z, ej_bff
        bit 7, b
        jr z, ej_max                    ; far above
ej_min:
        ld hl, 0
        or a
        sbc hl, de                      ; -E8
        ret
ej_b0:                                  ; 0 .. 65535
        bit 7, h
        jr nz, ej_max
        push hl
        sbc hl, de                      ; (CF clear) HL - E8
        pop hl
        ret c
ej_max:
        ex de, hl                       ; E8
        ret
ej_bff:                                 ; -65536 .. -1
        bit 7, h
        jr z, ej_min
        push hl
        or a
        adc hl, de                      ; V + E8 (no overflow)
        pop hl
        ret p
        jr ej_min


; ---------------------------------------------------------------------------------------------
; add_sat16 -- HL = sat16(HL + DE);  sub_sat16 -- HL = sat16(HL - DE).  clobbers: AF
;   T-states: 36 / 38 without overflow (RET included)
; ---------------------------------------------------------------------------------------------
add_sat16:
        or a
        adc hl, de
        ret po
sat16_ovf:                              ; HL + DE overflowed (the inline sums call it)
        ld hl, 7FFFh                    ; overflow: the sign of DE is the true sign
        bit 7, d
        ret z
        inc hl
        ret
sub_sat16:
        or a
        sbc hl, de
        ret po
        ld hl, 7FFFh                    ; overflow: the true sign is the opposite of DE's
        bit 7, d
        ret nz
        inc hl
        ret

; ---------------------------------------------------------------------------------------------
; half_pair -- HL = half_sum15 of (the 24-bit value at v_t32, A:HL); on axis 2 also
;   DE = half_dif15 of them (golden.half_dif15: v_t32 - A:HL), the two sin phi products of its
;   column; elsewhere DE is left undefined.
;   clobbers: AF, BC, DE;  T-states: about 170 (axis 2: about 330)
; ---------------------------------------------------------------------------------------------
half_pair:
        ld c, a
        ld a, (axis_no)
        cp 2
        ld a, c
        jr nz, half_sum15               ; only the sum
        push hl
        call half_sum15                 ; (keeps C)
        ex (sp), hl                     ; the sum kept, HL = the second value's low word
        ld b, c
        ex de, hl
        ld hl, (v_t32)
        or a
        sbc hl, de
        ld a, (v_t32+2)
        sbc a, b                        ; A:HL = the difference (|diff| <= 2^18)
        call hs_round
        ex de, hl
        pop hl
        ret

; ---------------------------------------------------------------------------------------------
; half_sum15 -- HL = (A:HL + the 24-bit value at v_t32 + 4) >> 3: the mean of two Q1.17
;   values, rounded half up to Q1.15 (golden.half_sum15). The table tops out at 32767, so
;   |each| <= 131068 and the result always fits s16 (golden's saturation never acts).
;   clobbers: AF, B, DE;  T-states: about 130
; ---------------------------------------------------------------------------------------------
half_sum15:
        ld b, a
        ld de, (v_t32)
        add hl, de
        ld a, (v_t32+2)
        adc a, b                        ; A:HL = the sum (|sum| <= 2^18)
hs_round:                               ; HL = (A:HL + 4) >> 3
        ld de, 4
        add hl, de
        adc a, 0                        ; + 2^2
        SRA_AHL 3                       ; A:HL >> 3: bits 17..3 of the sum, in HL
        ret
