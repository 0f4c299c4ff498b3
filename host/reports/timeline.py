"""A tick you can look at: one control period of the three axis boards drawn from their
probes (routines as coloured spans by kind, the frames on the bus as blocks with their
identifiers, each board's tick-done, the period and the budget line)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from impctl.emulator.waves import IDLE, Waves, frame_label

KINDS: dict[str, str] = {
    "law": "#4c72b0",
    "multiply": "#dd8452",
    "sin/cos": "#8172b3",
    "wait": "#c44e52",
    "interrupt": "#55a868",
    "bus": "#937860",
    "command": "#da8bc3",
    "tick glue": "#b0b0b0",
}
"""The kinds of work a span shows, and their colours (halted time is left blank)."""


def kind_of(routine: str) -> str | None:
    """The kind a routine's (or wait phase's) time is drawn as; None for a halted CPU."""
    if routine == "halt":
        return None
    if routine.endswith("_wait"):
        return "wait"
    if routine.startswith("isr_"):
        return "interrupt"
    if routine.startswith(("mul", "sq", "mq_")):
        return "multiply"
    if routine.startswith(("sin", "cos")):
        return "sin/cos"
    if routine.startswith(("send_", "can_", "crc8", "part_check", "node_id", "answer_")):
        return "bus"
    if routine.startswith(("cmd_", "rec_", "set_crc", "rej_", "row_lim", "cs_", "lim_")):
        return "command"
    if routine in ("tick", "main", IDLE):
        return "tick glue"
    return "law"


@dataclass
class Span:
    t0: int
    t1: int
    routine: str


@dataclass
class TickView:
    """One period from ``edge_t``: per axis the routine spans and its tick-done instant, and
    the frames on the bus (start, end, label, sender), all in T-states from the edge."""

    title: str
    budget_t: int
    spans: dict[int, list[Span]]
    steps: dict[int, list[Span]]
    """Per axis the steps of the outermost routine (``tick``'s calls: law_x, law_part, …)."""
    done: dict[int, int | None]
    frames: list[tuple[int, int, str, int]]


def longest_tick(boards: dict, t_from: int = 0,
                 t_to: int | None = None) -> tuple[int, int] | None:
    """(timer edge, node) of the tick with the most busy T-states among those whose edge lies
    at or after ``t_from`` and whose period ends by ``t_to`` (None: any), or None."""
    best = None
    for node, board in boards.items():
        budget = board.config.budget_t
        for t in board.ticks:
            if t.busy_t is None or t.edge_t < t_from or \
                    (t_to is not None and t.edge_t + budget > t_to):
                continue
            if best is None or t.busy_t > best[0]:
                best = (t.busy_t, t.edge_t, node)
    return None if best is None else (best[1], best[2])


def tick_view(waves: Waves, edge_t: int, title: str) -> TickView:
    """The period of ``waves`` that starts at the timer edge ``edge_t`` (the boards' timer
    period: longer than the budget where a report stretched it to measure a long tick)."""
    end = edge_t + max(waves.budget_t, getattr(waves.rig, "period_t", 0))
    spans: dict[int, list[Span]] = {}
    steps: dict[int, list[Span]] = {}
    done: dict[int, int | None] = {}

    def cut(ch: list) -> list[Span]:
        out: list[Span] = []
        for (t0, name), (t1, _) in zip(ch, [*ch[1:], (end, "")], strict=True):
            a, b = max(t0, edge_t), min(t1, end)
            if a < b:
                out.append(Span(a - edge_t, b - edge_t, str(name)))
        return out

    for node, probe in sorted(waves.probes.items()):
        spans[node] = cut(probe.changes["routine"])
        steps[node] = cut(probe.changes["step"])
        strobes = [t for t, v in probe.changes["tick_done"] if v == 1 and edge_t <= t < end]
        done[node] = strobes[0] - edge_t if strobes else None
    frames = [(f.start_t - edge_t, f.end_t - edge_t, frame_label(f.msg), f.sender)
              for f in waves.frames if f.end_t > edge_t and f.start_t < end]
    return TickView(title, waves.budget_t, spans, steps, done, frames)


def own_time(view: TickView, node: int) -> dict[str, int]:
    """T-states of axis ``node``'s period in ``view`` per routine (or wait phase), each
    routine's own time with its callees excluded, the largest first; the halted time left
    out."""
    out: dict[str, int] = {}
    for sp in view.spans.get(node, []):
        if kind_of(sp.routine) is not None:
            out[sp.routine] = out.get(sp.routine, 0) + sp.t1 - sp.t0
    return dict(sorted(out.items(), key=lambda kv: (-kv[1], kv[0])))


def plot(views: list[TickView], path: Path, clock_hz: int) -> Path:
    """The views one above the other, one row per axis board and one for the bus."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    from .figures import save_with_legend  # (it puts matplotlib on the Agg backend)

    fig, axes = plt.subplots(len(views), 1, figsize=(15, 3.4 * len(views)), squeeze=False)
    for ax, v in zip(axes[:, 0], views, strict=True):
        rows = sorted(v.spans)
        for i, node in enumerate(rows):
            y = len(rows) - i
            for kind, colour in KINDS.items():
                bars = [(s.t0, s.t1 - s.t0) for s in v.spans[node] if kind_of(s.routine) == kind]
                ax.broken_barh(bars, (y - 0.35, 0.7), facecolors=colour, linewidth=0)
            shade = 0
            for s in v.steps[node]:  # the tick's steps: a labelled lane above the work
                if s.routine in ("halt", "main"):
                    continue
                shade ^= 1
                ax.broken_barh([(s.t0, s.t1 - s.t0)], (y + 0.38, 0.3),
                               facecolors=("#e8e8e8", "#cfcfcf")[shade], linewidth=0)
                if s.t1 - s.t0 > 0.022 * v.budget_t:
                    ax.text((s.t0 + s.t1) / 2, y + 0.53, s.routine, ha="center",
                            va="center", fontsize=6, clip_on=True)
            if v.done[node] is not None:
                ax.plot([v.done[node]] * 2, [y - 0.45, y + 0.7], color="black", lw=1.5)
        for start, end, label, sender in v.frames:
            colour = "#333333" if sender == 0 else KINDS["bus"]
            ax.broken_barh([(start, end - start)], (-0.3, 0.6), facecolors=colour,
                           edgecolor="white", linewidth=0.3)
            ax.text((start + end) / 2, -0.55, label.split(":")[-1], ha="center", va="top",
                    fontsize=5.5, rotation=90, clip_on=True)
        ax.axvline(0, color="black", lw=0.8)
        ax.axvline(v.budget_t, color="#c44e52", lw=1.2, ls="--")
        ax.text(v.budget_t, len(rows) + 0.85, f" budget {v.budget_t} T (next timer edge)",
                color="#c44e52", fontsize=8, va="center")
        worst = max((d for d in v.done.values() if d is not None), default=0)
        ax.set_title(f"{v.title}: last tick-done at {worst} T "
                     f"({100 * worst / v.budget_t:.1f} % of the period, "
                     f"{1e3 * worst / clock_hz:.2f} ms)", fontsize=10, loc="left")
        ax.set_yticks([len(rows) - i for i in range(len(rows))] + [0])
        ax.set_yticklabels([f"axis {n}" for n in rows] + ["CAN bus"])
        ax.set_ylim(-1.9, len(rows) + 1.1)
        right = max([v.budget_t, *(d for d in v.done.values() if d is not None)])
        ax.set_xlim(-0.01 * right, 1.03 * right)
        ax.set_xlabel(f"T-states after the timer edge ({clock_hz / 1e6:g} MHz)")
        ax.grid(axis="x", alpha=0.3)
    handles = [Patch(color=c, label=k) for k, c in KINDS.items()]
    handles += [Patch(color="#333333", label="supervisor frame"),
                Patch(color="white", ec="black", label="| tick done")]
    return save_with_legend(fig, handles, path, dpi=130)
