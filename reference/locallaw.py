"""The two-rate law: the full law once a tick, and a fast local loop on every axis between.

A design for the 2 MHz axes (issue 25): the **full law** (every component, the projection,
gravity) is formed from the tick's encoder sample and its torque takes effect ``latency`` of
the period later, as a board's DAC write does; with it, the tick leaves a **local model** of
itself — its torque, the state it was formed from and the law's own local derivative on each
joint. Between full-law ticks each axis re-samples **its own** encoder at the fractions
``at`` of the period and, ``write`` of the period after each sample, writes the last
full-law torque (as its write limited it; or, ``base="law"``, before the limits) corrected
by that model:

    τᵢ = τ_full,ᵢ − κᵢ·(qᵢ − q_base,ᵢ) − βᵢ·(q̇ᵢ − q̇_base,ᵢ)

with the coefficients from the law's state at the base sample (:func:`local_coefficients`;
jᵢ the Jacobian's column i, leverᵢ = |jᵢ|, ĵᵢ = jᵢ/leverᵢ; the columns are orthogonal):

- the valley: κᵢ += leverᵢ²·ĵᵢᵀ K M ĵᵢ, M masking the components of X0 − X that are clamped
  (a clamped component is flat: its force does not change with X);
- each obstacle hill: κᵢ −= leverᵢ²·ĵᵢᵀ (∂F_hill/∂X) ĵᵢ (negative near a hill's centre);
- the damping: βᵢ = leverᵢ²·ĵᵢᵀ B ĵᵢ (leverᵢ²·b for the isotropic b the boards take).

The full law's other local terms (those through the arm's geometry, ∂J/∂q and ∂g/∂q) are left
out: the local loop renders the diagonal above. q̇ᵢ is the encoder difference since the
previous local sample over that window (the first sample of a tick: since the previous
tick's last), and q̇_base,ᵢ the full law's own estimate (its encoder difference over its tick):
in counts, Δqᵢ − Δq_full,ᵢ·window/period, a fixed window per sample, so the Z-80 needs no
divide. The encoder (``encoder_lsb``) quantises every sample to counts; the window's Δq
saturates at ``window_bits`` (±127 counts with 8) and the offset qᵢ − q_base,ᵢ at
``offset_bits``. Every write, the full law's and each correction's, is limited by itself:
the actuators' torque limits and, as an option, ``rate_limit`` per write.

The interrupt that samples and writes a correction is atomic to the main line: a full-law
write that would fall between a correction's sample and its write comes right after that
write. Run it on the float plant with :func:`run_local`; with no corrections (``at=()``) and
an ideal encoder it is the plain law of ``closedloop.run_float(..., differenced_rates=True,
latency=...)``, tick by tick.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from . import spherical
from .closedloop import CommandSchedule, Trajectory
from .command import ImpedanceCommand
from .impedance import Stiffness, saturate_torque
from .params import DEFAULT_ARM, ArmParams
from .plant import Plant, joints_for
from .scenarios import Scenario

Array = np.ndarray

TERMS = ("stiffness", "damping", "hill")
"""The local model's terms: the valley's stiffness, the damping, the hills' gradients."""
WINDOW_BITS = (8, 16)
VELOCITIES = ("window", "tick")
BASES = ("written", "law")


