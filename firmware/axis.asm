; axis.asm -- impctl axis firmware: one ROM for every axis, the axis chosen by the node-ID
; jumpers (1 = azimuth, 2 = elevation, 3 = extension).
;
; Every timer tick: sample the encoder, broadcast JOINT_STATE_<node>, wait (bounded) for the
; other axes' JOINT_STATE frames of the same tick and take their positions (the freshest ones,
; with their age in ticks: a silent axis leaves its last state), run the impedance
; law (law.asm) on the parameter set in use, write the DAC, kick the watchdog, mark the tick
; done and HALT. Parameter records arrive in CMD_* frames and take effect atomically at a
; COMMIT: a triple-buffered parameter set (written / committed / in use) that a tick adopts
; only at its start, so no tick ever sees a half-updated set.

        INCLUDE "impctl.inc"

; CQ_OFFSET -- HL = 10 A, the offset of command-queue entry A (< CQ_DEPTH) in cq_buf.
;   clobbers: AF
CQ_OFFSET MACRO
        ld l, a
        add a, a
        add a, a
        add a, l                        ; 5 i (at most 155)
        ld l, a
        ld h, 0
        add hl, hl                      ; 10 i
        ENDM

AGE_HL  MACRO                           ; (HL) + 1, saturating at 255;  clobbers: F
        LOCAL aged
        inc (hl)
        jr nz, aged
        dec (hl)
aged:
        ENDM

CRC_STEP MACRO src                      ; one CRC-8 step: A = crc_table[A xor src]
        xor src                         ; (D = crc_table >> 8; clobbers E)
        ld e, a
        ld a, (de)
        ENDM

CRC_HL  MACRO                           ; one CRC-8 step: A = crc_table[A xor (HL)], HL + 1
        xor (hl)                        ; (D = crc_table >> 8; clobbers E);  24 T
        inc hl
        ld e, a
        ld a, (de)
        ENDM

FW_VERSION      EQU 2
WAIT_LOOPS      EQU 30
CMD_DEADLINE    EQU TICK_16T - (CMD_STEP_T + 15) / 16 ; tick time after which
                                        ; no command step starts (it would reach the edge)
CQ_DEPTH        EQU 32                  ; command queue entries (a power of two, at most 32):
                                        ; two whole sets back to back (22 frames) fit

