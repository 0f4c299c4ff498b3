"""``impctl accuracy`` and ``impctl cycles``: the fixed-point law measured against the golden
model and the float law, and its T-states per tick on the emulated boards."""

from __future__ import annotations

import math

import can
import numpy as np
from impctl.emulator.harness import AxisHarness, BoardsOnBus
from impctl.emulator.profiler import Profiler
from impctl.emulator.waves import Waves
from impctl.firmware import domain, error_bound, golden
from impctl.firmware import hardware as hw
from impctl.firmware.build import DEFAULT_RATE_HZ, Build, cached
from impctl.firmware.formats import FORMATS
from impctl.firmware.safety import CMD_STEP_T
from impctl.protocol import dbc
from impctl.protocol.codec import B_LSB, K_LSB, Encoder
from impctl.protocol.dbc import AXES
from impctl.reference.axis_law import HillSpec, axis_torque
from impctl.reference.impedance import Stiffness
from impctl.reference.params import DEFAULT_ARM

from ..bus.bringup import busy_summary
from . import campaign


def float_counts(axis: int, s: domain.Sample, c: golden.AxisConstants) -> float:
    """The float law at the sample's quantized inputs, in DAC counts (limits applied)."""
    p = s.params
    lsb = {name: FORMATS[name].scale for name in ("k", "x0", "elim", "iota", "gain", "b", "f")}
    k = np.array(p.k_matrix()) * lsb["k"]
    hills = [HillSpec(np.array(p.obs_c[o]) * lsb["x0"], p.obs_iota[o] * lsb["iota"],
                      p.obs_gain[o] * lsb["gain"])
             for o in range(2) if p.flags & (golden.FLAG_OBS0 << o)]
    per_count = FORMATS[("theta", "phi", "r")[axis - 1]].scale
    tau = axis_torque(axis, s.q, s.inp.dq * per_count * c.rate_hz, np.array(p.x0) * lsb["x0"], k,
                      max(0, p.elim) * lsb["elim"], p.b * lsb["b"], np.array(p.force) * lsb["f"],
                      hills, bool(p.flags & golden.FLAG_GRAVITY))
    counts = tau / DEFAULT_ARM.torque_limits[axis - 1] * hw.DAC_ZERO
    tl = max(0, min(2047, p.torque_limit))
    counts = max(-tl, min(tl, counts))
    rl = max(0, min(4095, p.rate_limit))
    return max(s.inp.prev - rl, min(s.inp.prev + rl, counts))


ACCURACY_CHUNK = 500
"""Samples per work item of the accuracy campaign; item j draws from its own generator
(seed, j), so the result is the same for any number of workers."""

_harnesses: dict[tuple[int, str, str], dict[int, AxisHarness]] = {}


def _boards(rate_hz: int, core: str, role: str) -> dict[int, AxisHarness]:
    """The three boards of this process for ``role`` ("tick" or "correction": a correction
    run by hand moves its board's sample schedule, so the two never share a board)."""
    key = (rate_hz, core, role)
    if key not in _harnesses:
        fw = cached("axis", rate_hz)
        _harnesses[key] = {a: AxisHarness(fw, a, core) for a in AXES}
    return _harnesses[key]


def _command(s: domain.Sample):
    """The sample's quantized parameter set as the float law's command (stiffness, damping,
    error clamp: what the local loop's coefficients take)."""
    from impctl.reference.command import ImpedanceCommand, isotropic

    p = s.params
    return ImpedanceCommand(x0=np.array(p.x0) * FORMATS["x0"].scale,
                            k=np.array(p.k_matrix()) * FORMATS["k"].scale,
                            b=isotropic(p.b * FORMATS["b"].scale),
                            error_limit=max(0, p.elim) * FORMATS["elim"].scale)


def valley_mask(s: domain.Sample, x: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mask, own, near): the valley's linear mask M the float correction is evaluated with at
    the sample, the float law's own decision at its X (1 inside the clamp, 0 clamped), and
    which components lie within error_bound.EPS_E of the clamp's edge. M is the float's own
    decision but for those: there the firmware's X (``x``, 2^-29 m) and its rounded e may
    put the component on either side of the edge within their error, and a step of κ by a
    whole k·lever² is not an error of the arithmetic, so M takes the firmware's decision
    (golden.linear_mask). accuracy() reports how many samples that concerned and what the
    float's own decision would give."""
    from impctl.reference import spherical

    cmd = _command(s)
    x_f = spherical.forward(s.q, DEFAULT_ARM)
    own = Stiffness(cmd.k, cmd.x0, cmd.error_limit).unclamped(x_f)
    near = np.abs(np.abs(cmd.x0 - x_f) - cmd.error_limit) <= error_bound.EPS_E
    fw = np.array(golden.linear_mask(x, s.params), float)
    return np.where(near, fw, own), own, near


