"""``impctl zwidth``: which impedances (K, b) the controller holds, at a control rate, on the
rig and in the float law — the Z-width of haptics (Colgate and Brown), here for the 2 MHz
fixed-point law with its tick latency.

A trial is a short closed-loop run with isotropic K and b (:func:`trial_scenario`): in free
space, a step of the equilibrium by 20 mm on every axis; on the rigid wall, an approach from
20 mm away with X0 20 mm inside the wall (the harder case: the wall is a stiff spring in series).
It is **held** (:func:`held`) when, over its last :data:`SETTLE_WINDOW_S`, the end point's
oscillation stays below :data:`AMPLITUDE_M` peak to peak (no limit cycle, no growth), on the
wall it stays in contact (no bouncing), and on the rig no axis ended on its safe set or overran.

Engines: ``rig`` (the three emulated boards, the bus and the plant; outside what the firmware
accepts, the trial's K and b are written into the set the boards hold, see :func:`_rig_trial`),
``float`` (the float law sampled at the rate, seeing encoder differences, its torque applied at
the sampling instant: what the rate alone costs) and ``continuous`` (the float law at
:data:`CONTINUOUS_HZ`: the reference). The rig's gap to ``float`` is what the 2 MHz arithmetic
and the boards' compute latency cost.

The float engine also measures designs no firmware runs yet (issue 10's options): with a
``latency`` (the fraction of the period at which each new torque takes effect, as a board's
DAC write does: `impctl cycles`' worst tick over the period) and with ``field_every`` > 1 the
multi-rate law (:class:`impctl.reference.multirate.FieldEvery`: the force field from every
n-th tick's state, a tick late; damping and projection every tick), and with ``local`` the
two-rate law (:mod:`impctl.reference.locallaw`: the full law at the rate and a local loop on
every axis, corrections at fractions of the period from the law's own local derivative), its
encoders the boards' (:data:`ENCODER_LSB`) and its trajectory recorded every plant step
(:data:`RECORD_S`) so that a ringing between ticks is seen. ``k_shape`` makes the trials'
stiffness anisotropic (K = k·diag(k_shape)); the case ``hill`` is free space with a hill of
half the valley's stiffness centred on X0 (its gradient is what the local model's hill term
carries).
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import textwrap
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from impctl.firmware import domain, formats
from impctl.protocol.codec import elim_max_for
from impctl.reference import closedloop
from impctl.reference.command import ImpedanceCommand, isotropic
from impctl.reference.impedance import OBSTACLE_PEAK_RATIO, Obstacle
from impctl.reference.locallaw import LocalDesign, LocalLaw, run_local
from impctl.reference.multirate import FieldEvery
from impctl.reference.plant import Wall
from impctl.reference.scenarios import Scenario

from . import campaign

CASES = ("free", "wall")
ALL_CASES = (*CASES, "hill")
CASE_NAMES = {"free": "free space", "wall": "on the wall", "hill": "on a hill (free space)"}
DURATION_S = 2.0
SETTLE_WINDOW_S = 0.5
AMPLITUDE_M = 0.5e-3
"""Largest peak-to-peak motion of a held impedance over the settle window."""
CONTINUOUS_HZ = 2000
K_GRID = (0.0, 100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 800.0, 1000.0, 1250.0, 1500.0, 2000.0,
          3000.0, 4000.0, 5000.0, 6000.0, 8000.0)
"""Past what any design holds (8 000 N/m at 25 Hz with the local loop; k reaches 8 191)."""
B_GRID = (0.0, 5.0, 10.0, 20.0, 30.0, 40.0, 60.0, 80.0, 100.0, 130.0)
STEP_M = 0.02
WALL_X = 0.80
HILL_RADIUS_M = 0.10
"""The hill case's hill: its radius, centred on X0, its gain half the valley's softest K."""
ENCODER_LSB = tuple(formats.FORMATS[n].scale for n in ("theta", "phi", "r"))
"""The boards' encoder counts (rad, rad, m), for the two-rate law's encoder model."""
RECORD_S = 0.5e-3
"""The two-rate law's trials record the trajectory this often (the plant's step)."""


def trial_scenario(k: float, b: float, case: str,
                   k_shape: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> Scenario:
    """The trial of stiffness ``k`` (N/m; K = k·diag(``k_shape``), isotropic by default) and
    isotropic damping ``b`` (N·s/m)."""
    obstacles: tuple[Obstacle, ...] = ()
    if case in ("free", "hill"):
        start = np.array([0.70, 0.0, 0.80])
        x0, wall = start + STEP_M * np.array([1.0, 1.0, -1.0]), None
        if case == "hill":  # gain = 6·peak/(ratio·R): half the softest K
            gain = 0.5 * k * min(k_shape)
            peak = gain * OBSTACLE_PEAK_RATIO * HILL_RADIUS_M / 6.0
            obstacles = (Obstacle(x0.copy(), HILL_RADIUS_M, peak),)
    elif case == "wall":
        wall = Wall(point=np.array([WALL_X, 0.0, 0.0]), normal=np.array([-1.0, 0.0, 0.0]))
        start = np.array([WALL_X - STEP_M, 0.0, 0.70])
        x0 = np.array([WALL_X + STEP_M, 0.0, 0.70])
    else:
        raise ValueError(f"case {case!r}: choose from {', '.join(ALL_CASES)}")
    # the error clamp: 0.1 m, or what the stiffest row may pull (limits.KE_MAX) — beyond the
    # trial's 0.02 m step even at 8 000 N/m, so it never clamps the trial's own motion
    elim = min(0.1, elim_max_for(k * max(k_shape)))
    cmd = ImpedanceCommand(x0=x0, k=k * np.diag(np.asarray(k_shape, float)), b=isotropic(b),
                           error_limit=elim, obstacles=obstacles)
    return Scenario(f"zwidth-{case}", start, cmd, duration_s=DURATION_S, wall=wall)


@dataclass
class Trial:
    engine: str
    rate_hz: float
    case: str
    k: float
    b: float
    p2p_m: float = math.nan
    final_error_m: float = math.nan
    force_error: float | None = None
    safe: bool = False
    overruns: int = 0
    held: bool = False
    via_bus: bool | None = None
    """Rig: the command went over the bus (inside the acceptance limits) or into RAM."""
    field_every: int = 1
    """Float: the force field formed every this many ticks, a tick late (1: the whole law)."""
    latency: float = 0.0
    """Float: the fraction of the period at which each new torque takes effect."""
    local: str = ""
    """Float: the two-rate law's design (:meth:`LocalDesign.label`; "": none)."""
    k_shape: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """K = k·diag(k_shape)."""
    window_max: int = 0
    """Two-rate law: the largest |Δq| of a velocity window, encoder counts (any axis)."""
    window_saturated: int = 0
    """Two-rate law: the samples whose window's Δq saturated."""
    offset_max: int = 0
    """Two-rate law: the largest |q − q_base| a correction saw, encoder counts."""
    offset_saturated: int = 0
    """Two-rate law: the samples whose offset saturated."""