@dataclass(frozen=True)
class LocalDesign:
    """When the local loop samples and writes, and what it models.

    ``at``: the fractions of the period (ascending, in [0, 1)) at which each correction
    samples its encoder; ``write``: the fraction of the period from a sample to its write;
    ``window_bits`` / ``offset_bits``: the width (8 or 16) the window's encoder difference
    and the offset from the base saturate at, in encoder counts; ``velocity``: ``window``
    (the difference since the previous sample over its fixed window, the module's
    docstring) or ``tick`` (issue 25's experiment: since the tick's own sample over the
    part of the period gone, the tick's own difference at a sample at 0); ``base``: the
    torque a correction corrects, ``written`` (the full law's as its write limited it) or
    ``law`` (before the limits: while the law saturates, so do its corrections); ``terms``: which of
    :data:`TERMS` the correction carries; ``rate_limit``: the largest change of torque per
    write (N·m, N·m, N; None: none); ``encoder_lsb``: the encoders' counts (rad, rad, m;
    None: an ideal encoder, no quantisation and no saturation)."""

    at: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75)
    write: float = 0.05
    window_bits: int = 16
    offset_bits: int = 16
    velocity: str = "window"
    base: str = "written"
    terms: tuple[str, ...] = TERMS
    rate_limit: tuple[float, float, float] | None = None
    encoder_lsb: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        at = tuple(float(a) for a in self.at)
        if any(not 0.0 <= a < 1.0 for a in at) or any(b <= a for a, b in itertools.pairwise(at)):
            raise ValueError(f"LocalDesign: at must ascend within [0, 1), got {at}")
        if not 0.0 <= self.write <= 1.0:
            raise ValueError(f"LocalDesign: write is a fraction of the period, got {self.write}")
        for name in ("window_bits", "offset_bits"):
            if getattr(self, name) not in WINDOW_BITS:
                raise ValueError(f"LocalDesign: {name} is 8 or 16, got {getattr(self, name)}")
        if self.velocity not in VELOCITIES:
            raise ValueError(f"LocalDesign: velocity is window or tick, got {self.velocity!r}")
        if self.base not in BASES:
            raise ValueError(f"LocalDesign: base is written or law, got {self.base!r}")
        unknown = sorted(set(self.terms) - set(TERMS))
        if unknown:
            raise ValueError(f"LocalDesign: unknown terms {unknown}: choose from {TERMS}")
        if self.rate_limit is not None and min(self.rate_limit) <= 0:
            raise ValueError(f"LocalDesign: rate_limit is > 0 per write, got {self.rate_limit}")
        object.__setattr__(self, "at", at)
        object.__setattr__(self, "terms", tuple(t for t in TERMS if t in self.terms))

    @classmethod
    def every(cls, n: int, **kw) -> LocalDesign:
        """``n`` corrections per tick, at the fractions k/n of the period."""
        return cls(at=tuple(k / n for k in range(n)), **kw)

    def windows(self) -> tuple[float, ...]:
        """Each sample's velocity window, as a fraction of the period: since the previous
        sample (the first sample's since the previous tick's last)."""
        return tuple((a - self.at[j - 1]) % 1.0 or 1.0 for j, a in enumerate(self.at))

    def label(self) -> str:
        """The design in words, for reports and plots."""
        if not self.at:
            return "no local corrections (encoder-quantised law, sampled within the tick)"
        at = ",".join(f"{a:g}" for a in self.at)
        terms = "+".join(self.terms) or "no terms"
        text = (f"{len(self.at)} local corrections at {at}, written +{self.write:g}; "
                f"{terms}; window {self.window_bits}-bit, offset {self.offset_bits}-bit")
        if self.velocity != "window":
            text += "; velocity since the tick's sample"
        if self.base != "written":
            text += "; base before the limits"
        if self.rate_limit is not None:
            text += "; rate limit " + ",".join(f"{v:g}" for v in self.rate_limit) + " per write"
        return text


@dataclass(frozen=True)
class LocalModel:
    """What a full-law tick leaves the local loop: its torque before the write's limits
    (each write, its own and every correction's, is limited by itself), the state it was
    formed from (q, and q̇ its encoder difference over the tick) and the coefficients κ
    (N·m/rad, N/m on the extension) and β (N·m·s/rad, N·s/m)."""

    tau: Array
    q: Array
    qd: Array
    stiffness: Array
    damping: Array


