"""The axis board as the firmware sees it: memory map, I/O ports, interrupt vectors.

This is the contract between ``firmware/*.asm`` and ``emulator/board.py``; the assembler gets it
through the generated include, so a port number is written once, here.
"""

from __future__ import annotations

CLOCK_HZ = 2_000_000
"""Default CPU clock (the paper's 2 MHz Z-80)."""

ROM_START, ROM_SIZE = 0x0000, 0xC000
"""48 KiB of EPROM (three 27128s): the tables that replace arithmetic (quarter squares, a
4096-step sine quarter wave, CRC-8, the products by each build constant) need more than
32 KiB. The third EPROM came with the local loop, whose coefficients' scaling by the
axis's constants (1.5 KiB of tables each) takes a table product instead of a multiply."""
RAM_START, RAM_SIZE = 0xC000, 0x1000
"""4 KiB of static RAM, above the ROM."""
DAC_BITS = 12
DAC_ZERO = 1 << (DAC_BITS - 1)
"""The DAC is offset binary: DAC_ZERO (2048) is zero torque, DAC_ZERO ± n counts is ±n/2048
of the axis's torque limit."""
STACK_TOP = RAM_START + RAM_SIZE
STACK_SIZE = 0x100
"""The stack occupies the top 256 bytes of RAM; the board flags SP leaving them."""

PORT_TABLE: tuple[tuple[str, int, str], ...] = (
    ("PORT_ENC_LO", 0x00, "read: latch the 16-bit encoder count, return its low byte"),
    ("PORT_ENC_HI", 0x01, "read: high byte of the latched count"),
    ("PORT_DAC_LO", 0x02, "write: low 8 bits of the next DAC value"),
    ("PORT_DAC_HI", 0x03, "write: bits 11..8; transfers the 12-bit value to the output"),
    ("PORT_NODE_ID", 0x04, "read: node-ID jumpers (1..3 = axis)"),
    ("PORT_WDT", 0x05, "write: kick the watchdog (any value)"),
    ("PORT_TICK_DONE", 0x06, "write: this tick's work is done (any value)"),
    ("PORT_TICK_TIME_LO", 0x07, "read: latch T-states since the last timer edge / 16, low byte"),
    ("PORT_TICK_TIME_HI", 0x08, "read: high byte of the latched tick time"),
    ("PORT_CMP_LO", 0x09, "write: low byte of the compare channel's tick time (16 T units)"),
    ("PORT_CMP_HI", 0x0A, "write: high byte; arms the compare (one VEC_CMP when the tick time "
     "next equals it)"),
    ("PORT_CAN_STATUS", 0x10, "read: CAN_ST_* bits"),
    ("PORT_CAN_CMD", 0x11, "write: CAN_CMD_* bits"),
    ("PORT_CAN_IE", 0x12, "write: CAN_IE_* bits"),
    ("PORT_CAN_RX_COUNT", 0x13, "read: frames waiting in the RX FIFO"),
    ("PORT_CAN_RX_LOST", 0x14, "read: frames lost to overflow (saturates at 255)"),
    ("PORT_CAN_RX_IDH", 0x18, "read: head frame identifier bits 10..8"),
    ("PORT_CAN_RX_IDL", 0x19, "read: identifier bits 7..0"),
    ("PORT_CAN_RX_DLC", 0x1A, "read: DLC (0..8), bit 7 set for a remote frame"),
    ("PORT_CAN_RX_DATA", 0x20, "read: data bytes 0..7 at 0x20..0x27"),
    ("PORT_CAN_TX_IDH", 0x28, "write: identifier bits 10..8"),
    ("PORT_CAN_TX_IDL", 0x29, "write: identifier bits 7..0"),
    ("PORT_CAN_TX_DLC", 0x2A, "write: DLC"),
    ("PORT_CAN_TX_DATA", 0x30, "write: data bytes 0..7 at 0x30..0x37"),
    ("PORT_CAN_FILT", 0x38, "write 0x38: filter slot (80h: apply the staged slots together); "
     "0x39/0x3A: lo (bits 7..0, 10..8); 0x3B/0x3C: hi (bits 7..0, 10..8; stages lo..hi)"),
)
"""Every I/O port of the board: name, address, what a read or write does."""
PORTS = {name: addr for name, addr, _ in PORT_TABLE}

CAN_BIT_TABLE: tuple[tuple[str, int, str], ...] = (
    ("CAN_ST_RX_AVAIL", 0x01, "the RX FIFO holds a frame"),
    ("CAN_ST_RX_OVERFLOW", 0x02, "a frame was lost since the flag was last cleared"),
    ("CAN_ST_TX_BUSY", 0x04, "the TX buffer is still waiting for the bus"),
    ("CAN_CMD_RX_POP", 0x01, "release the head RX frame"),
    ("CAN_CMD_TX_SEND", 0x02, "queue the TX buffer for transmission"),
    ("CAN_CMD_CLR_OVERFLOW", 0x04, "clear CAN_ST_RX_OVERFLOW"),
    ("CAN_IE_RX", 0x01, "interrupt while the RX FIFO is not empty"),
    ("CAN_IE_TX", 0x02, "interrupt when a transmission completes"),
)
"""The bits of the CAN controller's status, command and interrupt-enable ports."""
CAN_BITS = {name: bit for name, bit, _ in CAN_BIT_TABLE}

