; hill.asm -- the force of one obstacle hill (Hogan's potential hill with finite support),
; golden model: impctl.firmware.golden.obstacle_force.

; The repeated steps of `obstacle`, once each (inlined for speed: a CALL would cost 27 T).

; ABS_HL -- HL = |HL|.  clobbers: AF
ABS_HL  MACRO
        LOCAL pos
        bit 7, h
        jr z, pos
        xor a
        sub l
        ld l, a
        sbc a, a
        sub h
        ld h, a
pos:
        ENDM

; SQ_HL -- the three table squares of HL = 256 h + l >= 0 (sq16 inline): BC = h h, DE = l l,
;   HL = 2 h l (from (h - l)^2).  clobbers: AF
SQ_HL   MACRO
        LOCAL pos
        ld a, h
        sub l
        jr nc, pos
        neg
pos:    ld b, h
        ld c, l
        ld l, a
        ld h, MQ_S0
        ld e, (hl)
        inc h
        ld d, (hl)              ; DE = (h - l)^2
        ld l, b
        ld b, (hl)
        dec h
        ld a, (hl)
        ld l, c
        ld c, a                 ; BC = h h
        ld a, (hl)
        inc h
        ld h, (hl)
        ld l, a                 ; HL = l l
        push hl
        add hl, bc
        or a
        sbc hl, de              ; HL = 2 h l
        pop de                  ; DE = l l
        ENDM

; SQ_SUM -- after SQ_HL: DE:HL = 65536 BC + 256 HL + DE, the square.  clobbers: AF
SQ_SUM  MACRO
        ld a, d
        add a, l
        ld d, a                 ; byte 1
        ld a, c
        adc a, h
        ld h, d
        ld l, e                 ; HL = bytes 1, 0
        ld e, a                 ; byte 2
        ld a, b
        adc a, 0
        ld d, a                 ; byte 3
        ENDM

; HILL_D j, rim, done -- v_d + 2 j = HL = d_j = rnd13(X_j - (c_j << 15)), 2^-16 m (IY -> the
;   record); to `rim` (HILL_RIM, which comes back to `done` or leaves the hill) when
;   |X_j - c_j| >= 0.5 m or lies within 2^-4 m of +0.5 m.  clobbers: AF, BC
HILL_D  MACRO j, rim, done
        LOCAL cpos
        ld c, (iy+2*j)
        ld b, (iy+2*j+1)        ; BC = c_j
        sra b
        rr c                    ; BC = c_j >> 1: bytes 2, 3 of c_j << 15; CF = its bit 15
        ld hl, (v_x+4*j+2)
        ld a, (v_x+4*j+1)
        jr nc, cpos
        sub 80h
cpos:   sbc hl, bc              ; H:L:A = bytes 3..1 of X_j - (c_j << 15)
        ld c, a
        ld a, h
        add a, 10h
        cp 1Fh
        jp nc, rim              ; |X_j - c_j| >= 0.5 m, or within 2^-4 m of +0.5 m
        ld a, c
        REPT 3
        add a, a
        adc hl, hl
        ENDM                    ; HL = bits 28..13
        add a, a                ; CF = bit 12: round half up (no overflow below 0F000000h)
        jr nc, done
        inc hl
done:   ld (v_d+2*j), hl
        ENDM

; HILL_RIM rim, done -- HILL_D's rare case: outside, or d32 in [0F000000h, 10000000h)
;   (bytes 3..1 = 0Fxxxxh), rounded and saturated to 32767
HILL_RIM MACRO rim, done
rim:    ret nz                  ; outside (A >= 20h)
        ld a, c
        ld c, 0
        REPT 3
        add a, a
        adc hl, hl
        ENDM
        add a, a
        ld b, c
        adc hl, bc
        jp po, done
        dec hl                  ; 2^15 -> 32767
        jp done
        ENDM

; HILL_F j, l_sat, l_add -- v_f32 + 4 j = sat32((s d_j) << 3) (2^-22 N) and
;   v_part + 2 j = rnd15 of it (2^-7 N), with the operands of s d_j in HL, DE (the rare
;   saturation out of line: HILL_F_SLOW)
HILL_F  MACRO j, l_sat, l_add
        call mul16s             ; s d_j (2^-19 N), |.| <= 2^30
        ld a, d
        add a, 10h
        and 0E0h
        jp nz, l_sat             ; << 3 does not fit 32 bits
        REPT 3
        add hl, hl
        rl e
        rl d
        ENDM
l_add:  ld (v_f32+4*j), hl
        ld (v_f32+4*j+2), de
        call rnd15
        ld (v_part+2*j), hl
        ENDM

HILL_F_SLOW MACRO l_sat, l_add
l_sat:  call ob_fsat
        jp l_add
        ENDM

; ---------------------------------------------------------------------------------------------
; obstacle -- one hill's force  s d,  s = gain (1 - |d|^2 iota)^2,  d = X - c, and its share
;   of F rounded: the hill axis's partial (golden.partial). The hill's scalar s (2^-3 N/m) is
;   formed once, so the force costs one multiply per axis. Bit for bit golden.obstacle_force:
;     d_j = rnd13(X_j - c_j << 15)  (2^-16 m; out if |X_j - c_j| >= 0.5 m),
;     d2 = sum d_j^2 (exact; out if >= 2^30), d2_16 = rnd13(d2) below 2^28, else rnd15(d2),
;     u = rnd10 / rnd8 of d2_16 iota (out unless 0 <= u < 32767), w = rnd15((32767 - u)^2),
;     s = rnd14(gain w), v_f32[j] = sat32((s d_j) << 3), v_part[j] = rnd15(v_f32[j]).
;   The three d_j^2 and om^2 are sq16's three table squares inline (the running sum d2 on the
;   stack, d_2 squared first from the register it was formed in); only the five other products
;   call math.asm (mul16s, relied on to keep IX, IY, SP and this routine's RAM); offsets,
;   roundings and range checks are inline.
;   in:       HL -> hill record: centre (3 x Q2.14), iota (2^-6 1/m^2), gain (2^-2 N/m)
;   out:      v_f32 = the force (2^-22 N), v_part = it rounded (2^-7 N); both unchanged
;             outside the hill (|d| >= 0.5 m on an axis, |d|^2 >= 0.25 m^2, or
;             |d|^2 iota >= 1), where the caller has cleared v_part
;   RAM:      v_d (d_j), v_w (s); 4 bytes of stack more
;   clobbers: AF, BC, DE, HL, IY (and whatever mul16s clobbers; IX is preserved)
;   T-states (including the CALL, measured with AxisHarness.call): outside on the first axis
;             195, on the third 665; |d|^2 >= 0.25 m^2 1 626; u >= 1 about 2 460; inside the
;             hill, the three roundings included, 6 596..6 799 (|d|^2 < 0.0625 m^2 at most
;             6 799, 0.0625 m^2 and more at most 6 703; 300 random points; mul16s 669..677)
; ---------------------------------------------------------------------------------------------
obstacle:
        push hl
        pop iy                  ; IY -> the hill record (mul16s keeps it)
        HILL_D 0, ob_d0r, ob_d0b
        HILL_D 1, ob_d1r, ob_d1b
        HILL_D 2, ob_d2r, ob_d2b            ; HL = d_2, squared first (the order of the sum is free)
        ABS_HL                  ; ---- d_2^2 (sq16 inline), |d| = 256 h + l:
        SQ_HL                   ; d^2 = 65536 h h + 256 (h h + l l - (h - l)^2) + l l
        SQ_SUM                  ; DE:HL = d_2^2 (<= 2^30)
        push de
        push hl                 ; the running sum d2 on the stack
        ld hl, (v_d+0)
        ABS_HL                  ; ---- d_0^2 (sq16 inline), |d| = 256 h + l:
        SQ_HL                   ; d^2 = 65536 h h + 256 (h h + l l - (h - l)^2) + l l
        SQ_SUM                  ; DE:HL = d_0^2 (<= 2^30)
        pop bc
        add hl, bc
        ex de, hl
        pop bc
        adc hl, bc              ; HL:DE = d_2^2 + d_0^2 (< 2^31)
        push hl
        push de
        ld hl, (v_d+2)
        ABS_HL                  ; ---- d_1^2 (sq16 inline), |d| = 256 h + l:
        SQ_HL                   ; d^2 = 65536 h h + 256 (h h + l l - (h - l)^2) + l l
        SQ_SUM                  ; DE:HL = d_1^2 (<= 2^30)
        pop bc
        add hl, bc
        ex de, hl
        pop bc
        adc hl, bc              ; HL:DE = d2 (< 3 2^30: unsigned, no carry out)
        ld a, h
        cp 40h
        ret nc                  ; |d|^2 >= 0.25 m^2 (golden's sat32 is >= 2^30 as well)
        cp 10h
        jr nc, ob_far
        ld a, d                 ; ---- d2 < 2^28: d2_16 = sat16(rnd13(d2)), 2^-19 m^2
        add a, 10h
        jr nc, ob_n1
        inc hl
ob_n1:  add a, a
        adc hl, hl
        add a, a
        adc hl, hl
        add a, a
        adc hl, hl              ; (d2 + 2^12) >> 13: at most 2^15
        jp p, ob_n2
        dec hl                  ; 2^15 -> 32767
ob_n2:
        ld e, (iy+6)
        ld d, (iy+7)
        call mul16s             ; u32 = d2_16 iota (2^-25)
        ld a, d
        cp 2
        ret nc                  ; negative, or >= 2^25: u >= 1
        ld a, h
        add a, 2
        jr nc, ob_n3
        inc de
ob_n3:  srl d                   ; (u32 + 2^9) >> 10 = (D:E:A) >> 2
        rr e
        rra
        srl d
        rr e
        rra
        ld d, e
        ld e, a                 ; DE = u (Q1.15, <= 2^15)
        jr ob_u
ob_far:                         ; ---- 2^28 <= d2 < 2^30: d2_16 = sat16(rnd15(d2)), 2^-17 m^2
        ld a, d
        add a, 40h
        jr nc, ob_f1
        inc hl
ob_f1:  rla
        adc hl, hl              ; (d2 + 2^14) >> 15: at most 2^15
        jp p, ob_f2
        dec hl
ob_f2:
        ld e, (iy+6)
        ld d, (iy+7)
        call mul16s             ; u32 = d2_16 iota (2^-23)
        ld a, d
        or a
        ret nz                  ; negative, or >= 2^24
        ld a, e
        add a, a
        ret c                   ; >= 2^23: u >= 1
        ld d, e
        ld e, h
        ld a, l
        add a, 80h
        jr nc, ob_u
        inc de                  ; DE = u = (u32 + 2^7) >> 8 (<= 2^15)
ob_u:
        ld hl, 7FFFh
        or a
        sbc hl, de              ; om = 32767 - u
        ret z
        ret m                   ; u >= 32767: outside
        SQ_HL                   ; ---- om^2 (sq16 inline, om > 0): om = 256 h + l,
                                ; om^2 = 65536 h h + 256 (h h + l l - (h - l)^2) + l l
        ld a, d
        add a, l
        ld l, a                 ; L = byte 1 of om^2 (< 2^30; byte 0 is below the rounding)
        ld a, c
        adc a, h
        ld e, a                 ; byte 2
        ld a, b
        adc a, 0
        ld d, a                 ; byte 3
        ld a, l
        add a, 40h
        jr nc, ob_w1
        inc de
ob_w1:  rla
        rl e
        rl d                    ; DE = w = (om^2 + 2^14) >> 15 (<= 32766)
        ld l, (iy+8)
        ld h, (iy+9)
        call mul16s             ; gain w, |.| < 2^30
        ld a, h                 ; s = sat16((gain w + 2^13) >> 14)
        add a, 20h
        jr nc, ob_s1
        inc de
ob_s1:  ld b, a
        ld a, d
        add a, 20h
        and 0C0h
        jp nz, ob_ssat          ; (D:E:B) >> 6 does not fit 16 bits
        ld a, b
        add a, a
        rl e
        rl d
        add a, a
        rl e
        rl d
ob_s2:  ld (v_w), de
        ld hl, (v_d+0)
        HILL_F 0, ob_f0s, ob_f0a
        ld hl, (v_w)
        ld de, (v_d+2)
        HILL_F 1, ob_f1s, ob_f1a
        ld hl, (v_w)
        ld de, (v_d+4)
        HILL_F 2, ob_f2s, ob_f2a
        ret
        HILL_F_SLOW ob_f0s, ob_f0a
        HILL_F_SLOW ob_f1s, ob_f1a
        HILL_F_SLOW ob_f2s, ob_f2a
ob_ssat:
        bit 7, d
        ld de, 7FFFh
        jp z, ob_s2
        inc de                  ; 8000h
        jp ob_s2
ob_fsat:                        ; DE:HL = sat32(DE:HL << 3) for an overflowing DE:HL
        bit 7, d
        ld hl, 0
        ld de, 8000h
        ret nz
        dec hl
        dec de
        ret
        HILL_RIM ob_d0r, ob_d0b
        HILL_RIM ob_d1r, ob_d1b
        HILL_RIM ob_d2r, ob_d2b