def float_correction(axis: int, s: domain.Sample, c: golden.AxisConstants, base: float,
                     dq_s: int, d: int, mask: np.ndarray | None = None) -> float:
    """The float two-rate law's correction (reference.locallaw) of the full law's command
    ``base`` (DAC counts) at the sample's state, for an offset of ``dq_s`` encoder counts from
    its sample and a velocity difference ``d`` (counts per tick), DAC counts, limited; the
    valley's mask ``mask`` (:func:`valley_mask`; None: the float law's own decision)."""
    from impctl.reference.locallaw import LocalModel, correction, local_coefficients

    from ..rig.twins import FIRMWARE_TERMS

    p = s.params
    kappa, beta = local_coefficients(_command(s), s.q, DEFAULT_ARM, FIRMWARE_TERMS, mask)
    enc = FORMATS[("theta", "phi", "r")[axis - 1]].scale
    per_nm = hw.DAC_ZERO / DEFAULT_ARM.torque_limits[axis - 1]
    moved = np.zeros(3)
    moved[axis - 1] = dq_s * enc  # the offset from the base's sample, and the velocity's
    faster = np.zeros(3)
    faster[axis - 1] = d * enc * c.rate_hz  # difference (counts a tick to rad/s, m/s)
    still = np.zeros(3)
    out = base + correction(LocalModel(still, still, still, kappa, beta), moved,
                            faster)[axis - 1] * per_nm
    tl = max(0, min(2047, p.torque_limit))
    return max(-tl, min(tl, out))


def _draw(rng: np.random.Generator, edge: bool, k_max: float | None) -> domain.Sample:
    """A sample of the campaign: the domain's default draw, or with ``k_max`` (N/m) the
    stiffness's row sums and the hills' gains up to it."""
    if k_max is None:
        return domain.draw(rng, edge=edge)
    return domain.draw(rng, edge=edge, k_max=k_max, hill_k_max=k_max)


def _accuracy_chunk(item: tuple) -> tuple[int, list[list[float]], dict]:
    """One work item: (seed, j, samples, rate, core, chunk, k_max) -> mismatches,
    |golden − float| per axis (the full law's, then the corrections'), the valley masks'
    counts (:func:`valley_mask`: samples near the clamp's edge, those where the firmware's
    decision was taken, disagreements beyond the band) and per axis the corrections' largest
    error with the float's own decision. The three boards are booted once per process and
    reused: a tick's result depends on its inputs only (every mismatch would show it)."""
    seed, j, n, rate_hz, core, chunk, k_max = item
    harness = _boards(rate_hz, core, "tick")
    c = golden.AxisConstants(rate_hz=rate_hz)
    rng = np.random.default_rng([seed, j])
    errs: list[list[float]] = [[], [], [], [], [], []]
    masks = {"near_edge": 0, "firmware_decided": 0, "beyond_band": 0,
             "own_max_err_lsb": [0.0, 0.0, 0.0], "bound_ratio_max": [0.0, 0.0, 0.0]}
    mismatches = 0
    for k in range(n):
        s = _draw(rng, (j * chunk + k) % 10 == 0, k_max)
        counts = (s.inp.th, s.inp.ph, s.inp.rho)
        mask = None
        for a, h in harness.items():
            dac = h.tick(s.inp, s.params, {m: counts[m - 1] for m in AXES if m != a})
            g = golden.tick(a, s.inp, s.params, c)
            if dac != g.dac:
                mismatches += 1
            err = abs(g.counts - float_counts(a, s, c))
            errs[a - 1].append(err)
            ratio = err / error_bound.sample_bound_lsb(a, s, rate_hz)  # its own bound
            masks["bound_ratio_max"][a - 1] = max(masks["bound_ratio_max"][a - 1], ratio)
            if not c.local_n:
                continue
            if mask is None:  # X is the same on every axis: the mask once a sample
                mask = valley_mask(s, g.x)
                fw_mask, own, near = mask
                masks["near_edge"] += int(near.any())
                masks["firmware_decided"] += int(np.any(fw_mask != own))
                masks["beyond_band"] += int(np.any(
                    (np.array(golden.linear_mask(g.x, s.params)) != own) & ~near))
            # a correction of this tick's command, on its own board
            mismatches += _correction_sample(a, s, c, g, rng, core, errs[3 + a - 1], mask,
                                             masks["own_max_err_lsb"])
    return mismatches, errs, masks


def _correction_sample(axis: int, s: domain.Sample, c: golden.AxisConstants,
                       g: golden.TickTrace, rng: np.random.Generator, core: str,
                       errs: list[float], mask: tuple, own_max: list[float]) -> int:
    """One correction of the local loop after the tick ``g``: the own encoder moved by up to
    ±300 counts from the tick's sample, by up to ±150 over the window; the firmware's write
    (isr_local on a board of its own) against golden.correction (returns 1 on a mismatch),
    golden against the float correction with the valley's mask ``mask`` (:func:`valley_mask`;
    its error appended, DAC LSB; ``own_max[axis − 1]``: the largest with the float's own
    decision)."""
    h = _boards(c.rate_hz, core, "correction")[axis]
    own = (s.inp.th, s.inp.ph, s.inp.rho)[axis - 1]
    dq_s, dw = int(rng.integers(-300, 301)), int(rng.integers(-150, 151))
    q, age = (own + dq_s) & 0xFFFF, int(rng.integers(1, 2 * max(1, c.local_n)))
    base = golden.LocalBase(g.base, own, s.inp.dq, g.kc, g.bc, age)
    for name, v in (("l_base", g.base), ("l_q", own), ("l_dq", s.inp.dq), ("l_kc", g.kc),
                    ("l_bc", g.bc), ("l_rl", max(0, min(4095, s.params.rate_limit))),
                    ("l_tl", max(0, min(2047, s.params.torque_limit))),
                    ("l_prev", q - dw), ("prev_counts", g.counts), ("l_at", 0)):
        h.poke(name, (v & 0xFFFF).to_bytes(2, "little"))
    h.poke("l_k", b"\x01")
    h.poke("l_age", bytes([age - 1]))
    h.board.encoder = q
    h.call("isr_local")
    want = golden.correction(base, q, (q - dw) & 0xFFFF, g.counts, s.params, c)
    d = golden.sat16(dw * c.local_n - s.inp.dq)
    fw_mask, own, _near = mask
    err = abs(want - float_correction(axis, s, c, g.base, dq_s, d, fw_mask))
    errs.append(err)
    if np.any(fw_mask != own):
        err = abs(want - float_correction(axis, s, c, g.base, dq_s, d, own))
    own_max[axis - 1] = max(own_max[axis - 1], err)
    return int(h.s16("l_counts") != want)