def local_coefficients(command: ImpedanceCommand, q: Array, arm: ArmParams = DEFAULT_ARM,
                       terms: tuple[str, ...] = TERMS,
                       mask: Array | None = None) -> tuple[Array, Array]:
    """κ and β of the module's docstring at joint state ``q``: jᵢᵀ(−∂F/∂X)jᵢ over the valley
    (its clamp masked) and the hills, and jᵢᵀ B jᵢ, for the ``terms`` asked. ``mask``: the
    valley's M (1 inside the clamp, 0 clamped) to use instead of deciding it at X(q) (a
    comparison with the fixed-point law where the decision is within its error of X)."""
    jac = spherical.jacobian(q, arm)
    x = spherical.forward(q, arm)
    grad = np.zeros((3, 3))
    if "stiffness" in terms:
        grad += Stiffness(np.asarray(command.k, float), np.asarray(command.x0, float),
                          command.error_limit).gradient(x, mask)
    if "hill" in terms:
        for hill in command.obstacles:
            grad += hill.gradient(x)
    kappa = -np.einsum("ai,ab,bi->i", jac, grad, jac)
    beta = np.einsum("ai,ab,bi->i", jac, np.asarray(command.b, float), jac) \
        if "damping" in terms else np.zeros(3)
    return kappa, beta


def correction(model: LocalModel, q: Array, qd: Array) -> Array:
    """τ_full − κ·(q − q_base) − β·(q̇ − q̇_base), before the write's limits."""
    return model.tau - model.stiffness * (q - model.q) - model.damping * (qd - model.qd)


@dataclass
class LocalLaw:
    """The two-rate controller (a new one per run): :meth:`full_tick` once a tick,
    :meth:`take` at the full law's write, :meth:`sample` at each correction's sample, and
    :meth:`limit` on every write. ``stats``: the largest window difference and offset seen
    (counts, per axis) and how many samples saturated."""

    design: LocalDesign = field(default_factory=LocalDesign)
    arm: ArmParams = DEFAULT_ARM
    model: LocalModel | None = field(default=None, init=False)
    tau: Array = field(default_factory=lambda: np.zeros(3), init=False)
    stats: dict = field(default_factory=dict, init=False)
    _q_full: Array | None = field(default=None, init=False, repr=False)
    _qd_full: Array = field(default_factory=lambda: np.zeros(3), init=False, repr=False)
    _q_sample: Array | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self.stats = {"window_max": [0, 0, 0], "window_saturated": 0,
                      "offset_max": [0, 0, 0], "offset_saturated": 0, "corrections": 0}

    def encoder(self, q: Array) -> Array:
        """The joint state as the encoders give it (their counts, in rad and m)."""
        lsb = self.design.encoder_lsb
        return np.array(q, float) if lsb is None else np.round(q / np.asarray(lsb)) * lsb

    def _saturate(self, dq: Array, bits: int, what: str) -> Array:
        """``dq`` (rad, m) saturated at ±(2^(bits−1) − 1) counts; its extremes in ``stats``."""
        lsb = self.design.encoder_lsb
        if lsb is None:
            return dq
        counts = np.rint(dq / np.asarray(lsb)).astype(int)
        top = 2 ** (bits - 1) - 1
        self.stats[f"{what}_max"] = [max(int(a), int(b)) for a, b in
                                     zip(self.stats[f"{what}_max"], np.abs(counts), strict=True)]
        self.stats[f"{what}_saturated"] += int(np.any(np.abs(counts) > top))
        return np.clip(counts, -top, top) * np.asarray(lsb)

    def full_tick(self, command: ImpedanceCommand, q: Array, dt: float) -> LocalModel:
        """The full law from the tick's encoder sample of ``q`` (its velocity the encoder
        difference over the tick of ``dt`` s, zero at the first), and its local model."""
        qe = self.encoder(q)
        qd = np.zeros(3) if self._q_full is None else (qe - self._q_full) / dt
        self._q_full, self._qd_full = qe, qd
        tau = command.impedance(self.arm).torque(qe, qd)  # limited when written
        kappa, beta = local_coefficients(command, qe, self.arm, self.design.terms)
        return LocalModel(tau, qe, qd, kappa, beta)

    def take(self, model: LocalModel) -> Array:
        """The full law's write: ``model`` becomes the base (its torque the one written,
        with ``base="written"``); the torque written."""
        written = self.limit(model.tau)
        self.model = replace(model, tau=written.copy()) if self.design.base == "written" \
            else model
        return written

    def sample(self, j: int, q: Array, dt: float) -> Array | None:
        """Correction ``j``'s sample of ``q``: the torque it will write (None before the
        first full-law write: nothing to correct yet)."""
        qe = self.encoder(q)
        first = self._q_sample is None
        dq = np.zeros(3) if first else qe - self._q_sample
        self._q_sample = qe
        dq = self._saturate(dq, self.design.window_bits, "window")
        if self.model is None:
            return None
        self.stats["corrections"] += 1
        offset = self._saturate(qe - self.model.q, self.design.offset_bits, "offset")
        if self.design.velocity == "tick":
            a = self.design.at[j]
            qd = self._qd_full if a == 0.0 else (qe - self._q_full) / (a * dt)
        else:
            qd = self.model.qd if first else dq / (self.design.windows()[j] * dt)
        return correction(self.model, self.model.q + offset, qd)

    def limit(self, tau: Array) -> Array:
        """One write: the rate limit against the last write, then the torque limits; the
        torque written (and now acting)."""
        if self.design.rate_limit is not None:
            step = np.asarray(self.design.rate_limit, float)
            tau = np.clip(tau, self.tau - step, self.tau + step)
        self.tau = saturate_torque(tau, self.arm)
        return self.tau