def oscillation(x: np.ndarray) -> float:
    """Peak-to-peak of the end point's motion about its straight-line trend (m, the largest
    component): what a limit cycle or a growing oscillation leaves, and a slow approach or
    drift does not."""
    t = np.arange(len(x), dtype=float)
    out = 0.0
    for j in range(x.shape[1]):
        fit = np.polyval(np.polyfit(t, x[:, j], 1), t)
        resid = x[:, j] - fit
        out = max(out, float(resid.max() - resid.min()))
    return out


def held(t: Trial, sc: Scenario, traj: closedloop.Trajectory) -> Trial:
    """Fill in ``t``'s measures from its trajectory and decide whether it was held: settled
    (:func:`oscillation` below :data:`AMPLITUDE_M` over the last :data:`SETTLE_WINDOW_S`), on
    the wall in contact throughout that window (no bouncing; with K > 0), and on the rig no
    axis on its safe set at the end and no overrun. How far from X0 it settled and how well it
    presses are reported, not judged: a soft, heavily damped impedance is slow, not unstable."""
    x = np.array(traj.x)
    last = x[int(len(x) * (1 - SETTLE_WINDOW_S / DURATION_S)):]
    t.p2p_m = oscillation(last)
    x0 = np.asarray(sc.command.x0, float)
    t.final_error_m = float(np.linalg.norm(x[-1] - x0))
    ok = t.p2p_m < AMPLITUDE_M and not t.safe and t.overruns == 0
    if sc.wall is not None:
        force = np.array([np.linalg.norm(f) for f in traj.contact_force])
        tail = force[-len(last):]
        depth = np.array([sc.wall.penetration(v) for v in last])
        n = np.asarray(sc.wall.normal, float)
        want = float(n @ np.asarray(sc.command.k, float) @ n) * (sc.wall.penetration(x0) - depth)
        t.force_error = float(np.max(np.abs(tail - want)) / max(float(np.max(want)), 1e-9)) \
            if t.k > 0 else None
        ok = ok and (t.k == 0.0 or bool(np.all(tail > 0)))
    t.held = bool(ok)
    return t