CAN_FILTER_SLOTS = 4
"""Acceptance ranges the CAN controller holds (none programmed: every standard frame)."""

CAN_RX_FIFO_DEPTH = 16
"""Frames the controller holds before it overflows (then the newest is dropped, counted).
A whole parameter set (ten records and a COMMIT, back to back: about 2 900 T at 1 Mbit/s)
must fit while the receive handler checks each frame (about 1 300 T)."""

VECTOR_PAGE = (ROM_START + ROM_SIZE) // 256 - 1
"""I register value: the vector table lives in the last page of ROM (0xBF00)."""
VECTORS = {"VEC_TIMER": 0x00, "VEC_CMP": 0x06, "VEC_CAN_RX": 0x02, "VEC_CAN_TX": 0x04}
"""Vector bytes the devices put on the bus in the IM 2 acknowledge (priority: this order). The
compare channel (VEC_CMP) came after the first three, so its byte is the next free one; it
ranks second, before the CAN controller: the fast loop it drives must not wait behind a
frame's handler."""


def constants() -> dict[str, int]:
    """Every hardware constant the firmware may name."""
    return {
        "CLOCK_HZ_K": CLOCK_HZ // 1000,
        "ROM_START": ROM_START,
        "ROM_SIZE": ROM_SIZE,
        "RAM_START": RAM_START,
        "RAM_SIZE": RAM_SIZE,
        "STACK_TOP": STACK_TOP,
        "STACK_SIZE": STACK_SIZE,
        "CAN_RX_FIFO_DEPTH": CAN_RX_FIFO_DEPTH,
        "CAN_FILTER_SLOTS": CAN_FILTER_SLOTS,
        "VECTOR_PAGE": VECTOR_PAGE,
        **PORTS,
        **CAN_BITS,
        **VECTORS,
    }


TIMING = (
    ("clock", f"{CLOCK_HZ // 1000} kHz by default (BoardConfig.clock_hz); every count in T-states"),
    ("timer", "an interrupt (VEC_TIMER) every period of the rate the firmware is built for "
              "(CLOCK_HZ / rate T-states); a request while the previous one is unserved or a "
              "tick still runs is an overrun"),
    ("compare", "the second timer channel: one VEC_CMP when the tick time (the counter "
                "PORT_TICK_TIME reads, 16 T units, restarting at every timer edge) next equals "
                "the value armed by the PORT_CMP_HI write (in this period if it is still ahead, "
                "else in the next; never for a value past the period). A match while the "
                "previous VEC_CMP request is unserved is a compare overrun (counted, the two "
                "merge); reset disarms it"),
    ("tick", "busy from the acceptance of the timer interrupt to the write of PORT_TICK_DONE, "
             "halted T-states excluded (what `impctl cycles` reports)"),
    ("watchdog", "a fault and a reset when PORT_WDT is not written for BoardConfig."
                 "watchdog_periods periods"),
    ("CAN", "frames arrive whole at the end of their last bit on the bus model (protocol/"
            "bustiming.frame_bits at the bus's bitrate); a queued TX frame starts when the bus "
            "is free; the RX FIFO holds CAN_RX_FIFO_DEPTH frames"),
)
"""How the board's devices behave in time (emulator/board.py implements them)."""


def board_markdown() -> str:
    """docs/board.md's generated part: the memory map, the ports, the CAN controller's bits,
    the interrupt vectors and the timing, from this module (one source)."""
    rows = ["| region | from | to | |", "| --- | --- | --- | --- |",
            f"| ROM | 0x{ROM_START:04X} | 0x{ROM_START + ROM_SIZE - 1:04X} | EPROM; the vector "
            f"table in its last page (I = 0x{VECTOR_PAGE:02X}) |",
            f"| RAM | 0x{RAM_START:04X} | 0x{RAM_START + RAM_SIZE - 1:04X} | static RAM |",
            f"| stack | 0x{STACK_TOP - STACK_SIZE:04X} | 0x{STACK_TOP - 1:04X} | the top "
            f"{STACK_SIZE} bytes of RAM (SP outside them is a board fault) |",
            "", "| port | address | |", "| --- | --- | --- |"]
    rows += [f"| `{n}` | 0x{a:02X} | {d} |" for n, a, d in PORT_TABLE]
    rows += ["", "| bit | value | |", "| --- | --- | --- |"]
    rows += [f"| `{n}` | 0x{v:02X} | {d} |" for n, v, d in CAN_BIT_TABLE]
    rows += ["", "| interrupt vector (IM 2, priority in this order) | byte |", "| --- | --- |"]
    rows += [f"| `{n}` | 0x{v:02X} |" for n, v in VECTORS.items()]
    rows += ["", f"CAN controller: {CAN_FILTER_SLOTS} acceptance ranges, an RX FIFO of "
             f"{CAN_RX_FIFO_DEPTH} frames.", "", "| timing | |", "| --- | --- |"]
    rows += [f"| {n} | {d} |" for n, d in TIMING]
    return "\n".join(rows)

