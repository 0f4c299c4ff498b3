; ram.asm -- the axis firmware's RAM map: every variable, its size and its owner. Addresses
; only; no code. RAM_START .. RAM_START + RAM_CLEAR is zeroed at reset (main.asm's init).
;
; Owners (the file whose code writes it; everything else only reads):
;   main.asm      node_id, axis_no, own_age, own_pos, own_part, part_need, id_*, ci_*, p_w/p_r/p_u
;                 (at init), in_tick
;   tick.asm      tick_count, last_pos, in_*, prev_counts, part_mask (cleared), the set swap
;                 (p_u, p_r, u_crc, fresh, arm_req), rx_age/hb_age (aged)
;   law.asm, hill.asm, math.asm   v_*, m_*, sin_quad (the law's intermediates, golden.TickTrace)
;   safety.asm    safe, last_ovr, age_max
;   partials.asm  v_part's copy in rx_part (the own slot), tx_buf for PARTIAL
;   status.asm    tx_buf for AXIS_STATUS / AXIS_E2E
;   rx.asm        rx_pos, rx_age, js_tick, js_bad, part_mask (set), rx_part (the others'
;                 slots), hb_*, activate, ping_pending, cq_buf/cq_tail/cq_count/cq_lost
;   commands.asm, acceptance.asm  set_a/b/c (the written set), rx_frame, rx_mask, rx_bad,
;                 v_klim, v_krow,
;                 exp_alive, last_seq, seq_valid, rej_counts, commits, r_crc, c_stage, h_stage,
;                 cq_head, cq_count (popped), fresh (set)
;   local.asm     l_* (the fast local loop: its base, coefficients, samples), v_base
;                 (law_out), prev_counts (every DAC write)
;   the map (axis.asm)  tc_* (test_entry, routine-level tests only)
;   the timer interrupt (node.asm)  tick_flag, overruns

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
v_base          EQU h_stage + 1         ; s16: the tick's command before the limits (law_out)
l_k             EQU v_base + 2          ; byte: index of the local loop's next sample (0..)
l_age           EQU l_k + 1             ; byte: samples since the base was installed (sat.)
l_at            EQU l_age + 1           ; word: tick time of the armed sample (16 T units)
l_s0            EQU l_at + 2            ; u16: the encoder at sample 0 (the tick's sample)
l_prev          EQU l_s0 + 2            ; u16: the encoder at the previous sample
l_base          EQU l_prev + 2          ; s16: the base: the full law's command (±4096)
l_q             EQU l_base + 2          ; u16: the sample the base was formed from
l_dq            EQU l_q + 2             ; s16: the base's own encoder difference a tick
l_kc            EQU l_dq + 2            ; s16: stiffness coefficient, 2^-8 counts per count
l_bc            EQU l_kc + 2            ; s16: damping coefficient, 2^-8 counts per count/tick
l_rl            EQU l_bc + 2            ; word: the base's rate limit (0..4095)
l_tl            EQU l_rl + 2            ; word: the base's torque limit (0..2047)
l_dqs           EQU l_tl + 2            ; s16: q - q_base of the sample (isr_local)
l_counts        EQU l_dqs + 2           ; s16: the last correction's command (isr_local)
l_nkc           EQU l_counts + 2        ; s16: kc this tick formed (local_coef)
l_nbc           EQU l_nkc + 2           ; s16: bc this tick formed
l_lev2          EQU l_nbc + 2           ; s16: lever^2 (2^-14 m^2)
l_j             EQU l_lev2 + 2          ; 3 x s16: the own column's unit direction
l_m             EQU l_j + 6             ; 3 bytes: 1 where the error is not clamped
l_acc           EQU l_m + 3             ; s32: the quadratic form's sum
v_klim          EQU l_acc + 4           ; word: the row-sum limit at the set's damping (COMMIT)
v_krow          EQU v_klim + 2          ; word: the largest row sum of |K| (row_limits)
v_busy          EQU v_krow + 2          ; word: the tick time at the tick's DAC write
                                        ; (local_install; AXIS_STATUS BUSY)
RAM_CLEAR       EQU v_busy + 2 - RAM_START