def run_trial(engine: str, rate_hz: float, case: str, k: float, b: float,
              core: str = "z80", field_every: int = 1, latency: float = 0.0,
              local: LocalDesign | None = None,
              k_shape: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> Trial:
    """One trial on ``engine`` (``rig``, ``float`` or ``continuous``); ``field_every``,
    ``latency`` and ``local`` shape the float engine's law (the module's docstring), nothing
    else; ``k_shape`` the float and continuous trials' stiffness."""
    sc = trial_scenario(k, b, case, k_shape)
    if engine != "float" and (field_every != 1 or latency != 0.0 or local is not None):
        raise ValueError(f"engine {engine!r}: field_every, latency and local shape the float "
                         "law only (the rig runs its firmware, the continuous law is ideal)")
    if local is not None and field_every != 1:
        raise ValueError("local: the two-rate law's full law is the whole law (field_every 1)")
    if engine == "rig" and tuple(k_shape) != (1.0, 1.0, 1.0):
        raise ValueError("k_shape: the rig's trials are isotropic (its K is written as k)")
    t = Trial(engine, rate_hz, case, k, b, field_every=field_every, latency=latency,
              k_shape=tuple(k_shape))
    if engine == "continuous":
        traj = closedloop.run_float(sc, rate_hz=CONTINUOUS_HZ)
    elif engine == "float" and local is not None:
        if local.encoder_lsb is None:
            local = replace(local, encoder_lsb=ENCODER_LSB)
        law = LocalLaw(local)
        traj = run_local(sc, law, rate_hz, latency,
                         records_per_tick=max(1, round(1.0 / (rate_hz * RECORD_S))))
        t.local = local.label()
        t.window_max, t.offset_max = max(law.stats["window_max"]), max(law.stats["offset_max"])
        t.window_saturated = law.stats["window_saturated"]
        t.offset_saturated = law.stats["offset_saturated"]
    elif engine == "float":
        law = FieldEvery(field_every, 1) if field_every > 1 else None
        traj = closedloop.run_float(sc, rate_hz=rate_hz, differenced_rates=True,
                                    latency=latency, controller=law)
    elif engine == "rig":
        traj = _rig_trial(sc, t, int(rate_hz), core)
    else:
        raise ValueError(f"engine {engine!r}: choose rig, float or continuous")
    return held(t, sc, traj)


def _rig_trial(sc: Scenario, t: Trial, rate_hz: int, core: str) -> closedloop.Trajectory:
    """The trial on the rig. Inside what the firmware accepts the command goes over the bus as
    any command does; outside it, it goes with no stiffness and the smallest accepted damping,
    and at the start of the first period its set, in every board's RAM, gets the trial's K and
    b (the same bytes on every board, so that their shares still add up)."""
    from impctl.firmware.golden import ParamSet
    from impctl.protocol.codec import CommandError, validate

    from ..rig.scenario_runner import run_rig

    try:
        validate(sc.command, rate_hz)
        poke = None
    except CommandError:
        lim = domain.render_limits(rate_hz)
        sc = replace(sc, command=replace(sc.command, k=isotropic(0.0), b=isotropic(lim.b_min)))
        kq, bq = formats.to_q("k", t.k), formats.to_q("b", t.b)

        def poke(rig, sup, k: int) -> None:
            if k != 0:
                return
            addr = rig.fw.image.symbols["p_u"]
            for board in rig.boards.values():
                at = int.from_bytes(board.read_ram(addr, 2), "little")
                p = ParamSet.from_bytes(board.read_ram(at, len(ParamSet().to_bytes())))
                p.k_diag, p.k_off, p.b = (kq, kq, kq), (0, 0, 0), bq
                board.core.write_block(at, p.to_bytes())

    r = run_rig(sc, rate_hz=rate_hz, core=core, fault=poke)
    sym = r.rig.fw.image.symbols
    t.safe = any(b.read_ram(sym["safe"], 1)[0] for b in r.rig.boards.values())
    t.overruns = sum(b.overruns for b in r.rig.boards.values())
    t.via_bus = poke is None
    return r.traj


def _run(args: tuple) -> Trial:
    return run_trial(*args)


def grid(engines: tuple[str, ...], rates: tuple[float, ...], ks=K_GRID, bs=B_GRID,
         cases=CASES, core: str = "z80", workers: int | None = None,
         scheduler: str | None = None, progress=None, field_every: int = 1,
         latency: float = 0.0, local: LocalDesign | None = None,
         k_shape: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> list[Trial]:
    """Every trial of the grid, on every core (a process per worker) or a Dask cluster;
    ``field_every``, ``latency`` and ``local`` for the float engine's trials, ``k_shape``
    for all but the rig's."""
    def law(e: str) -> tuple:
        shape = (1.0, 1.0, 1.0) if e == "rig" else tuple(k_shape)
        return (field_every, latency, local, shape) if e == "float" else (1, 0.0, None, shape)

    jobs = [(e, float(r), c, k, b, core, *law(e)) for e in engines
            for r in (rates if e != "continuous" else (CONTINUOUS_HZ,))
            for c in cases for k in ks for b in bs]
    try:
        return campaign.run(_run, jobs, workers, scheduler, progress)
    except campaign.Interrupted as stop:  # Ctrl-C: the trials that finished
        if not stop.done:
            raise
        return stop.done


@dataclass(frozen=True)
class Region:
    """A box of the grid held in every case: stiffness up to ``k_max`` with damping from
    ``b_min`` to ``b_max``; ``k_fail``: the next stiffness of the grid, not held throughout that
    damping band (None: the grid ends first)."""

    k_max: float
    b_min: float
    b_max: float
    k_fail: float | None = None


def largest_box(trials: list[Trial]) -> Region | None:
    """Over the grid points of ``trials`` (one engine, one rate): the box [0, k_max] ×
    [b_min, b_max] in which every point is held in every case, the one covering the most grid
    points (stiffness × the damping values of the band; then the stiffer); None if no damping
    holds even K = 0."""
    ok: dict[tuple[float, float], bool] = {}
    for t in trials:
        key = (t.k, t.b)
        ok[key] = ok.get(key, True) and t.held
    ks = sorted({k for k, _ in ok})
    bs = sorted({b for _, b in ok})
    best: tuple | None = None
    for i, lo in enumerate(bs):
        for hi in bs[i:]:
            band = [b for b in bs if lo <= b <= hi]
            kmax, fail = None, None
            for k in ks:
                if all(ok.get((k, b), False) for b in band):
                    kmax = k
                else:
                    fail = k
                    break
            if kmax is None:
                continue
            score = (kmax * len(band), kmax)
            if best is None or score > best[0]:
                best = (score, Region(kmax, lo, hi, fail))
    return None if best is None else best[1]


def summary(trials: list[Trial]) -> dict:
    """Per engine and rate: the held points and the largest held box."""
    out: dict = {}
    for key in sorted({(t.engine, t.rate_hz) for t in trials}):
        sub = [t for t in trials if (t.engine, t.rate_hz) == key]
        box = largest_box(sub)
        out[f"{key[0]}@{key[1]:g}"] = {
            "engine": key[0], "rate_hz": key[1],
            "field_every": sub[0].field_every, "latency": sub[0].latency,
            "local": sub[0].local, "k_shape": list(sub[0].k_shape),
            "window_max": max(t.window_max for t in sub),
            "window_saturated": sum(t.window_saturated for t in sub),
            "held": sum(t.held for t in sub), "trials": len(sub),
            "cases": [c for c in ALL_CASES if any(t.case == c for t in sub)],
            "held_b": {f"{k:g}": v for k, v in held_bands(sub).items()},
            "largest_box": None if box is None else asdict(box)}
    return out


def write(trials: list[Trial], out: Path) -> list[Path]:
    """grid.json, grid.csv and zwidth.png into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    rows = [asdict(t) for t in trials]
    (out / "grid.json").write_text(json.dumps({"trials": rows, "summary": summary(trials)},
                                              indent=1) + "\n")
    with (out / "grid.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return [out / "grid.json", out / "grid.csv", plot(trials, out / "zwidth.png")]


def plot(trials: list[Trial], path: Path) -> Path:
    """One panel per rate and case: the rig's held (filled) and not held (×) points over the
    float law's held region at that rate (shaded) and the continuous law's (outlined)."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    from ..reports.figures import save_with_legend  # (it puts matplotlib on the Agg backend)

    rates = sorted({t.rate_hz for t in trials if t.engine != "continuous"})
    cases = [c for c in ALL_CASES if any(t.case == c for t in trials)]
    fig, axes = plt.subplots(len(cases), len(rates),
                             figsize=(max(4.2 * len(rates), 9.0), 3.6 * len(cases)),
                             squeeze=False, sharex=True, sharey=True)
    for j, rate in enumerate(rates):
        for i, case in enumerate(cases):
            ax = axes[i, j]
            for engine, style in (("float", dict(s=260, marker="s", color="#c9dcef")),
                                  ("continuous", dict(s=120, marker="s", facecolors="none",
                                                      edgecolors="#7f7f7f"))):
                pts = [t for t in trials if t.engine == engine and t.case == case and t.held
                       and (engine == "continuous" or t.rate_hz == rate)]
                ax.scatter([t.k for t in pts], [t.b for t in pts], zorder=1, **style)
            rig = [t for t in trials if t.engine == "rig" and t.case == case
                   and t.rate_hz == rate]
            ax.scatter([t.k for t in rig if t.held], [t.b for t in rig if t.held], s=22,
                       color="#2a7f3f", zorder=3)
            ax.scatter([t.k for t in rig if not t.held], [t.b for t in rig if not t.held],
                       s=22, marker="x", color="#c44e52", zorder=3)
            every = [t for t in trials if t.engine == "rig" and t.rate_hz == rate]
            if every and all(t.overruns for t in every):
                ax.text(0.5, 0.5, "the firmware does not fit this rate:\nevery tick overruns"
                        f"\n(impctl cycles --rate {rate:g})", transform=ax.transAxes,
                        ha="center", va="center", fontsize=9, color="#c44e52",
                        bbox=dict(facecolor="white", alpha=0.85, edgecolor="none"))
            outline = accepted_outline(int(rate))
            ax.add_patch(Polygon(outline, closed=True, fill=False, edgecolor="#2a7f3f",
                                 lw=1.5, ls="--", zorder=2))
            ax.set_title(f"{rate:g} Hz, {CASE_NAMES[case]}", fontsize=10)
            if i == len(cases) - 1:
                ax.set_xlabel("stiffness K (N/m)")
            if j == 0:
                ax.set_ylabel("damping b (N·s/m)")
            ax.grid(alpha=0.3)
    design = _float_design(trials)
    float_label = textwrap.fill("float law at the rate: held" + design, 60 if design else 200)
    engines = {t.engine for t in trials}
    handles = [(plt.Line2D([], [], marker="o", ls="", color="#2a7f3f", label="rig: held"),
                "rig"),
               (plt.Line2D([], [], marker="x", ls="", color="#c44e52", label="rig: not held"),
                "rig"),
               (plt.Line2D([], [], marker="s", ls="", color="#c9dcef", ms=12,
                           label=float_label), "float"),
               (plt.Line2D([], [], marker="s", ls="", mfc="none", mec="#7f7f7f", ms=9,
                           label="float law, continuous time: held"), "continuous"),
               (plt.Line2D([], [], ls="--", color="#2a7f3f",
                           label="what the firmware built for the rate accepts "
                                 "(render_limits.json)"), "float")]
    shown = [h for h, e in handles if e in engines or e == "float"]
    ncol = len(shown) if fig.get_figwidth() >= 12 else 3  # one rate's panels: two rows
    rows = -(-len(shown) // ncol)
    lines = float_label.count("\n") + rows - 1  # a wrapped label wants a taller legend row
    top = 0.94 - 0.14 * lines / fig.get_figheight()
    return save_with_legend(fig, shown, path, dpi=120, top=top, ncol=ncol)


def accepted_outline(rate_hz: int) -> list[tuple[float, float]]:
    """The outline, in (K, b), of what the firmware built for ``rate_hz`` accepts: its box or
    the staircase of its damping bands (each band's row-sum limit up to its stiffness)."""
    bands = sorted(domain.render_limits(rate_hz).bands())
    pts = [(0.0, bands[0][0])]
    for lo, hi, k in bands:
        pts += [(k, lo), (k, hi)]
    return [*pts, (0.0, bands[-1][1])]


def design_label(field_every: int, latency: float, local: str = "",
                 k_shape: tuple[float, ...] = (1.0, 1.0, 1.0)) -> str:
    """The float engine's law in words, " (...)" ("" for the whole law with no latency)."""
    parts = [f"the field every {field_every} ticks, a tick late"] if field_every != 1 else []
    parts += [f"torque at {latency:g} of the period"] if latency else []
    parts += [local] if local else []
    if tuple(k_shape) != (1.0, 1.0, 1.0):
        parts += ["K = k·diag(" + ", ".join(f"{v:g}" for v in k_shape) + ")"]
    return f" ({'; '.join(parts)})" if parts else ""


def _float_design(trials: list[Trial]) -> str:
    """The float engine's law, for the plot's legend."""
    t = next((t for t in trials if t.engine == "float"), None)
    return "" if t is None else design_label(t.field_every, t.latency, t.local, t.k_shape)


def held_bands(trials: list[Trial]) -> dict[float, list[float]]:
    """Over ``trials`` (one engine, one rate): for each stiffness the dampings held in every
    case."""
    ok: dict[tuple[float, float], bool] = {}
    for t in trials:
        ok[t.k, t.b] = ok.get((t.k, t.b), True) and t.held
    return {k: [b for (kk, b), v in sorted(ok.items()) if kk == k and v]
            for k in sorted({k for k, _ in ok})}


def format_bands(bands: dict, bs: list[float]) -> str:
    """``held_bands`` as "K 1000: b 20–130; K 5000: b 60–130; K 8000: none", each run of
    the damping grid held in a row written as its ends."""
    grid_b = sorted(bs)
    out = []
    for k, held_b in bands.items():
        runs: list[list[float]] = []
        for b in grid_b:
            if b in held_b:
                if runs and grid_b.index(b) == grid_b.index(runs[-1][-1]) + 1:
                    runs[-1].append(b)
                else:
                    runs.append([b])
        text = ", ".join(f"{r[0]:g}" if len(r) == 1 else f"{r[0]:g}–{r[-1]:g}" for r in runs)
        out.append(f"K {float(k):g}: {('b ' + text) if runs else 'none'}")
    return "; ".join(out)


STANDARD_RATES = (25, 50, 100)


def rates_up_to(rate_hz: int) -> tuple[int, ...]:
    """The rates ``impctl zwidth --rate R`` measures: the standard ones up to R, and R."""
    return tuple(sorted({r for r in STANDARD_RATES if r <= rate_hz} | {int(rate_hz)}))


def measure(rate_hz: int, engine: str = "rig", ks=K_GRID, bs=B_GRID, core: str = "z80",
            workers: int | None = None, progress=None,
            trials: list[Trial] | None = None, scheduler: str | None = None,
            field_every: int = 1, latency: float = 0.0, local: LocalDesign | None = None,
            k_shape: tuple[float, float, float] = (1.0, 1.0, 1.0), cases=CASES,
            only_rate: bool = False) -> dict:
    """The Z-width at every rate up to ``rate_hz``: the float law at each rate (shaped by
    ``field_every``, ``latency`` and ``local``) and in continuous time, and with
    ``engine="rig"`` the rig too (or the report of ``trials`` measured before); ``only_rate``:
    the float law at ``rate_hz`` alone (a design's own row: no lower rate, no continuous
    reference). Returns the report (its ``trials`` are :class:`Trial` objects)."""
    engines = ("float", "continuous") + (("rig",) if engine == "rig" else ())
    rates = rates_up_to(rate_hz)
    if only_rate:
        if engine != "float":
            raise ValueError("only_rate measures the float law alone: engine float")
        engines, rates = ("float",), (int(rate_hz),)
    label = "" if local is None else local.label()
    if trials is None:
        trials = grid(engines, rates, ks, bs, cases, core=core, workers=workers,
                      scheduler=scheduler, progress=progress, field_every=field_every,
                      latency=latency, local=local, k_shape=k_shape)
    else:
        ks, bs = sorted({t.k for t in trials}), sorted({t.b for t in trials})
        first = next((t for t in trials if t.engine == "float"), None)
        if first is not None:
            field_every, latency = first.field_every, first.latency
            label, k_shape = first.local, tuple(first.k_shape)
    return {"rates_hz": list(rates), "engines": list(engines), "k_grid": list(ks),
            "b_grid": list(bs), "criteria": {"settle_window_s": SETTLE_WINDOW_S,
                                             "amplitude_m": AMPLITUDE_M,
                                             "float_latency": latency,
                                             "float_field_every": field_every,
                                             "float_local": label,
                                             "k_shape": list(k_shape),
                                             "continuous_hz": CONTINUOUS_HZ},
            "summary": summary(trials), "trials": trials}


def box_held(trials: list[Trial], box: dict) -> bool:
    """Is every grid point of ``box`` (stiffness up to k_max, damping b_min..b_max) among
    ``trials`` (one engine, one rate) held in every case?"""
    inside = [t for t in trials
              if t.k <= box["k_max"] + 1e-9 and box["b_min"] - 1e-9 <= t.b <= box["b_max"] + 1e-9]
    return bool(inside) and all(t.held for t in inside)


def staircase(trials: list[Trial]) -> dict | None:
    """Over the rig's trials of one rate: for each damping band between two neighbouring
    grid dampings, the largest stiffness held, with every smaller one of the grid, in every
    case at both of its ends — the acceptance staircase (render_limits.json's ``steps``);
    bands of no stiffness at either end of the range dropped, equal neighbours merged, none
    past the arithmetic domain's damping (limits.B_MAX: the grid measures beyond it)."""
    from impctl.protocol.limits import B_MAX

    ks = sorted({t.k for t in trials})
    bs = sorted({t.b for t in trials if t.b <= B_MAX + 1e-9})
    ok: dict[tuple[float, float], bool] = {}
    for t in trials:
        ok[t.k, t.b] = ok.get((t.k, t.b), True) and t.held
    top = {}
    for b in bs:
        held = 0.0 if ok.get((0.0, b)) else None
        for k in ks:
            if not ok.get((k, b)):
                break
            held = k
        top[b] = held
    bands = [[lo, hi, min(top[lo], top[hi])] for lo, hi in itertools.pairwise(bs)
             if top[lo] is not None and top[hi] is not None]
    while bands and bands[0][2] == 0.0:
        bands.pop(0)
    while bands and bands[-1][2] == 0.0:
        bands.pop()
    merged: list[list[float]] = []
    for band in bands:
        if merged and merged[-1][2] == band[2] and merged[-1][1] == band[0]:
            merged[-1][1] = band[1]
        else:
            merged.append(band)
    if not merged:
        return None
    return {"k_max": max(k for _, _, k in merged), "b_min": merged[0][0],
            "b_max": merged[-1][1], "k_fail": None, "steps": merged}


def limits_table(report: dict, margin: float, command: str, trials: list[Trial] | None = None,
                 previous: dict | None = None) -> dict:
    """The rig's held boxes as the acceptance table ``protocol/render_limits.json``
    (:func:`impctl.firmware.domain.render_limits`): ``margin`` is the fraction of the box's
    stiffness the firmware gives up (0: the box's corners, measured held, are accepted, and
    ``k_fail`` says how far the first stiffness not held lies beyond). A rate of the
    ``previous`` table whose box the new ``trials`` still hold throughout keeps it, so that
    accepted commands stay accepted while the measurement agrees with them; any other rate
    gets its largest held box (:func:`largest_box`), or, where its design runs the local loop
    (``limits.local_n_for``), the staircase it holds (:func:`staircase`); a rate this report
    did not measure keeps its row."""
    from impctl.protocol.limits import local_n_for

    rates = dict((previous or {}).get("rates", {}))
    for entry in report["summary"].values():
        if entry["engine"] == "rig" and entry["largest_box"] is not None:
            key = str(int(entry["rate_hz"]))
            old = (previous or {}).get("rates", {}).get(key)
            sub = [t for t in trials or [] if t.engine == "rig" and t.rate_hz == entry["rate_hz"]]
            stairs = staircase(sub) if local_n_for(entry["rate_hz"]) and sub else None
            if stairs is not None:
                rates[key] = {**stairs, "local_n": local_n_for(entry["rate_hz"])}
            else:
                rates[key] = old if old is not None and box_held(sub, old) \
                    else entry["largest_box"]
    if not rates:
        raise ValueError("no rig rate held any box: nothing to derive limits from")
    return {"margin": margin, "command": command, "rates": rates}


def scenarios_refused(table: dict, rate_hz: int) -> list[str]:
    """The scenarios (figure3, contact, free) whose stiffness or damping an acceptance table
    (``limits_table``) would refuse at ``rate_hz``, each named with its values and the limit:
    new limits that a scenario's own command no longer fits."""
    from impctl.protocol.limits import render_limits
    from impctl.reference.scenarios import SCENARIOS

    lim = render_limits(rate_hz, table)
    out = []
    for name, make in SCENARIOS.items():
        cmd = make(0).command
        k = float(np.max(np.sum(np.abs(np.asarray(cmd.k, float)), axis=1)))
        b = float(np.asarray(cmd.b, float).reshape(-1)[0])
        k_max = lim.k_max_at(b)
        if k_max is None or k > k_max + 1e-9:
            out.append(f"{name} (K row {k:g} N/m, b {b:g} N·s/m) is outside K ≤ {lim.k_max:g} "
                       f"N/m, b {lim.b_min:g}–{lim.b_max:g} N·s/m at {rate_hz} Hz")
    return out


def load_grid(path: Path) -> list[Trial]:
    """The trials of a ``grid.json`` written by :func:`write` (to derive limits again)."""
    return [Trial(**row) for row in json.loads(Path(path).read_text())["trials"]]


def format_report(r: dict) -> str:
    cases = sorted({c for e in r["summary"].values() for c in e.get("cases", CASES)},
                   key=ALL_CASES.index)
    lines = [f"impctl zwidth: held impedances (K {min(r['k_grid']):g}–{max(r['k_grid']):g} N/m"
             f" × b {min(r['b_grid']):g}–{max(r['b_grid']):g} N·s/m, held in every case: "
             f"{', '.join(CASE_NAMES[c] for c in cases)})"]
    for e in r["summary"].values():
        box = e["largest_box"]
        where = "none held" if box is None else (
            f"K ≤ {box['k_max']:g} N/m with b {box['b_min']:g}–{box['b_max']:g} N·s/m"
            + (f" ({box['k_fail']:g} N/m not held)" if box.get("k_fail") else ""))
        law = design_label(e.get("field_every", 1), e.get("latency", 0.0), e.get("local", ""),
                           e.get("k_shape", (1.0, 1.0, 1.0))) if e["engine"] == "float" else ""
        lines.append(f"  {e['engine']:>10s} {e['rate_hz']:6g} Hz: {e['held']:3d}/{e['trials']}"
                     f" held; largest held box {where}{law}")
        if "held_b" in e:
            lines.append("  " + " " * 20 + format_bands(e["held_b"], r["b_grid"]))
        if e.get("local"):
            lines.append("  " + " " * 20 + f"velocity windows: |Δq| up to {e['window_max']} "
                         f"counts, {e['window_saturated']} samples saturated")
    for f in r.get("files", []):
        lines.append(f"  wrote {f}")
    return "\n".join(lines)
