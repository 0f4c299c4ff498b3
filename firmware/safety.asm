; safety.asm -- the tick's safety checks (golden model: impctl.firmware.safety): heartbeat,
; state ages, overruns, heartbeat breaks, and the re-arm of a set that carries FLAG_ARM.
;   RAM owned: safe, last_ovr, age_max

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
