; math.asm -- fixed-point primitives of the impctl axis firmware.
;
; Conventions: a 32-bit value travels in DE:HL (D = bits 31..24, L = bits 7..0) and lives in
; RAM little-endian. Rounding is "half up": add 2^(n-1), then shift right arithmetically by n.
; Every result saturates to the range of its storage instead of wrapping. The golden model
; (impctl.firmware.golden) mirrors each routine; tests compare them bit for bit.

; The steps of one byte product X Y = S[p][m] - D[p][n] in mul16s, each used two to four times.

; MQ_PAGE -- A = m = (A + C) >> 1 into L, H = the S page of its parity (``page`` for an even
;   sum, ``page`` + MQ_ODD for an odd one).  in: A = x, C = y.  clobbers: F
MQ_PAGE MACRO page
        LOCAL even
        add a,c
        rra                     ; A = m = (x + y) >> 1, CF = parity
        ld l,a
        ld h,page
        jr nc,even
        ld h,page + MQ_ODD
even:
        ENDM

; MQ_ADD -- DE += S[m]: the low byte at (HL), the high byte a page up (H + 1 on exit).
;   clobbers: AF
MQ_ADD  MACRO
        ld a,e
        add a,(hl)
        ld e,a
        inc h
        ld a,d
        adc a,(hl)
        ld d,a                  ; DE += S[m]
        ENDM

; MQ_N -- L = n = m - y, H to the D page that follows (in: L = m, C = y).  clobbers: AF
MQ_N    MACRO
        ld a,l
        sub c
        ld l,a                  ; n = m - y
        inc h
        ENDM

; MQ_SUB -- DE -= D[n]: the low byte at (HL), the high byte a page up (H + 1 on exit).
;   clobbers: AF
MQ_SUB  MACRO
        ld a,e
        sub (hl)
        ld e,a
        inc h
        ld a,d
        sbc a,(hl)
        ld d,a                  ; DE -= D[n]
        ENDM