def accuracy(samples: int, seed: int, rate_hz: int = DEFAULT_RATE_HZ, core: str = "z80",
             progress=None, workers: int | None = None, scheduler: str | None = None,
             chunk: int = ACCURACY_CHUNK, k_max: float | None = None) -> dict:
    """Firmware vs golden (mismatches) and vs float (error in DAC LSB and N·m / N), over
    ``samples`` whole-tick inputs in chunks of ``chunk`` on ``workers`` processes (default
    every core) or a Dask ``scheduler``: the same figures for any of them. ``k_max`` (N/m):
    the stiffness's row sums and the hills' gains drawn up to it (None: the domain's default
    draw, row sums up to K_DRAW_MAX and hills up to HILL_PEAK_MAX whatever their gain). Per
    axis of the full law: the first-order bound over that domain (``bound_lsb``,
    error_bound.bound_lsb) and the largest ratio of a sample's error to its own bound
    (error_bound.sample_bound_lsb: at most 1 by derivation)."""
    if k_max is not None and not 0 < k_max <= domain.K_MAX:
        raise ValueError(f"k_max: {k_max} N/m out of range (0, {domain.K_MAX:g}]")
    items = [(seed, j, min(chunk, samples - j * chunk), rate_hz, core, chunk, k_max)
             for j in range(-(-samples // chunk))]
    done = None if progress is None else \
        (lambda k, _n: progress(min(k * chunk, samples), samples))
    try:
        results, interrupted = campaign.run(_accuracy_chunk, items, workers, scheduler,
                                            done), False
    except campaign.Interrupted as stop:  # Ctrl-C: the report over the chunks that finished
        if not stop.done:
            raise
        results, interrupted = stop.done, True
    samples = sum(item[2] for item in items[:len(results)])
    errs: dict[int, list[float]] = {i: [] for i in range(6)}
    mismatches = 0
    masks = {"near_edge": 0, "firmware_decided": 0, "beyond_band": 0}
    own_max = [0.0, 0.0, 0.0]
    ratio = [0.0, 0.0, 0.0]
    for m, e, mk in results:
        mismatches += m
        for i in range(6):
            errs[i].extend(e[i])
        for name in masks:
            masks[name] += mk[name]
        own_max = [max(a, b) for a, b in zip(own_max, mk["own_max_err_lsb"], strict=True)]
        ratio = [max(a, b) for a, b in zip(ratio, mk["bound_ratio_max"], strict=True)]

    def summary(n: int, e: list[float]) -> dict:
        e = np.array(e)
        lsb = DEFAULT_ARM.torque_limits[n - 1] / hw.DAC_ZERO
        return {"axis": n, "max_err_lsb": float(e.max()),
                "p99_err_lsb": float(np.percentile(e, 99)),
                "mean_err_lsb": float(e.mean()), "max_err_nm": float(e.max() * lsb),
                "lsb_nm": lsb, "unit": "N" if n == 3 else "N·m"}

    out = {"samples": samples, "seed": seed, "rate_hz": rate_hz,
           "local_n": golden.AxisConstants(rate_hz=rate_hz).local_n,
           "k_max_n_per_m": domain.K_DRAW_MAX if k_max is None else k_max,
           "hill_gain_max_n_per_m": k_max, "mismatches_vs_golden": mismatches,
           "axes": [summary(n, errs[n - 1])
                    | {"bound_lsb": error_bound.bound_lsb(n, rate_hz, k_max),
                       "max_ratio_to_sample_bound": ratio[n - 1]} for n in AXES],
           "interrupted": interrupted}
    if errs[3]:  # the local loop's corrections: against the float two-rate law
        out["corrections"] = [summary(n, errs[3 + n - 1]) | {"max_err_lsb_float_mask": m}
                              for n, m in zip(AXES, own_max, strict=True)]
        out["valley_mask"] = {"band_m": error_bound.EPS_E, **masks}
    return out


WORKLOADS = ("worst", "worst+command", "worst+set", "typical", "idle")
TIMELINES = ("worst", "worst+command")
"""The workloads ``impctl cycles --timeline`` draws."""
REPORTED = ("worst", "worst+command", "typical", "idle")
"""The workloads whose ticks must fit the budget; worst+set (a whole parameter set arriving
during one tick) is shown for information."""
PROFILED_AXIS = 2
"""The axis whose routines are profiled (the elevation axis: gravity makes its tick the
longest)."""
WARMUP_TICKS = 2
"""Ticks run before the measured ones (the first adopts a set, the axes exchange states)."""


def workload(name: str, rng: np.random.Generator,
             rate_hz: int = DEFAULT_RATE_HZ) -> domain.Sample:
    """worst: every component active and both hills around the end point (worst+command and
    worst+set: the same, with command frames arriving during every measured tick, see
    :func:`cycles`); typical: stiffness, damping, gravity and force, no hill in range; idle:
    the boot parameter set (all zero). Stiffness and damping lie inside what the firmware
    built for ``rate_hz`` accepts (the commands of worst+command must commit)."""
    name = "worst" if name.startswith("worst") else name
    s = domain.draw(rng)
    lim = domain.render_limits(rate_hz)
    p = domain.fit_to(s.params, lim)
    x = np.array(golden.tick(3, s.inp, p, golden.AxisConstants(DEFAULT_RATE_HZ)).x) * 2.0**-29
    if name == "worst":
        p.b, k = _stiffest(lim)
        p.k_diag = (k // 2,) * 3  # a full K: every row at the staircase's top
        p.k_off = (k // 4, -(k // 4), k // 4)
        p.x0 = tuple(domain.q14(v) for v in x + np.array([0.002, -0.002, 0.0015]))
        p = domain.fit_to(p, lim)  # the error clamp this stiffness may pull: none clamped
        p.flags = 7
        for o, off in enumerate(([0.05, 0.03, -0.02], [-0.04, 0.02, 0.03])):
            cs = list(p.obs_c)
            cs[o] = tuple(int(round(v * 2**14)) for v in x + np.array(off))
            p.obs_c = (cs[0], cs[1])
        p.obs_iota = (int(64 / 0.3**2), int(64 / 0.25**2))
    elif name == "typical":
        p.flags = golden.FLAG_GRAVITY
    else:
        s.params = golden.ParamSet()
    return s


def _stiffest(lim: domain.RenderLimits) -> tuple[int, int]:
    """(b, row sum), counts: the lowest damping at which ``lim`` accepts its stiffest K, and
    that row sum."""
    k, b = max((k, -lo) for lo, _hi, k in lim.bands())
    return math.ceil(-b / B_LSB), math.floor(k / K_LSB)


def _one_record_set(enc: Encoder, params: golden.ParamSet, k: int) -> list[can.Message]:
    """Record k of ``params`` and a COMMIT naming it alone (the set the axes hold stays
    ``params``): what the supervisor sends when one record changed."""
    data = bytearray(params.to_bytes())
    data[6 * k] ^= 1
    enc.sent = golden.ParamSet.from_bytes(bytes(data))
    return enc.frames(params)


def _run_workload(fw, wl: str, s: domain.Sample, period_t: int, ticks: int, core: str,
                  clock_hz: int, hb_offset_t: int, cmd_offset_t: int,
                  record: bool = False) -> dict:
    """One run of the three boards on the bus: boot, arm with the workload's set, warm-up
    ticks, then ``ticks`` measured ticks. Per axis: the measured ticks' records, timer edges
    missed in them, the routine profile; with ``record``, ``"waves"``: the measured ticks'
    waveforms (:class:`~impctl.emulator.waves.Waves`)."""
    h = BoardsOnBus(fw, core, period_t=period_t, clock_hz=clock_hz, hb_offset_t=hb_offset_t)
    prof = Profiler(fw.routines, h.boards[PROFILED_AXIS].core)
    h.run_until(period_t // 2)  # boot: init runs, then the CPUs halt
    h.set_params(s.params)
    enc = Encoder()
    if wl.startswith("worst+"):  # the same set, committed once: the frames to come build on it
        h.send(enc.frames(s.params, full=True))
    counts = (s.inp.th, s.inp.ph, s.inp.rho)
    first_edge = h.next_edge + WARMUP_TICKS * period_t
    cmd_t: list[int] = []  # when the command frames of each measured tick are sent
    commit: list[can.Message] = []

    def before_edge(k: int, edge: int) -> None:
        h.set_encoders(tuple((c + 3 * k) & 0xFFFF for c in counts))
        if edge < first_edge:
            return
        j = k - WARMUP_TICKS
        if wl == "worst+command" and j % 2 == 0:  # record j/2 mod 10 now, its COMMIT next tick
            *frames, last = _one_record_set(enc, s.params, j // 2 % 10)
            commit[:] = [last]
        elif wl == "worst+command":
            frames = commit
        elif wl == "worst+set":
            frames = enc.frames(s.params, full=True)
        else:
            return
        h.send(frames, at_t=edge + cmd_offset_t)
        cmd_t.append(edge + cmd_offset_t)

    h.run_ticks(WARMUP_TICKS, before_edge)
    base = {n: b.overruns for n, b in h.boards.items()}
    waves = Waves(h, first_edge, profilers={PROFILED_AXIS: prof}) if record else None
    h.run_ticks(ticks, lambda k, e: before_edge(k + WARMUP_TICKS, e))
    if waves is not None:
        waves.stop()
    hb = dbc.message("HEARTBEAT").frame_id
    cmd_ends = [end for end, sender, m in h.bus.frames
                if sender == 0 and m.arbitration_id != hb and cmd_t and end >= min(cmd_t)]
    out = {}
    for n, b in h.boards.items():
        recs = [t for t in b.ticks if t.edge_t >= first_edge]
        done = [t for t in recs if t.busy_t is not None]
        running = [t for t in b.ticks if t.done_t is None or t.done_t >= first_edge]
        during = [sum(1 for e in cmd_ends if t.start_t <= e <= t.done_t) for t in done]
        out[n] = {"busy": [t.busy_t for t in done],
                  "period_busy": b.period_busy(first_edge),
                  "corrections": _corrections(fw, b, first_edge, period_t),
                  "ends": [t.done_t - t.edge_t for t in done],
                  "all_busy": [t.busy_t for t in b.ticks if t.busy_t is not None],
                  "overruns": b.overruns - base[n],
                  "ticks_overrun": sum(1 for t in running if t.overrun),
                  "faults": sorted({f.kind for f in b.faults}),
                  "ticks_done": len(done),
                  "command_frames": min(during, default=0),
                  "routines": {k: v["max_t"] for k, v in prof.report().items()}
                  if n == PROFILED_AXIS else None,
                  "safe": b.read_ram(h.sym["safe"], 1)[0] if "safe" in h.sym else None,
                  "commits": b.read_ram(h.sym["commits"], 1)[0] if "commits" in h.sym
                  else None}
    out["late_deliveries"] = h.late_deliveries
    if waves is not None:
        from ..reports.timeline import longest_tick

        out["recorded"] = (waves, longest_tick(h.boards, first_edge)[0])
    return out


PERIOD_MARGIN = 0.9
"""The share of the period the busiest period (worst tick with a command, every interrupt of
the local loop included) may take: the rest is the margin a firmware change must keep."""


def _corrections(fw: Build, b, since_t: int, period_t: int) -> list[dict]:
    """The local loop's corrections of the measured periods, by their index in the tick: the
    tick time they are due, and from that match to their DAC write (Board.cmp_writes) min and
    max, T-states."""
    if not fw.local_n:
        return []
    step = 16 * golden.AxisConstants(rate_hz=fw.rate_hz, local_n=fw.local_n).local_step_16t
    due = dict(zip(b.cmp_taken, b.cmp_history, strict=False))  # taken -> its match
    lat: dict[int, list[int]] = {}
    for a, i in b.cmp_writes():
        m = due[a]
        if m >= since_t:
            k = round(((m - since_t) % period_t) / step) % fw.local_n
            lat.setdefault(k, []).append(b.dac_history[i][0] - m)
    return [{"k": k, "due_t": k * step, "latency_t": {"min": min(v), "max": max(v)}}
            for k, v in sorted(lat.items())]


def cycles(rate_hz: int, ticks: int, core: str = "z80", clock_hz: int = hw.CLOCK_HZ,
           seed: int = 0, fw: Build | None = None, recorded: dict | None = None) -> dict:
    """Busy T-states per tick of the three axis boards, run together on the rig's bus model,
    per workload, at the rate the ROM is built for (``cached("axis", rate_hz)``, or ``fw``).

    The three boards run the same ROM on ``emulator.bus.BusModel`` (exact frame timing, each
    frame delivered at its end), as :class:`~impctl.emulator.harness.BoardsOnBus` runs them;
    every board holds the workload's parameter set in use, armed; the encoders start at the
    workload sample's joint counts and move 3 counts per tick. The supervisor (node 0) sends
    HEARTBEAT half a period after every timer edge, as in the rig. Two warm-up ticks, then
    ``ticks`` measured ones. What arrives when:

    - worst, typical, idle: only the other axes' frames and the heartbeats.
    - worst+command: the workload's set is committed once before the warm-up (ten records
      and a COMMIT, while the boards idle); then one command frame arrives during every
      measured tick, sent ``command_at_t`` after its timer edge (half the shortest worst-case
      tick: inside every axis's law): in measured tick 2j record j mod 10 of a one-record set
      (its value unchanged), in tick 2j + 1 the COMMIT naming it. Every COMMIT is accepted
      and the next tick adopts the (same) set.
    - worst+set: the same committed set, then a whole set (ten records and a COMMIT, back
      to back from ``command_at_t``) during every measured tick. Shown for information; not
      part of ``fits``.

    Busy T-states per tick are the boards' tick records: from the start of a tick's work to
    its PORT_TICK_DONE write, halted T-states excluded. When a workload's run at the rate
    overruns (a tick outlasts the period: the firmware then runs ticks back to back and goes
    to its safe set), its ticks are measured again with the boards' timer period stretched
    (``measured_period_t``) until none overruns — same ROM (the default build's partial
    deadline placed in the stretched period, as ``cached(..., deadline_period_t)`` builds it,
    so that a tick is not cut short by the rate's deadline), same traffic per tick — so that
    ``busy_t`` is the true work of one tick even when it exceeds the period; ``overruns``
    (timer edges that found a tick still running or a request unserved) and
    ``ticks_overrun`` always come from the run at the rate. ``fits``: no overrun at the rate
    and every tick within the budget; ``over_by_t``: how far the longest tick exceeds it.
    ``max_rate_hz`` and ``max_rate_hz_with_command`` are the highest rates whose budget holds
    the longest tick without / with the command, ``highest_rate_hz`` the lower of the two
    (from this build's ticks; the ROM for another rate differs in its constants). If a measured
    tick ended on the safe set (``safe_measured`` ≠ 0, ``measured_on_safe_set``), its figures
    are not the workload's full work.

    The command path: command frames are taken a step at a time between ticks, and no step
    starts within ``safety.CMD_STEP_T`` (the longest step's T-states) of the next edge:
    none starts from ``command_deadline_t`` (:func:`step_deadline_t`, the firmware's guard).
    ``tick_end_t`` is the latest end of a worst or worst+command tick after its edge (wall
    time, halts included; measured in the stretched period where the rate overran), and
    ``command_gap_t`` the period left after it (negative where the ticks outlast the period).
    ``command_step_fits``: that tick ends before the guard, so a step can start after it;
    ``highest_rate_hz_with_command_step`` the highest rate whose period holds that tick and
    a step: above it the commands wait for a shorter tick, and a set can take many periods
    or not commit.
    """
    own_build = fw is None
    fw = fw or cached("axis", rate_hz)
    budget = round(clock_hz / fw.rate_hz)
    out = {"clock_hz": clock_hz, "rate_hz": fw.rate_hz, "budget_t": budget, "core": core,
           "ticks": ticks, "workloads": {}}
    cmd_offset = budget // 2
    late = 0
    for wl in WORKLOADS:
        s = workload(wl, np.random.default_rng(seed), fw.rate_hz)
        args = (ticks, core, clock_hz, budget // 2, cmd_offset,
                recorded is not None and wl in REPORTED)
        at_rate = _run_workload(fw, wl, s, budget, *args)
        late += at_rate.pop("late_deliveries")
        rec = at_rate.pop("recorded", None)
        run, period = at_rate, budget
        # a tick that overran, did not complete or ended on the safe set (an overrun in the
        # warm-up puts the axes there, and a safe tick skips most of the law) is measured
        # again in a stretched period
        while any(a["overruns"] or a["ticks_done"] < ticks or a["safe"]
                  for a in run.values() if isinstance(a, dict)):
            longest = max(max(a["all_busy"], default=budget) for a in run.values())
            if period >= 8 * budget and longest < period:
                break  # the ticks fit this period and still do not complete: see "faults"
            period = max(2 * period, -(-longest * 5 // 4 // budget) * budget)
            # the same ROM but for its partial deadline, placed in the stretched period: the
            # law's full work, not a fallback to the safe set at the rate's deadline
            fw_p = cached("axis", fw.rate_hz, period, fw.local_n) if own_build else fw
            run = _run_workload(fw_p, wl, s, period, *args)
            late += run.pop("late_deliveries")
            rec = run.pop("recorded", None)
        if rec is not None:
            recorded[wl] = rec
        axes = []
        for n in AXES:
            a, r = run[n], at_rate[n]
            worst = max(a["busy"], default=0)
            fits = r["overruns"] == 0 and r["ticks_overrun"] == 0 and not r["safe"] \
                and worst <= budget
            entry = {"axis": n, "busy_t": busy_summary(a["busy"]),
                     "period_busy_t": busy_summary(a["period_busy"]),
                     "corrections": a["corrections"],
                     "tick_end_t": max(a["ends"], default=0),
                     "utilization": worst / budget,
                     "fits": fits, "over_by_t": max(0, worst - budget),
                     "overruns": r["overruns"], "ticks_overrun": r["ticks_overrun"],
                     "measured_period_t": period, "ticks_measured": len(a["busy"]),
                     # board faults in either run (a watchdog bite is expected at the rate)
                     "faults": sorted(set(a["faults"]) | set(r["faults"]) - {"watchdog"})}
            if a["routines"] is not None:
                entry["routines"] = a["routines"]
            if r["safe"] is not None:
                entry["safe_at_rate"] = r["safe"]
                entry["safe_measured"] = a["safe"]
            if wl.startswith("worst+"):
                entry["command_frames_in_tick"] = a["command_frames"]
                if a["commits"] is not None:
                    entry["commits"] = a["commits"]
            axes.append(entry)
        out["workloads"][wl] = axes
        if wl == "worst":
            cmd_offset = min(a["busy_t"]["min"] for a in axes) // 2
            out["command_at_t"] = cmd_offset
    w = out["workloads"]
    out["axes"] = w["worst"]
    worst_busy = max(a["busy_t"]["max"] for wl in REPORTED if wl != "worst+command"
                     for a in w[wl])
    with_cmd = max(a["busy_t"]["max"] for a in w["worst+command"])
    out["worst_busy_t"] = worst_busy
    # the whole period's work (the tick, every interrupt of the local loop, command steps):
    # what must stay within PERIOD_MARGIN of the period
    per = {wl: max(a["period_busy_t"]["max"] for a in w[wl]) for wl in ("worst", "worst+command")}
    out["period_busy_t"] = per
    out["period_utilization"] = {wl: v / budget for wl, v in per.items()}
    out["within_margin"] = all(v <= PERIOD_MARGIN * budget for v in per.values())
    out["local_n"] = fw.local_n
    out["max_rate_hz"] = math.floor(clock_hz / worst_busy) if worst_busy else None
    out["worst_with_command_busy_t"] = with_cmd
    out["max_rate_hz_with_command"] = math.floor(clock_hz / with_cmd) if with_cmd else None
    out["worst_with_set_busy_t"] = max(a["busy_t"]["max"] for a in w["worst+set"])
    longest = max(worst_busy, with_cmd)
    out["fits"] = all(a["fits"] for wl in REPORTED for a in w[wl])
    out["over_by_t"] = max(0, longest - budget)
    out["over_by_pct"] = 100 * out["over_by_t"] / budget
    out["highest_rate_hz"] = math.floor(clock_hz / longest) if longest else None
    # the command path: steps run between ticks, none starting within CMD_STEP_T of the
    # next edge
    end = max(a["tick_end_t"] for wl in ("worst", "worst+command") for a in w[wl])
    out["tick_end_t"] = end
    out["command_gap_t"] = budget - end
    out["command_step_t"] = CMD_STEP_T
    out["command_deadline_t"] = step_deadline_t(budget, fw)
    out["command_step_fits"] = end < out["command_deadline_t"]
    # the shortest period (in the firmware's 16-T units) whose deadline the tick ends before
    shortest = 16 * ((end + 16 * _guard_16t(fw)) // 16 + 1)
    out["highest_rate_hz_with_command_step"] = math.floor(clock_hz / shortest)
    out["faults"] = sorted({k for wl in WORKLOADS for a in w[wl] for k in a["faults"]})
    out["measured_on_safe_set"] = any(a.get("safe_measured") for wl in REPORTED for a in w[wl])
    out["routines_axis"] = PROFILED_AXIS
    out["late_deliveries"] = late
    return out


def _guard_16t(fw: Build | None = None) -> int:
    """The main loop's command-step guard in PORT_TICK_TIME's 16-T units: how long before the
    next edge no step starts, axis.asm's TICK_16T - CMD_DEADLINE, read from the build (the
    project's, for a ROM that defines neither)."""
    sym = fw.image.symbols if fw is not None else {}
    if "CMD_DEADLINE" not in sym or "TICK_16T" not in sym:
        sym = cached("axis", DEFAULT_RATE_HZ).image.symbols
    return sym["TICK_16T"] - sym["CMD_DEADLINE"]


def step_deadline_t(budget_t: int, fw: Build | None = None) -> int:
    """The tick time (T-states after the edge) from which the main loop starts no command
    step: axis.asm's CMD_DEADLINE for a period of ``budget_t``, in T-states. The main loop
    reads the time a few T-states after a tick's end (PORT_TICK_DONE)."""
    return 16 * (budget_t // 16 - _guard_16t(fw))


def format_cycles(r: dict) -> str:
    budget = r["budget_t"]
    lines = [f"T-states per control tick: {r['clock_hz'] / 1e6:g} MHz, {r['rate_hz']} Hz, "
             f"budget {budget} T, core {r['core']}; three boards on the bus, "
             f"{r['ticks']} ticks per workload",
             "  workload       axis     min  median     p99     max   util  overruns  fits"]
    for wl, axes in r["workloads"].items():
        for a in axes:
            b = a["busy_t"]
            fit = "yes" if a["fits"] else f"no, +{a['over_by_t']} T"
            lines.append(f"  {wl:<13} {a['axis']:5d} {b['min']:7d} {b['median']:7d} "
                         f"{b['p99']:7d} {b['max']:7d} {100 * a['utilization']:5.1f}% "
                         f"{a['overruns']:9d}  {fit}")
    stretched = sorted({(wl, a["measured_period_t"]) for wl, axes in r["workloads"].items()
                        for a in axes if a["measured_period_t"] != budget})
    if stretched:
        lines.append("  (ticks that overran at this rate were measured with the timer period "
                     "stretched: " + ", ".join(f"{wl} {p} T" for wl, p in stretched)
                     + "; overruns are those at the rate)")
    lines.append(f"  worst case {r['worst_busy_t']} T -> highest rate with no overrun: "
                 f"{r['max_rate_hz']} Hz")
    lines.append(f"  worst case while a command record or COMMIT arrives "
                 f"{r['worst_with_command_busy_t']} T -> {r['max_rate_hz_with_command']} Hz")
    lines.append(f"  worst case while a whole parameter set arrives {r['worst_with_set_busy_t']}"
                 f" T (information)")
    if r["fits"]:
        lines.append(f"  fits: every tick within {budget} T "
                     f"({100 * max(r['worst_busy_t'], r['worst_with_command_busy_t']) / budget:.1f}"
                     f" % of the budget at most)")
    else:
        lines.append(f"  does not fit: the longest tick exceeds the {budget} T budget by "
                     f"{r['over_by_t']} T ({r['over_by_pct']:.1f} %); highest rate that fits: "
                     f"{r['highest_rate_hz']} Hz")
    per, util = r["period_busy_t"], r["period_utilization"]
    lines.append(f"  the busiest period (the tick, every interrupt, command steps): worst "
                 f"{per['worst']} T ({100 * util['worst']:.1f} %), with a command "
                 f"{per['worst+command']} T ({100 * util['worst+command']:.1f} %): "
                 + ("within" if r["within_margin"] else "beyond")
                 + f" {100 * PERIOD_MARGIN:.0f} % of the period")
    if r["local_n"]:
        lines.append(f"  local loop: {r['local_n']} corrections a tick; from each sample to its "
                     f"DAC write (axis: min..max T)")
        for a in r["workloads"]["worst+command"]:
            lines.append(f"    axis {a['axis']}: " + ", ".join(
                f"k{c['k']} at {c['due_t']} T: {c['latency_t']['min']}..{c['latency_t']['max']}"
                for c in a["corrections"]))
    if "command_gap_t" in r:
        if r["command_step_fits"]:
            verdict = "one starts after the longest tick"
        elif r["command_gap_t"] > 0:
            verdict = "after the longest tick none starts, and commands wait for a shorter one"
        else:
            verdict = "the ticks outlast the period: no room for one"
        lines.append(f"  command steps between ticks: the longest tick ends {r['tick_end_t']} T "
                     f"after its edge, leaving {max(0, r['command_gap_t'])} T; a step (at most "
                     f"{r['command_step_t']} T) starts only before {r['command_deadline_t']} T: "
                     f"{verdict} (both fit up to {r['highest_rate_hz_with_command_step']} Hz)")
    for wl, axes in r["workloads"].items():
        for a in axes:
            if a.get("faults") or a.get("ticks_measured", r["ticks"]) < r["ticks"]:
                lines.append(f"  note: {wl} axis {a['axis']}: {a.get('ticks_measured')} of "
                             f"{r['ticks']} ticks completed; board faults: "
                             f"{', '.join(a.get('faults', [])) or 'none'}")
    if r.get("measured_on_safe_set"):
        lines.append("  note: some measured ticks ended on the safe set (safe_measured ≠ 0: e.g. a "
                     "deadline of this build passed), so they are not the workload's full work")
    n = r["routines_axis"]
    lines.append(f"  routine (worst workload, axis {n})      max T per call")
    routines = r["workloads"]["worst"][n - 1].get("routines", {})
    for name, t in sorted(routines.items(), key=lambda kv: -kv[1]):
        lines.append(f"    {name:<34}{t:8d}")
    return "\n".join(lines)


def format_accuracy(r: dict) -> str:
    hills = "" if r.get("hill_gain_max_n_per_m") is None else \
        f", hills' gains up to {r['hill_gain_max_n_per_m']:g} N/m"
    lines = [f"accuracy: {r['samples']} whole-tick samples (seed {r['seed']}), stiffest K "
             f"{r['k_max_n_per_m']:g} N/m{hills}: {r['mismatches_vs_golden']} mismatches vs "
             f"golden",
             "  axis  max LSB  p99 LSB  mean LSB   max error      bound LSB  "
             "worst / own bound"]
    for a in r["axes"]:
        lines.append(f"  {a['axis']:4d} {a['max_err_lsb']:8.3f} {a['p99_err_lsb']:8.3f} "
                     f"{a['mean_err_lsb']:9.3f}   {a['max_err_nm']:.4f} {a['unit']:<4s}  "
                     f"{a['bound_lsb']:9.1f}  {a['max_ratio_to_sample_bound']:17.3f}")
    if "corrections" in r:
        lines.append(f"  the local loop's corrections ({r['local_n']} a tick; one per sample "
                     f"and axis), against the float two-rate law:")
        for a in r["corrections"]:
            lines.append(f"  {a['axis']:4d} {a['max_err_lsb']:8.3f} {a['p99_err_lsb']:8.3f} "
                         f"{a['mean_err_lsb']:9.3f}   {a['max_err_nm']:.4f} {a['unit']}")
        m = r["valley_mask"]
        lines.append(f"  the valley's clamp mask: {m['near_edge']} samples had a component "
                     f"within {m['band_m'] * 1e6:.0f} µm of the clamp's edge (X's error "
                     f"bound), {m['firmware_decided']} of them decided otherwise by the "
                     f"firmware: the float law takes its decision there (with its own, max "
                     + " / ".join(f"{a['max_err_lsb_float_mask']:.1f}" for a in r["corrections"])
                     + f" LSB); {m['beyond_band']} disagree beyond it")
    return "\n".join(lines)


def tick_profile(recorded: dict, report: dict) -> dict:
    """Where the worst tick goes: for the period of the longest tick of the worst workload
    (``cycles(recorded=…)``), per axis the T-states its CPU was awake in it (the tick and the
    main loop's return to HALT after its tick-done), when the tick was done, and the own T per
    routine (callees excluded, the largest first), as ``impctl cycles --profile`` prints them."""
    from ..reports import timeline as tl

    waves, edge = recorded["worst"]
    view = tl.tick_view(waves, edge, "worst")
    axes = {}
    for node in sorted(view.spans):
        own = tl.own_time(view, node)
        axes[str(node)] = {"awake_t": sum(own.values()), "done_t": view.done[node],
                           "routines": own}
    return {"workload": "worst", "edge_t": edge, "axes": axes}


def format_profile(p: dict, top: int = 16) -> str:
    """The profile's routines side by side, one column per axis."""
    axes = p["axes"]
    lines = [f"  where the longest {p['workload']} tick goes: own T per routine, callees "
             "excluded (impctl cycles --profile)"]
    cols = [list(a["routines"].items())[:top] for a in axes.values()]
    lines.append("  " + "".join(f"  axis {n} (awake {a['awake_t']} T)".ljust(32)
                                for n, a in axes.items()))
    for i in range(max(len(c) for c in cols)):
        lines.append("  " + "".join((f"  {c[i][0]:<18} {c[i][1]:6d}" if i < len(c) else "")
                                    .ljust(32) for c in cols))
    return "\n".join(lines)


def write_recorded(recorded: dict, report: dict, timeline: str | None = None,
                   vcd: str | None = None) -> list[str]:
    """What ``cycles(recorded=…)`` kept: the timeline of the worst tick and of the worst tick
    with a command arriving (one picture), and each workload's measured ticks as VCD (worst
    at ``vcd``, the others beside it as ``<stem>-command.vcd``, ``-typical``, ``-idle``; each
    with its ``.full.vcd`` beside it: ``Waves.write_vcd``)."""
    from pathlib import Path

    from ..reports import timeline as tl

    files = []
    if timeline:
        views = []
        for wl in TIMELINES:
            if wl in recorded:
                waves, edge = recorded[wl]
                what = {"worst": "the worst tick",
                        "worst+command": "the worst tick with a command frame arriving"}[wl]
                views.append(tl.tick_view(waves, edge, f"impctl cycles --rate "
                                          f"{report['rate_hz']}: {what} ({wl})"))
        files.append(str(tl.plot(views, Path(timeline), report["clock_hz"])))
    if vcd:
        path = Path(vcd)
        for wl in REPORTED:
            if wl in recorded:
                tag = wl.removeprefix("worst").removeprefix("+")
                target = path.with_name(f"{path.stem}-{tag}{path.suffix}") if tag else path
                files += [str(f) for f in recorded[wl][0].write_vcd(target)]
    return files