_WRITE, _FULL, _RECORD, _SAMPLE = range(4)
"""Events at the same instant: a correction's write, then the full law's, then the record
(the torque acting from that instant on), then a sample."""


def _full_write_at(latency: float, design: LocalDesign) -> float:
    """The full law's write: ``latency``, or right after the write of a correction whose
    interrupt (sample to write, this tick's or one carried from the last) spans it."""
    spans = [(a + off, a + off + design.write) for a in design.at for off in (-1.0, 0.0)]
    at = latency
    moved = True
    while moved:
        moved = False
        for start, end in spans:
            if start < at < end:
                at, moved = end, True
    return at


def run_local(scenario: Scenario, law: LocalLaw, rate_hz: float, latency: float = 0.0,
              duration_s: float | None = None, step_s: float = 0.5e-3,
              records_per_tick: int = 1,
              commands: Sequence[ImpedanceCommand | None] | None = None) -> Trajectory:
    """Run the two-rate ``law`` on the float plant for ``scenario``: the full law every
    1/``rate_hz`` s, its torque written ``latency`` of the period after its sample, the
    corrections as ``law.design`` times them (a write past the period's end lands in the next
    tick). ``records_per_tick`` rows of the trajectory per tick, at the fractions m/M (1: at
    each tick's start, as ``run_float``; more: a ringing between ticks is seen). ``commands``
    as ``run_float``'s. ``law.stats`` holds what the windows saw."""
    arm, design = law.arm, law.design
    duration = scenario.duration_s if duration_s is None else duration_s
    plant = Plant(arm=arm, wall=scenario.wall, step_s=step_s, q=joints_for(scenario.start, arm))
    dt = 1.0 / rate_hz
    schedule = CommandSchedule(scenario, rate_hz, commands)
    full_at = _full_write_at(latency, design)
    traj = Trajectory()
    carried: list[tuple[float, int, object]] = []
    for k in range(round(duration * rate_hz)):
        command, _ = schedule.at(k)
        model = law.full_tick(command, plant.q, dt)
        events = [*carried, (full_at, _FULL, model)]
        events += [(m / records_per_tick, _RECORD, None) for m in range(records_per_tick)]
        events += [(a, _SAMPLE, j) for j, a in enumerate(design.at)]
        carried, done = [], 0.0
        while events:
            events.sort(key=lambda e: (e[0], e[1]))
            at, kind, payload = events.pop(0)
            if at >= 1.0:
                carried.append((at - 1.0, kind, payload))
                continue
            if at > done:
                plant.advance(law.tau, (at - done) * dt)
                done = at
            if kind == _FULL:
                law.take(payload)
            elif kind == _WRITE:
                law.limit(payload)
            elif kind == _RECORD:
                t = (k + at) * dt
                inv = scenario.invader.position(t) if scenario.invader is not None else None
                traj.record(t, plant, law.tau.copy(), inv, arm)
            else:
                tau = law.sample(payload, plant.q, dt)
                if tau is not None:
                    events.append((at + design.write, _WRITE, tau))
        if done < 1.0:
            plant.advance(law.tau, (1.0 - done) * dt)
    return traj