; MQ_OPERANDS -- mul16s's operands, offset and paired: B = ah + 128, C = bl, D = bh + 128,
;   and on the stack (ah', bh') then (bh', al); DE = (bh', al).  in: HL = a, DE = b
MQ_OPERANDS MACRO
        ld a,h
        xor 80h
        ld b,a                  ; B = ah + 128
        ld a,d
        xor 80h
        ld d,a                  ; D = bh + 128
        ld c,e                  ; C = bl
        ld e,l                  ; DE = (bh', al)
        ld h,b
        ld l,d                  ; HL = (ah', bh')
        push hl
        push de
        ENDM

; MQ_LOW -- mul16s's first byte product, al bl (S0, D0), and the second's setup: A = ah',
;   B = byte 0 of the product, DE = al bl >> 8 (after MQ_OPERANDS).  clobbers: AF, DE, HL
MQ_LOW  MACRO
        ld a,e                  ; ---- al * bl (S0, D0) -> DE
        MQ_PAGE MQ_S0
        ld e,(hl)
        inc h
        ld d,(hl)              ; DE = S[m]
        sub c
        ld l,a                  ; n = m - y
        dec h
        dec h
        dec h              ; S0 high page -> D0 low page
        MQ_SUB
        ld a,b                  ; ---- X = al bl >> 8 + ah bl + 32768 (S1, D1, accumulated)
        ld b,e                  ; B = byte 0 of the product
        ld e,d
        ld d,0
        ENDM

; MQ_HIGH -- the rest of mul16s from its second byte product: DE:HL = the product, the
;   words MQ_OPERANDS pushed taken off the stack.  clobbers: AF, BC
MQ_HIGH MACRO
        MQ_PAGE MQ_S1
        MQ_ADD
        MQ_N
        MQ_SUB
        pop hl                  ; H = bh', L = al
        push de                 ; X
        ld a,h                  ; ---- bh al + 32768 (S1, D1) -> DE
        ld c,l
        MQ_PAGE MQ_S1
        ld e,(hl)
        inc h
        ld d,(hl)              ; DE = S[m]
        sub c
        ld l,a                  ; n = m - y
        inc h
        MQ_SUB
        pop hl                  ; X
        ld a,l
        add a,e
        ld c,a                  ; C = byte 1
        ld a,h
        adc a,d
        ld e,a
        ld d,0
        rl d                    ; DE = (X + bh al + 32768) >> 8
        ld h,c
        ld l,b                  ; HL = bytes 1, 0
        ex (sp),hl              ; H = ah', L = bh'
        ld a,h                  ; ---- bytes 3, 2 = DE + ah bh - 256 (S3, D0, accumulated)
        ld c,l
        MQ_PAGE MQ_S3
        MQ_ADD
        MQ_N
        MQ_SUB
        pop hl
        ENDM

; MUL16S -- mul16s inline, for an interrupt handler's products (no CALL and RET: 27 T).
;   in: HL = a, DE = b;  out: DE:HL = a b;  clobbers: AF, BC;  stack: 4 bytes
MUL16S  MACRO
        MQ_OPERANDS
        MQ_LOW
        MQ_HIGH
        ENDM

; ---------------------------------------------------------------------------------------------
; mul16s -- signed 16 x 16 -> 32 multiply by signed quarter squares, registers and stack only
;   (re-entrant: an interrupt handler may call it).
;   a = 256 ah + al, b = 256 bh + bl with ah, bh signed and al, bl unsigned bytes:
;   a b = al bl + 256 (ah bl + bh al) + 65536 ah bh. Each byte product X Y is read as
;   S[p][m] - D[p][n] (m = (x + y) >> 1, p its parity, n = m - y; x, y = X, Y + 128 for a
;   signed byte) from the generated mq_tab, whose tables bake in the sign offsets and a bias
;   (+32768 on ah bl and bh al, -256 on ah bh: the biases cancel in the 32-bit sum) so that
;   no sign correction and no sign extension is needed.
;   in:       HL = a, DE = b
;   out:      DE:HL = a * b (exact)
;   clobbers: AF, BC
;   T-states: 669 to 677 including the CALL (measured; 2 more per byte pair of odd sum)
;   stack:    4 bytes besides the return address
; ---------------------------------------------------------------------------------------------
mul16s:
        MUL16S
        ret

; ---------------------------------------------------------------------------------------------
; mul16s_hi -- a b less the product of the low bytes: mul16s without its first byte product
;   (golden.mul16s_hi), for sums whose result keeps only bits 15 and up (the local loop's
;   quadratic form: al bl < 2^16 moves it by less than two of its units).
;   in:       HL = a, DE = b
;   out:      DE:HL = a b - al bl (al, bl the unsigned low bytes; exact)
;   clobbers: AF, BC
;   T-states: about 90 fewer than mul16s (see `impctl cycles`)
; ---------------------------------------------------------------------------------------------
mul16s_hi:
        MQ_OPERANDS
        ld a,b                  ; A = ah'
        ld b,0                  ; byte 0: al bl taken as 0
        ld de,0
        MQ_HIGH
        ret

; ---------------------------------------------------------------------------------------------
; mulk -- signed 16-bit x times a build constant k (0 < k < 2^15) by table: for
;   x = 256 h + l (h signed, l unsigned), k x = TL[l] + 256 TH[h], with TL, TH the constant's
;   six generated pages (bytes 0..2 of k l, then of k h; generate.mulk_tables). Exact: the
;   same DE:HL as mul16s with DE = k.
;   in:       HL = x, B = MK_<constant> (the page of its TL byte 0)
;   out:      DE:HL = k x
;   clobbers: AF, BC
;   T-states: 144 including the CALL
; ---------------------------------------------------------------------------------------------
mulk:
        ld a,h                  ; A = h
        ld h,b                  ; HL -> TL0[l]
        ld e,(hl)               ; E = byte 0
        inc h
        ld c,(hl)               ; C = TL1[l]
        inc h
        ld b,(hl)               ; B = TL2[l]
        ld l,a
        inc h                   ; HL -> TH0[h]
        ld a,c
        add a,(hl)
        ld c,a                  ; C = byte 1
        inc h
        ld a,b
        adc a,(hl)
        ld b,a                  ; B = byte 2
        inc h
        ld a,(hl)
        adc a,0
        ld d,a                  ; D = byte 3
        ld a,e
        ld e,b
        ld l,a
        ld h,c
        ret

; ---------------------------------------------------------------------------------------------
; sq16 -- square of a signed 16-bit value by three table squares: for u = |x| = 256 h + l,
;   u*u = 65792 h*h + 257 l*l - 256 (h - l)^2 (the squares m*m from mq_tab's S0, parity 0).
;   in:       HL = x
;   out:      DE:HL = x * x (exact, at most 2^30)
;   clobbers: AF, BC
;   T-states: 254 to 276 including the CALL (measured)
; ---------------------------------------------------------------------------------------------
sq16:
        bit 7,h
        jr z,sq_pos
        xor a
        sub l
        ld l,a
        sbc a,a
        sub h
        ld h,a                  ; HL = |x| (0 .. 8000h)
sq_pos:
        ld a,h
        sub l
        jr nc,sq_d
        neg
sq_d:   ld b,h                  ; B = h
        ld c,l                  ; C = l
        ld l,a
        ld h,MQ_S0
        ld e,(hl)
        inc h
        ld d,(hl)               ; DE = (h - l)^2
        ld l,b
        ld b,(hl)
        dec h
        ld a,(hl)               ; BA = h*h
        ld l,c
        ld c,a                  ; BC = h*h
        ld a,(hl)
        inc h
        ld h,(hl)
        ld l,a                  ; HL = l*l
        push hl
        add hl,bc
        or a
        sbc hl,de               ; HL = 2 h l (exact: at most 65280)
        pop de                  ; DE = l*l
        ld a,d
        add a,l
        ld d,a                  ; byte 1
        ld a,c
        adc a,h                 ; byte 2
        ld h,d
        ld l,e                  ; HL = bytes 1, 0
        ld e,a
        ld a,b
        adc a,0
        ld d,a                  ; byte 3
        ret

; ---------------------------------------------------------------------------------------------
; mul16s_shift -- the same product by sign-magnitude shift-and-add (kept for comparison).
;   Registers and stack only, so an interrupt handler may call it (mul16s keeps its partial
;   products in RAM and must not be re-entered).
;   in:       HL = a, DE = b (two's complement)
;   out:      DE:HL = a * b (exact)
;   clobbers: AF, BC
;   T-states: about 760 to 1050, depending on the bits of |b| (see `impctl cycles`)
; ---------------------------------------------------------------------------------------------
mul16s_shift:
        ld a, h
        xor d
        push af                 ; A bit 7: sign of the product
        bit 7, h
        jr z, mul_apos
        xor a
        sub l
        ld l, a
        sbc a, a
        sub h
        ld h, a                 ; HL = |a|
mul_apos:
        bit 7, d
        jr z, mul_bpos
        xor a
        sub e
        ld e, a
        sbc a, a
        sub d
        ld d, a                 ; DE = |b|
mul_bpos:
        ld b, h
        ld c, l                 ; BC = |a|, DE = |b| (multiplier, consumed from the top)
        ld hl, 0
        ld a, 16
mul_loop:
        add hl, hl
        rl e
        rl d
        jr nc, mul_next
        add hl, bc
        jr nc, mul_next
        inc de
mul_next:
        dec a
        jr nz, mul_loop
        pop af
        or a
        ret p
neg32:                          ; DE:HL = -DE:HL (two's complement; -2^31 stays -2^31)
        xor a
        sub l
        ld l, a
        ld a, 0
        sbc a, h
        ld h, a
        ld a, 0
        sbc a, e
        ld e, a
        ld a, 0
        sbc a, d
        ld d, a
        ret

; RND_LEFT half, bits -- the body of rnd(16 - bits): + half in byte 1, then D:E:H shifted
;   left `bits` times (the overflow flag of each shift tells a result that does not fit)
RND_LEFT MACRO half, bits
        ld a,h
        add a,half
        call c,rk_carry         ; the rounding carries into DE
        ex de,hl
        REPT bits - 1
        rla
        adc hl,hl               ; one bit left; V: the result does not fit
        jp pe,rk_sat
        ENDM
        rla
        adc hl,hl               ; one bit left; V: the result does not fit
        ret po
        jp rk_sat
        ENDM

; RND_RIGHT half, mask, bits -- the body of rnd(8 + bits): + half in byte 1 and in the range
;   check of D (`mask`: the bits above the result, all equal when it fits), then D:E:H
;   shifted right `bits` times
RND_RIGHT MACRO half, mask, bits
        ld a,h
        add a,half
        ld h,a
        call c,rk_carry
        ld a,d
        add a,half
        and mask
        jr nz,rk_dsat           ; the bits above the result not all equal: does not fit
        ld a,d
        REPT bits
        rra
        rr e
        rr h
        ENDM
        ld l,h
        ld h,e
        ret
        ENDM

; ---------------------------------------------------------------------------------------------
; rnd8, rnd10 .. rnd16 -- round DE:HL right by n bits (half up) and saturate to s16:
;   HL = sat16((DE:HL + 2^(n-1)) >> n), as golden.rnd16s. The rounding constant is added to
;   the byte it falls in (a carry out of the top saturates to 7FFFh); the 16 result bits are
;   then picked from the bytes: n = 13..15 by shifting (D:E:H) left with ADC HL,HL (its
;   overflow flag tells a result that does not fit), n = 10..12 by shifting right, n = 16, 8
;   by byte choice.
;   in:       DE:HL (s32)
;   out:      HL
;   clobbers: AF, DE (BC is kept)
;   T-states (including the CALL, measured min..max): rnd8 81..150, rnd10 97..160,
;             rnd11 97..180, rnd12 97..200, rnd13 93..197, rnd14 93..168, rnd15 72..139,
;             rnd16 43..71 (low: saturated early; high: the rounding carries into D)
; ---------------------------------------------------------------------------------------------
rnd13:  RND_LEFT 16, 3
rnd14:  RND_LEFT 32, 2
rnd15:  RND_LEFT 64, 1
rnd16:  ld a,h
        add a,80h
        ex de,hl
        ret nc
        inc l
        ret nz
        inc h
        ret po                  ; 7FFF + carry: the rounding overflowed
        dec hl                  ; 7FFFh
        ret
rnd10:  RND_RIGHT 2, 252, 2     ; bits 31 .. 25 not all equal: does not fit
rnd11:  RND_RIGHT 4, 248, 3     ; bits 31 .. 26 not all equal: does not fit
rnd12:  RND_RIGHT 8, 240, 4     ; bits 31 .. 27 not all equal: does not fit
rnd_frac:                       ; rnd_F, F = LOCAL_FRAC (golden.LOCAL_FRAC, 10..12): the local
        RND_RIGHT 1 << (LOCAL_FRAC - 9), 256 - (1 << (LOCAL_FRAC - 8)), LOCAL_FRAC - 8
                                ; loop's correction, kc and bc being in 2^-F DAC counts
rk_carry:                       ; DE += 1 after a rounding carry; on 7FFFh -> 8000h the
        inc e                   ; sum overflowed: return from the rnd routine with 7FFFh
        ret nz
        inc d
        ret po
        pop hl                  ; drop the return into the rnd routine
        ld hl,7FFFh
        ret
rk_dsat:                        ; saturate by the sign of D
        bit 7,d
        jr nz,rk_min
rk_max: ld hl,7FFFh
        ret
rk_sat:                         ; saturate by CF (the sign bit shifted out)
        jr nc,rk_max
rk_min: ld hl,8000h
        ret

; ---------------------------------------------------------------------------------------------
; rnd8 -- see rnd10 .. rnd16 above.
; ---------------------------------------------------------------------------------------------
rnd8:
        ld a,l
        add a,80h
        jr nc,r8_fit
        inc h
        jr nz,r8_fit
        call rk_carry
r8_fit:
        ld a,e
        rla
        sbc a,a                 ; A = sign extension of E
        cp d
        jr nz,rk_dsat
        ld l,h
        ld h,e
        ret

; ---------------------------------------------------------------------------------------------
; shl_sat -- shift DE:HL left by B bits, saturating to s32.
;   in: DE:HL, B = count (1..15);  out: DE:HL;  clobbers: AF, B;  T-states: 52 per bit
; ---------------------------------------------------------------------------------------------
shl_sat:
        ld a, d
        rla
        xor d
        jp m, shl_over
        add hl, hl
        rl e
        rl d
        djnz shl_sat
        ret
shl_over:
        bit 7, d
        jr nz, sat_min32
sat_max32:
        ld de, 7FFFh
        ld hl, 0FFFFh
        ret
sat_min32:
        ld de, 8000h
        ld hl, 0
        ret
add32_ovf:                      ; DE:HL overflowed a 32-bit sum (the inline ACC32 and
        bit 7, d                ; PROD_POP call it): saturate toward the true sign, the
        jr z, sat_min32         ; opposite of D's
        jr sat_max32

; ---------------------------------------------------------------------------------------------
; s16_shl15 -- DE:HL = HL << 15 (an s16 widened to s32 and scaled by 2^15; never overflows).
;   in: HL;  out: DE:HL;  clobbers: AF;  T-states: 53
; ---------------------------------------------------------------------------------------------
s16_shl15:
        ld a, l
        rrca
        and 80h                 ; bit 0 of the value becomes bit 15 of the result
        sra h
        rr l                    ; HL = value >> 1 (arithmetic): bits 31..16 of the result
        ex de, hl
        ld h, a
        ld l, 0
        ret

; ---------------------------------------------------------------------------------------------
; sub32_iy -- DE:HL = sat32(DE:HL - (IY)).
;   in: DE:HL, IY -> s32;  out: DE:HL;  clobbers: AF;  T-states: 112 (no overflow)
; ---------------------------------------------------------------------------------------------
sub32_iy:
        ld a, l
        sub (iy+0)
        ld l, a
        ld a, h
        sbc a, (iy+1)
        ld h, a
        ld a, e
        sbc a, (iy+2)
        ld e, a
        ld a, d
        sbc a, (iy+3)
        ld d, a
        ret po
        bit 7, d
        jp z, sat_min32
        jp sat_max32

; ---------------------------------------------------------------------------------------------
; clamp16 -- clamp HL (s16) to [-DE, DE], DE in 0..32767.
;   in: HL, DE;  out: HL;  clobbers: AF, DE;  T-states: 60 to 80
; ---------------------------------------------------------------------------------------------
clamp16:
        bit 7, h
        jr nz, c16_neg
        push hl
        or a
        sbc hl, de              ; both non-negative: no overflow
        pop hl
        ret c                   ; value < limit: keep
        ex de, hl               ; value >= limit: the limit
        ret
c16_neg:
        push hl
        or a
        adc hl, de              ; value + limit: no overflow for a negative value
        pop hl
        ret p                   ; value >= -limit: keep
        xor a
        sub e
        ld l, a
        sbc a, a
        sub d
        ld h, a                 ; -limit
        ret

; The steps sin17 and sin16 share.

; SIN_QUADRANT -- from the angle in HL: C = its high byte (bit 7: the negative half, bit 6: the
;   descending quadrant), HL = w, the angle within the quadrant, mirrored (4000h - w, 1 ..
;   4000h) in a descending one.  clobbers: AF
SIN_QUADRANT MACRO
        LOCAL fwd
        ld c,h                  ; C bit 7: negative half, bit 6: descending quadrant
        ld a,h
        and 3Fh
        ld h,a                  ; HL = w, the angle within the quadrant
        bit 6,c
        jr z,fwd
        xor a
        sub l
        ld l,a
        ld a,40h
        sbc a,h
        ld h,a                  ; w = 4000h - w  (1 .. 4000h)
fwd:
        ENDM

; SIN_STEP -- for HL = 4 i (w with f cleared) and B = the si_tab column of f: DE = T[i] and
;   HL -> si_tab's entry for d = T[i+1] - T[i] and f.  clobbers: AF
SIN_STEP MACRO
        srl h
        rr l                    ; HL = 2 i
        ld de,sin_table
        add hl,de               ; HL -> T[i]
        ld e,(hl)
        inc hl
        ld d,(hl)               ; DE = T[i]
        inc hl
        ld a,(hl)
        sub e                   ; d = T[i+1] - T[i] (0..13: the low bytes suffice)
        or b
        ld l,a
        ld h,si_tab >> 8
        ENDM

; ---------------------------------------------------------------------------------------------
; sin17 / cos17 -- sine and cosine of a 16-bit binary angle before the final rounding, in Q1.17
;   (golden.sin17): T[i] 4 + d f on sin_table, d = T[i+1] - T[i] (0..13), f the 2 low bits of
;   the angle within the quadrant (d f read from si_tab + 64), negated in the negative half.
;   in:       HL = angle
;   out:      A:HL = the value, 24-bit signed (|v| <= 131068)
;   clobbers: AF, BC, DE
;   T-states: see `impctl cycles` (routine "sin17"); about 280 including the CALL
; ---------------------------------------------------------------------------------------------
cos17:
        ld a,h
        add a,40h
        ld h,a                  ; cos a = sin (a + quarter turn)
sin17:
        SIN_QUADRANT
        ld a,l
        and 3
        rrca
        rrca
        rrca
        rrca
        or 40h
        ld b,a                  ; B = 64 + (f << 4): the d f half of si_tab
        ld a,l
        and 0FCh
        ld l,a
        SIN_STEP
        ld b,(hl)               ; B = d f
        ex de,hl                ; HL = T[i]
        xor a
        add hl,hl
        rla
        add hl,hl
        rla                     ; A:HL = 4 T[i]
        ld e,b
        ld d,0
        add hl,de
        adc a,d                 ; + d f
        bit 7,c
        ret z
        ld b,a                  ; negative half: A:HL = -A:HL
        xor a
        sub l
        ld l,a
        ld a,0
        sbc a,h
        ld h,a
        ld a,0
        sbc a,b
        ret

; ---------------------------------------------------------------------------------------------
; sin16 / cos16 -- sine and cosine of a 16-bit binary angle (65536 = one turn), Q1.15, exactly
;   golden.sin16 / cos16: quarter-wave table sin_table of 4096 steps (+1 guard), linear
;   interpolation on the 2 low bits f of the angle within the quadrant, the step
;   (d f + 2) >> 2 (d = T[i+1] - T[i], 0..13) read from the generated si_tab; the last entry
;   saturates to 32767. No static RAM.
;   in:       HL = angle
;   out:      HL = sin (or cos)
;   clobbers: AF, BC, DE
;   T-states: see `impctl cycles` (routine "sin16"); about 200 (f = 0) to 270 including the
;             CALL
; ---------------------------------------------------------------------------------------------
cos16:
        ld a,h
        add a,40h
        ld h,a                  ; cos a = sin (a + quarter turn)
sin16:
        SIN_QUADRANT
        ld a,l
        and 3
        jr z,sn_exact           ; f = 0 (w = 4000h included): the table entry itself
        rrca
        rrca
        rrca
        rrca
        ld b,a                  ; B = f << 4
        ld a,l
        and 0FCh
        ld l,a
        SIN_STEP
        ld a,(hl)               ; (d f + 2) >> 2
        add a,e
        ld l,a
        adc a,d
        sub l
        ld h,a                  ; T[i] + (d f + 2) >> 2
sn_sign:
        bit 7,c
        ret z
neg16:                          ; HL = -HL (two's complement);  clobbers: AF
        xor a
        sub l
        ld l,a
        sbc a,a
        sub h
        ld h,a
        ret
sn_exact:
        srl h
        rr l                    ; HL = 2 i (f = 0)
        ld de,sin_table
        add hl,de
        ld a,(hl)
        inc hl
        ld h,(hl)
        ld l,a
        jr sn_sign