; ---- RAM ---------------------------------------------------------------------------------------
node_id         EQU RAM_START + 0x00    ; byte
axis_no         EQU RAM_START + 0x01    ; byte: = node_id (1..3)
tick_flag       EQU RAM_START + 0x02    ; byte
tick_count      EQU RAM_START + 0x03    ; byte
ping_pending    EQU RAM_START + 0x04    ; byte
overruns        EQU RAM_START + 0x05    ; byte
tx_dropped      EQU RAM_START + 0x06    ; byte
fresh           EQU RAM_START + 0x07    ; byte: a committed set awaits adoption
last_pos        EQU RAM_START + 0x08    ; word
p_w             EQU RAM_START + 0x0A    ; word -> set being written by command frames
p_r             EQU RAM_START + 0x0C    ; word -> latest committed set
p_u             EQU RAM_START + 0x0E    ; word -> set in use by the law
rx_pos          EQU RAM_START + 0x10    ; 3 words: joint counts of axes 1..3 (own one too)
rx_age          EQU RAM_START + 0x16    ; 3 bytes: ticks since each axis's last state
commits         EQU RAM_START + 0x19    ; byte: commits received
activate        EQU RAM_START + 0x1A    ; byte: a HEARTBEAT asked to adopt it (HB_ACTIVATE)
r_crc           EQU RAM_START + 0x1B    ; byte: SET_CRC of the latest committed set
u_crc           EQU RAM_START + 0x1C    ; byte: SET_CRC of the set in use (in every partial's CRC)
own_part        EQU RAM_START + 0x1D    ; word -> this node's slot of rx_part (init)
age_max         EQU RAM_START + 0x1F    ; byte: the oldest state this tick used (safety)
tx_buf          EQU RAM_START + 0x20    ; 8 bytes
id_js           EQU RAM_START + 0x28    ; word: this node's JOINT_STATE identifier
id_part         EQU RAM_START + 0x2A    ; word: its PARTIAL identifier
id_stat         EQU RAM_START + 0x2C    ; word: its AXIS_STATUS identifier
ci_js           EQU RAM_START + 0x2E    ; byte: CRC-8 register after id_js (crc_ids)
ci_part         EQU RAM_START + 0x2F    ; byte: CRC-8 register after id_part
in_th           EQU RAM_START + 0x30    ; law inputs
in_ph           EQU RAM_START + 0x32
in_rho          EQU RAM_START + 0x34
in_dq           EQU RAM_START + 0x36
prev_counts     EQU RAM_START + 0x38
sin_quad        EQU RAM_START + 0x3B
own_age         EQU RAM_START + 0x3C    ; word -> this node's slot of rx_age (init)
own_pos         EQU RAM_START + 0x3E    ; word -> this node's slot of rx_pos (init)
v_r             EQU RAM_START + 0x40    ; law intermediates (golden.TickTrace names)
v_sth           EQU RAM_START + 0x42
v_cth           EQU RAM_START + 0x44
v_sph           EQU RAM_START + 0x46
v_cph           EQU RAM_START + 0x48
v_cc            EQU RAM_START + 0x4A
v_cs            EQU RAM_START + 0x4C
v_rc            EQU RAM_START + 0x4E
v_x             EQU RAM_START + 0x50    ; 3 x s32
v_lim           EQU RAM_START + 0x5C    ; word: the error clamp in e's units, 8 elim
v_sc            EQU RAM_START + 0x5E    ; sin(phi) cos(theta) (axis 2's column)
v_ss            EQU RAM_START + 0x60    ; sin(phi) sin(theta)
v_e             EQU RAM_START + 0x64    ; 3 x s16
v_f32           EQU RAM_START + 0x6A    ; 3 x s32
v_f             EQU RAM_START + 0x76    ; 3 x s16
v_t32           EQU RAM_START + 0x7C
v_acc           EQU RAM_START + 0x80
v_d             EQU RAM_START + 0x84    ; 3 x s16
v_d2            EQU RAM_START + 0x8A
v_w             EQU RAM_START + 0x8E
v_obp           EQU RAM_START + 0x90
v_dmp           EQU RAM_START + 0x92    ; s32: damping force along the column (law_pre)
v_p             EQU RAM_START + 0x96
v_v             EQU RAM_START + 0x98
v_tau32         EQU RAM_START + 0x9A
v_tau16         EQU RAM_START + 0x9E
v_counts        EQU RAM_START + 0xA0
v_dac           EQU RAM_START + 0xA2
m_a             EQU RAM_START + 0xA4    ; mul16s operands and partial products
m_b             EQU RAM_START + 0xA6
m_r             EQU RAM_START + 0xA8
m_m             EQU RAM_START + 0xAA
m_t             EQU RAM_START + 0xAC
tc_target       EQU RAM_START + 0xB0    ; test_entry arguments and results
tc_hl           EQU RAM_START + 0xB2
tc_de           EQU RAM_START + 0xB4
tc_ix           EQU RAM_START + 0xB6
tc_out_hl       EQU RAM_START + 0xB8
tc_out_de       EQU RAM_START + 0xBA
tc_out_af       EQU RAM_START + 0xBC
last_seq        EQU RAM_START + 0xC0    ; word: SEQ of the last accepted COMMIT
seq_valid       EQU RAM_START + 0xC2    ; byte: a COMMIT has been accepted since reset
exp_alive       EQU RAM_START + 0xC3    ; byte: alive counter of the pending set
rx_mask         EQU RAM_START + 0xC4    ; word: records of the pending set received (bit k)
rej_counts      EQU RAM_START + 0xC6    ; N_REJ bytes: rejected command frames by reason
rx_frame        EQU RAM_START + 0xD0    ; 8 bytes: data of the command frame being checked
rx_bad          EQU RAM_START + 0xD8    ; byte: a record of the pending set was out of limits
hb_age          EQU RAM_START + 0xD9    ; byte: ticks since the last HEARTBEAT (saturating)
safe            EQU RAM_START + 0xDA    ; byte: SAFE_* reasons the safe impedance is held (0: armed)
in_tick         EQU RAM_START + 0xDB    ; byte: a tick is running
last_ovr        EQU RAM_START + 0xDC    ; byte: overruns at the previous tick
arm_req         EQU RAM_START + 0xDD    ; byte: the set just adopted carries FLAG_ARM
part_need       EQU RAM_START + 0xDE    ; byte: bits of the other axes' partials (bit n-1)
part_mask       EQU RAM_START + 0xDF    ; byte: partials received this tick (bit n-1)
v_part          EQU RAM_START + 0xE0    ; 3 x s16: this axis's partial force (2^-7 N)
js_tick         EQU RAM_START + 0xE6    ; 3 bytes: TICK of each axis's latest JOINT_STATE
v_a             EQU RAM_START + 0xF1    ; 3 x s16: K's modified diagonal (law_part, STIFF_AXIS)
v_grv           EQU RAM_START + 0xF7    ; s32: axis 2's boom gravity torque (law_pre)
set_a           EQU RAM_START + 0x100   ; three parameter sets of PARAM_SIZE bytes
set_b           EQU set_a + PARAM_SIZE
set_c           EQU set_b + PARAM_SIZE
rx_part         EQU set_c + PARAM_SIZE  ; 3 x 8 bytes: PARTIAL frames of axes 1..3, this tick
v_t3            EQU rx_part + 24        ; 3 x s32: k_ij (e_i + e_j) (law_part, STIFF_AXIS)
cq_buf          EQU v_t3 + 12           ; CQ_DEPTH x 10 bytes: queued command frames (k, DLC, data)
cq_head         EQU cq_buf + 10 * CQ_DEPTH ; byte: next entry cmd_step takes
cq_tail         EQU cq_head + 1         ; byte: next entry the receive interrupt fills
cq_count        EQU cq_head + 2         ; byte: entries queued
cq_lost         EQU cq_head + 3         ; byte: command frames lost to a full queue (saturating)
c_stage         EQU cq_head + 4         ; byte: stage of the COMMIT at the head (0: none yet)
hb_last         EQU c_stage + 1         ; byte: COUNTER of the last HEARTBEAT
hb_hist         EQU hb_last + 1         ; byte: the last eight heartbeats, bit set = a break
hb_broken       EQU hb_hist + 1         ; byte: the bits set in hb_hist
js_raw          EQU hb_broken + 1       ; 8 bytes: the JOINT_STATE frame being checked (ISR)
js_bad          EQU js_raw + 8          ; byte: joint states refused (DLC, CRC, TICK; saturating)
h_stage         EQU js_bad + 1          ; byte: k + 1 of the hill record at the head whose
                                        ; peak-force check is the next step (0: none)
RAM_CLEAR       EQU h_stage + 1 - RAM_START

        ORG ROM_START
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
        in a, (PORT_ENC_LO)
        ld l, a
        in a, (PORT_ENC_HI)
        ld h, a
        ld de, (last_pos)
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
        call law_out
        ld hl, (v_counts)
        ld (prev_counts), hl
        ld hl, (v_dac)
        ld a, l
        out (PORT_DAC_LO), a
        ld a, h
        out (PORT_DAC_HI), a
        call send_status
        ld a, (ping_pending)
        or a
        call nz, send_e2e
        call answer_ping
        out (PORT_WDT), a
        ret

; ---------------------------------------------------------------------------------------------
; safety -- this tick's checks (impctl.firmware.safety): a heartbeat within HB_TIMEOUT ticks,
; every other axis's state at most STALE_TICKS old, no overrun since the last tick, fewer than
; HB_BREAKS breaks of the heartbeat COUNTER sequence among the last eight heartbeats. A failed
; check adds its reason to `safe`; a set with FLAG_ARM adopted at this tick clears `safe` if
; every check passed.
;   in: hb_age, rx_age, overruns, last_ovr, arm_req, hb_broken;  out: safe, last_ovr, age_max
;   (the oldest of the three states, for AXIS_STATUS)
;   clobbers: AF, B, HL
;   T-states: about 240
; ---------------------------------------------------------------------------------------------
safety:
        ld b, 0                         ; B = reasons found now
        ld a, (hb_age)
        cp HB_TIMEOUT + 1
        jr c, sf_hb
        set 1, b                        ; SAFE_HEARTBEAT
sf_hb:
        ld hl, rx_age
        ld a, (hl)
        inc hl
        cp (hl)
        jr nc, sf_age1
        ld a, (hl)
sf_age1:
        inc hl
        cp (hl)
        jr nc, sf_age2
        ld a, (hl)
sf_age2:
        ld (age_max), a
        cp STALE_TICKS + 1
        jr c, sf_fresh
        set 2, b                        ; SAFE_STALE
sf_fresh:
        ld a, (overruns)
        ld hl, last_ovr
        cp (hl)
        jr z, sf_ovr
        ld (hl), a
        set 3, b                        ; SAFE_OVERRUN
sf_ovr:
        ld a, (hb_broken)               ; breaks of the heartbeat sequence among the last 8
        cp HB_BREAKS
        jr c, sf_one
        set 5, b                        ; SAFE_SUPERVISORS: a second heartbeat source
sf_one:
        ld a, (arm_req)
        or a
        jr z, sf_latch
        xor a
        ld (arm_req), a
        ld a, b
        or a
        jr nz, sf_latch
        ld (safe), a                    ; re-armed
        ret
sf_latch:
        ld a, (safe)
        or b
        ld (safe), a
        ret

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

; ---------------------------------------------------------------------------------------------
; send_status -- queue AXIS_STATUS_<node>: the torque just written, the tick time at the DAC
; write, commits, overruns, the oldest other-axis state this tick used, the safe-state reasons.
;   in: v_counts, commits, overruns, age_max (safety), safe;  out: frame queued
;   clobbers: AF, BC, DE, HL
;   T-states: about 800 when the TX buffer is free
; ---------------------------------------------------------------------------------------------
send_status:
        in a, (PORT_TICK_TIME_LO)
        ld (tx_buf + OFS_AXIS_STATUS_BUSY), a
        in a, (PORT_TICK_TIME_HI)
        ld (tx_buf + OFS_AXIS_STATUS_BUSY + 1), a
        ld hl, (v_counts)
        ld (tx_buf + OFS_AXIS_STATUS_TORQUE), hl
        ld a, (commits)
        ld (tx_buf + OFS_AXIS_STATUS_COMMITS), a
        ld a, (overruns)
        ld (tx_buf + OFS_AXIS_STATUS_OVERRUNS), a
        ld a, (age_max)
        ld (tx_buf + OFS_AXIS_STATUS_AGE_MAX), a
        ld a, (safe)
        ld (tx_buf + OFS_AXIS_STATUS_SAFE), a
        ld hl, (id_stat)
        jp can_send_stat

; ---------------------------------------------------------------------------------------------
; send_e2e -- queue AXIS_E2E_<node>: the last accepted SEQ and the rejection counters.
;   in: last_seq, rej_counts;  out: frame queued;  clobbers: AF, BC, DE, HL
;   T-states: about 900 when the TX buffer is free
; ---------------------------------------------------------------------------------------------
send_e2e:
        ld hl, (last_seq)
        ld (tx_buf + OFS_AXIS_E2E_SEQ), hl
        ld hl, rej_counts
        ld de, tx_buf + OFS_AXIS_E2E_REJ_DLC
        ld bc, N_REJ
        ldir
        ld hl, ID_AXIS_E2E_BASE
        call node_id_plus
        ld b, DLC_AXIS_E2E
        jp can_send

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


; ---------------------------------------------------------------------------------------------
; cmd_step -- one step of command acceptance, in the main line between ticks: the frame at the
; head of the command queue (records in one step, a hill's record in two: E2E and the field
; limits, then the peak-force check and the record taken; a COMMIT in three: checks and row
; limits; set CRC and, accepted, the swap; the written set restarted from the committed
; one). Every step fits CMD_STEP_T (tests/test_acceptance.py), so the main loop starts none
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
        jp nc, cs_stage3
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
; row_limits -- does every row of |K| of a parameter set sum to at most LIM_K_ROW?
;   The entries are inside their record limits (|k| <= LIM_K_ROW, checked as each record
;   arrived), so the 16-bit sums cannot wrap.
;   in: IX -> parameter set;  out: Z yes, NZ no;  clobbers: AF, BC, DE, HL
;   T-states: about 700
; ---------------------------------------------------------------------------------------------
row_limits:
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
        add hl, de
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
        add hl, de
        pop bc                          ; BC = |k13|
        call rl_check                   ; row 2: |k12| + |k22| + |k23|
        ret nz
        ld l, (ix+P_KD+4)
        ld h, (ix+P_KD+5)
        call abs16
        add hl, bc
        add hl, de                      ; row 3: |k13| + |k23| + |k33|
rl_check:                               ; Z if HL <= LIM_K_ROW;  clobbers AF, HL
        push de
        ex de, hl
        ld hl, LIM_K_ROW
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

isr_can_tx:
        ei
        reti

; ---------------------------------------------------------------------------------------------
; test_entry -- call the routine at tc_target with HL, DE, IX from tc_hl, tc_de, tc_ix; store
; HL, DE and AF in tc_out_hl/tc_out_de/tc_out_af; mark done; halt. Used by the routine-level
; tests only.
; ---------------------------------------------------------------------------------------------
test_entry:
        ld ix, (tc_ix)
        ld hl, (tc_hl)
        ld de, (tc_de)
        ld b, d                         ; B = the high byte of DE too (mulk's table page)
        call tc_jump
        ld (tc_out_hl), hl
        ld (tc_out_de), de
        push af
        pop hl
        ld (tc_out_af), hl
        out (PORT_TICK_DONE), a
tc_halt:
        halt
        jr tc_halt
tc_jump:
        push hl
        ld hl, (tc_target)
        ex (sp), hl
        ret

        INCLUDE "law.asm"
        INCLUDE "hill.asm"
        INCLUDE "math.asm"
        INCLUDE "node.asm"
        INCLUDE "can.asm"
        CAN_SEND_FIXED can_send_js, DLC_JOINT_STATE
        CAN_SEND_FIXED can_send_part, DLC_PARTIAL
        CAN_SEND_FIXED can_send_stat, DLC_AXIS_STATUS
        INCLUDE "tables.inc"

filters:                                ; acceptance ranges (lo, hi) of the CAN controller
        DW ID_HEARTBEAT, ID_HEARTBEAT
        DW ID_JOINT_STATE_BASE + 1, ID_PARTIAL_BASE + 3  ; joint states and partial forces
        DW ID_CMD_BASE, ID_COMMIT
        DW ID_PING, ID_PING

; ---- IM 2 vector table -------------------------------------------------------------------------
        VECTOR_TABLE
