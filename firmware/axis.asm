; axis.asm -- impctl axis firmware: one ROM for every axis, the axis chosen by the node-ID
; jumpers (1 = azimuth, 2 = elevation, 3 = extension). This file is the map: the shared
; macros and constants, then the sources by concern, in ROM order.
;
; Every timer tick: take the encoder's sample (local.asm's interrupt takes it at the edge),
; broadcast JOINT_STATE_<node>, wait (bounded) for the
; other axes' JOINT_STATE frames of the same tick and take their positions (the freshest ones,
; with their age in ticks: a silent axis leaves its last state), run the impedance
; law (law.asm) on the parameter set in use, write the DAC, kick the watchdog, mark the tick
; done and HALT. Parameter records arrive in CMD_* frames and take effect atomically at a
; COMMIT: a triple-buffered parameter set (written / committed / in use) that a tick adopts
; only at its start, so no tick ever sees a half-updated set.
;
;   ram.asm         the RAM map, each variable with its owner
;   main.asm        reset, init, the main loop (tick, command step or HALT)
;   tick.asm        one control tick, encoder to DAC
;   safety.asm      the tick's safety checks and the re-arm
;   partials.asm    this axis's share of F over the bus, the safe F, the sum of the shares
;   status.asm      AXIS_STATUS and AXIS_E2E
;   rx.asm          the CAN receive interrupt
;   commands.asm    command acceptance, one step at a time, in the main line
;   acceptance.asm  the limits, peak-force, set-CRC and row checks, and their tables
;   law.asm, hill.asm, math.asm   the impedance law, one hill, the fixed-point primitives
;   local.asm       the fast local loop: its coefficients, its base, its interrupt
;   node.asm, can.asm             what every impctl firmware shares (timer, PING, CAN sends)
;   here            isr_can_tx, test_entry, the generated tables, the filters, the vectors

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

        INCLUDE "ram.asm"

        ORG ROM_START
        INCLUDE "main.asm"
        INCLUDE "tick.asm"
        INCLUDE "safety.asm"
        INCLUDE "partials.asm"
        INCLUDE "status.asm"
        INCLUDE "rx.asm"
        INCLUDE "commands.asm"
        INCLUDE "acceptance.asm"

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

        INCLUDE "math.asm"               ; first: its macros (MUL16S) serve the handlers
        INCLUDE "law.asm"
        INCLUDE "local.asm"
        INCLUDE "hill.asm"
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
        ORG VECTOR_PAGE * 256 + VEC_CMP
        DW isr_local
