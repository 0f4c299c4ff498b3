; status.asm -- what an axis reports each tick: AXIS_STATUS (torque, DAC time, commits,
; overruns, oldest state, safe reasons) and, when pinged, AXIS_E2E (SEQ and rejections).
;   RAM owned: none (tx_buf while a frame is queued)

; ---------------------------------------------------------------------------------------------
; send_status -- queue AXIS_STATUS_<node>: the torque just written, the tick time at the DAC
; write, commits, overruns, the oldest other-axis state this tick used, the safe-state reasons.
;   in: v_counts, v_busy, commits, overruns, age_max (safety), safe;  out: frame queued
;   clobbers: AF, BC, DE, HL
;   T-states: about 800 when the TX buffer is free
; ---------------------------------------------------------------------------------------------
send_status:
        ld hl, (v_busy)
        ld (tx_buf + OFS_AXIS_STATUS_BUSY), hl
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
