; bringup.asm -- bring-up firmware for the impctl axis board.
;
; Boots, reads its node ID from the jumpers, and on every timer tick reads the encoder,
; broadcasts JOINT_STATE_<node> (position and tick counter; its CRC byte is not filled in: no
; axis listens to a bring-up board), answers a PING addressed to it (or to every node) with PONG_<node>, kicks the
; watchdog, writes PORT_TICK_DONE and idles in HALT. Interrupts: IM 2, vector table at
; VECTOR_PAGE * 256.

        INCLUDE "impctl.inc"

FW_VERSION      EQU 1
RX_PER_ISR      EQU CAN_RX_FIFO_DEPTH   ; frames handled per RX interrupt (bounds the ISR)

; ---- RAM ---------------------------------------------------------------------------------------
node_id         EQU RAM_START + 0       ; byte: jumper setting
tick_flag       EQU RAM_START + 1       ; byte: set by isr_timer, cleared by the main loop
tick_count      EQU RAM_START + 2       ; byte: ticks run (wraps)
ping_pending    EQU RAM_START + 3       ; byte: a PING for us arrived
overruns        EQU RAM_START + 6       ; byte: timer ticks that found the previous one unstarted
tx_dropped      EQU RAM_START + 7       ; byte: frames dropped because TX stayed busy
tx_buf          EQU RAM_START + 8       ; 8 bytes: payload of the next frame
in_tick         EQU RAM_START + 16      ; byte: a tick is running (never set here)
r_crc           EQU RAM_START + 17      ; byte: SET_CRC of the last committed set (none: 0)
RAM_USED        EQU 18

        ORG ROM_START
reset:
        di
        ld sp, STACK_TOP
        jp init

; ---------------------------------------------------------------------------------------------
init:
        xor a
        ld hl, RAM_START
        ld b, RAM_USED
init_clear:
        ld (hl), a
        inc hl
        djnz init_clear
        in a, (PORT_NODE_ID)
        ld (node_id), a
        out (PORT_WDT), a
        ld a, VECTOR_PAGE
        ld i, a
        im 2
        ld a, CAN_IE_RX
        out (PORT_CAN_IE), a
        ; fall into the main loop with interrupts still disabled

; ---------------------------------------------------------------------------------------------
; main loop: run a tick when isr_timer asked for one, otherwise sleep. "ei / halt" is atomic
; (EI takes effect after the next instruction), so no tick can slip in between test and sleep.
main:
        di
        ld a, (tick_flag)
        or a
        jr nz, main_tick
        ei
        halt
        jr main
main_tick:
        xor a
        ld (tick_flag), a
        ei
        call tick
        out (PORT_TICK_DONE), a
        jr main

; ---------------------------------------------------------------------------------------------
; tick -- the bring-up tick.
;   in:       -
;   out:      JOINT_STATE (and PONG if a ping is pending) queued, watchdog kicked
;   clobbers: AF, BC, DE, HL
;   T-states: see `impctl board` (routines) and the listing
; ---------------------------------------------------------------------------------------------
tick:
        in a, (PORT_ENC_LO)             ; latches the 16-bit count
        ld l, a
        in a, (PORT_ENC_HI)
        ld h, a
        ld (tx_buf + OFS_JOINT_STATE_POSITION), hl
        ld hl, tick_count
        inc (hl)
        ld a, (hl)
        ld (tx_buf + OFS_JOINT_STATE_TICK), a
        ld hl, ID_JOINT_STATE_BASE
        call node_id_plus
        ld b, DLC_JOINT_STATE
        call can_send
        call answer_ping
        out (PORT_WDT), a
        ret

; ---------------------------------------------------------------------------------------------
; isr_can_rx -- CAN receive interrupt: drain up to RX_PER_ISR frames, flag PINGs for us.
;   Frames of any identifier, DLC or kind are popped; only a data PING of exactly DLC_PING
;   bytes whose TARGET is 0 or our node sets ping_pending.
;   clobbers: nothing;  T-states: per frame ~100-150
; ---------------------------------------------------------------------------------------------
isr_can_rx:
        push af
        push bc
        push hl
        ld b, RX_PER_ISR
rx_next:
        in a, (PORT_CAN_STATUS)
        and CAN_ST_RX_AVAIL
        jr z, rx_done
        in a, (PORT_CAN_RX_IDH)
        cp ID_PING >> 8
        jr nz, rx_pop
        in a, (PORT_CAN_RX_IDL)
        cp ID_PING & 0FFh
        jr nz, rx_pop
        in a, (PORT_CAN_RX_DLC)
        ld c, a                         ; remote frames read 80h | DLC: never taken
        call take_ping
rx_pop:
        ld a, CAN_CMD_RX_POP
        out (PORT_CAN_CMD), a
        djnz rx_next
rx_done:
        pop hl
        pop bc
        pop af
        ei
        reti

; ---------------------------------------------------------------------------------------------
; isr_can_tx -- transmit-complete interrupt (not enabled by this firmware).
isr_can_tx:
        ei
        reti

        INCLUDE "node.asm"
        INCLUDE "can.asm"

; ---- IM 2 vector table -------------------------------------------------------------------------
        VECTOR_TABLE
