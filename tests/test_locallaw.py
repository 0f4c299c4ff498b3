"""The two-rate law (reference.locallaw): with no corrections it is the plain law; a correction
is the local model's formula with the law's own derivative (the clamp masked, the hills'
gradient); zwidth measures a design and names it; the CLI refuses bad flags by name."""

from __future__ import annotations

import json

import numpy as np
import pytest
from impctl.host.campaigns import zwidth
from impctl.host.cli import main
from impctl.reference import closedloop, spherical
from impctl.reference.command import ImpedanceCommand, isotropic
from impctl.reference.impedance import Obstacle
from impctl.reference.locallaw import (
    LocalDesign,
    LocalLaw,
    LocalModel,
    _full_write_at,
    local_coefficients,
    run_local,
)
from impctl.reference.scenarios import figure3

Q = np.array([0.3, 0.4, 0.8])


@pytest.mark.parametrize("latency", [0.0, 0.67])
def test_no_corrections_is_the_plain_law(latency: float) -> None:
    """No corrections and an ideal encoder: the torques and the states of the plain law with
    encoder differences, tick by tick, on figure3 (the hill, the clamped spring, gravity)."""
    sc = figure3(0)
    plain = closedloop.run_float(sc, rate_hz=50, duration_s=0.5, differenced_rates=True,
                                 latency=latency)
    two = run_local(sc, LocalLaw(LocalDesign(at=())), 50, latency, duration_s=0.5)
    assert len(two.t) == len(plain.t) == 25
    assert np.allclose(np.array(two.tau), np.array(plain.tau), rtol=1e-9, atol=1e-9)
    assert np.allclose(np.array(two.x), np.array(plain.x), rtol=0, atol=1e-12)


def _command() -> ImpedanceCommand:
    k = np.array([[3000.0, 400.0, -200.0], [400.0, 1000.0, 300.0], [-200.0, 300.0, 2000.0]])
    x = spherical.forward(Q)
    hill = Obstacle(x + np.array([0.03, -0.02, 0.04]), 0.15, 30.0)
    return ImpedanceCommand(x0=x + np.array([0.01, -0.02, 0.015]), k=k, b=isotropic(40.0),
                            error_limit=0.05, obstacles=(hill,))


def test_coefficients_are_the_laws_own_derivative() -> None:
    """κᵢ = −jᵢᵀ(∂F/∂X)jᵢ over the valley and the hill (the end-point force's derivative along
    the own column, by finite differences) and βᵢ = jᵢᵀBjᵢ = leverᵢ²·b; a hill near its centre
    lowers κ; the terms asked for are the terms given."""
    cmd = _command()
    kappa, beta = local_coefficients(cmd, Q)
    jac = spherical.jacobian(Q)
    x = spherical.forward(Q)
    no_damp = ImpedanceCommand(x0=cmd.x0, k=cmd.k, b=np.zeros((3, 3)),
                               error_limit=cmd.error_limit, obstacles=cmd.obstacles)
    comps = [c for c in no_damp.impedance().components if hasattr(c, "force")]
    force = lambda y: sum(c.force(y, np.zeros(3)) for c in comps)  # noqa: E731
    h = 1e-6
    for i in range(3):
        j = jac[:, i]
        slope = (force(x + h * j) - force(x - h * j)) / (2 * h)
        assert kappa[i] == pytest.approx(-j @ slope, rel=1e-6)
        assert beta[i] == pytest.approx(40.0 * j @ j, rel=1e-12)
    valley, _ = local_coefficients(cmd, Q, terms=("stiffness",))
    assert np.all(valley > kappa)  # the hill's gradient is a negative stiffness near it
    assert np.allclose(valley, np.einsum("ai,ab,bi->i", jac, cmd.k, jac))
    assert not np.any(local_coefficients(cmd, Q, terms=("hill",))[1])


def test_a_clamped_component_has_no_stiffness() -> None:
    """With the error's x component beyond the clamp, κᵢ = Σ over y and z of K_bb·J_bi² (a
    diagonal K): the clamped component's stiffness is gone from every axis."""
    x = spherical.forward(Q)
    k = np.diag([5000.0, 1000.0, 2000.0])
    cmd = ImpedanceCommand(x0=x + np.array([0.2, 0.01, -0.01]), k=k, b=isotropic(0.0),
                           error_limit=0.1)
    kappa, _ = local_coefficients(cmd, Q)
    jac = spherical.jacobian(Q)
    assert np.allclose(kappa, 1000.0 * jac[1] ** 2 + 2000.0 * jac[2] ** 2)
    free = ImpedanceCommand(x0=x + np.array([0.05, 0.01, -0.01]), k=k, b=isotropic(0.0),
                            error_limit=0.1)
    assert np.allclose(local_coefficients(free, Q)[0], np.einsum("ai,aa,ai->i", jac, k, jac))


def test_a_correction_is_the_formula() -> None:
    """A hand-made base and two samples: the second writes τ_full − κ(q − q_base) −
    β(Δq/window − q̇_base), its window since the first sample (0.5 of the period); the 8-bit
    window saturates a 200-count difference at 127 counts, and the rate limit bounds the
    write."""
    dt = 0.02
    lsb = zwidth.ENCODER_LSB
    model = LocalModel(tau=np.array([1.0, -2.0, 3.0]), q=Q.copy(), qd=np.array([0.1, 0, -0.2]),
                       stiffness=np.array([500.0, 800.0, 3000.0]),
                       damping=np.array([5.0, 8.0, 40.0]))
    law = LocalLaw(LocalDesign(at=(0.0, 0.5)))
    law.take(model)
    q1, q2 = Q + np.array([0.001, -0.002, 0.003]), Q + np.array([0.003, -0.001, 0.002])
    assert law.sample(0, q1, dt) is not None
    want = model.tau - model.stiffness * (q2 - Q) - model.damping * (
        (q2 - q1) / (0.5 * dt) - model.qd)
    assert np.allclose(law.sample(1, q2, dt), want, rtol=1e-12)
    law = LocalLaw(LocalDesign(at=(0.0, 0.5), window_bits=8, encoder_lsb=lsb,
                               rate_limit=(0.5, 0.5, 0.5), base="law"))
    assert np.allclose(law.take(model), [0.5, -0.5, 0.5])  # from zero, 0.5 a write at most
    law.sample(0, Q, dt)
    fast = Q + np.array([200, 10, 0]) * lsb
    tau = law.sample(1, fast, dt)
    seen = np.array([127, 10, 0]) * lsb / (0.5 * dt)
    assert np.allclose(tau, model.tau - model.stiffness * (fast - Q)
                       - model.damping * (seen - model.qd), rtol=1e-9)
    assert law.stats["window_saturated"] == 1 and law.stats["window_max"][0] == 200
    assert np.allclose(law.limit(tau), [0.0, -1.0, 0.0])
    for base, want in (("written", 40.0), ("law", 100.0)):  # axis 1's limit is 40 N·m
        law = LocalLaw(LocalDesign(at=(0.0,), base=base))
        law.take(LocalModel(np.array([100.0, 0, 0]), Q, np.zeros(3), np.ones(3), np.zeros(3)))
        assert law.sample(0, Q + np.array([0.5, 0, 0]), dt)[0] == pytest.approx(want - 0.5)


def test_the_boards_timing() -> None:
    """The full law's write comes after a correction whose interrupt spans it; a run
    records the trajectory within the tick when asked; a write past the period lands in the
    next tick."""
    design = LocalDesign(at=(0.0, 0.65), write=0.05)
    assert _full_write_at(0.67, design) == pytest.approx(0.70)
    assert _full_write_at(0.6, design) == 0.6
    assert _full_write_at(0.02, LocalDesign(at=(0.98,), write=0.05)) == pytest.approx(0.03)
    sc = zwidth.trial_scenario(5000.0, 60.0, "free")
    law = LocalLaw(LocalDesign(at=(0.0, 0.5, 0.9), write=0.2, encoder_lsb=zwidth.ENCODER_LSB))
    traj = run_local(sc, law, 50, 0.67, duration_s=0.1, records_per_tick=8)
    assert len(traj.t) == 40 and traj.t[1] == pytest.approx(0.0025)
    assert law.stats["corrections"] == 13  # the first tick's samples come before any base


def test_trial_shapes() -> None:
    """k_shape makes K anisotropic; the hill case puts a hill of half the softest K on X0."""
    sc = zwidth.trial_scenario(1000.0, 40.0, "hill", (5.0, 1.0, 1.0))
    assert np.allclose(sc.command.k, np.diag([5000.0, 1000.0, 1000.0]))
    (hill,) = sc.command.obstacles
    assert hill.gain == pytest.approx(500.0) and np.allclose(hill.centre, sc.command.x0)


def test_zwidth_measures_a_local_design(capsys) -> None:
    """``impctl zwidth --engine float --local 4``: the trials run the two-rate law and the
    report names the design; K 5 000 N/m at b 60 is held with it and not without it."""
    assert main(["zwidth", "--rate", "50", "--engine", "float", "--only-rate", "--local", "4",
                 "--latency", "0.67", "--k", "5000", "--b", "60", "--workers", "1",
                 "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    e = r["summary"]["float@50"]
    assert "4 local corrections at 0,0.25,0.5,0.75, written +0.05" in e["local"]
    assert r["criteria"]["float_local"] == e["local"] and e["held"] == 2
    assert e["held_b"] == {"5000": [60.0]} and e["window_saturated"] == 0
    assert not zwidth.run_trial("float", 50, "free", 5000.0, 60.0, latency=0.67).held
    assert main(["zwidth", "--rate", "50", "--engine", "float", "--only-rate", "--local-at",
                 "0,0.5", "--local-terms", "stiffness", "--latency", "0.67", "--k", "1000",
                 "--b", "40", "--cases", "hill", "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "2 local corrections at 0,0.5, written +0.05; stiffness" in out
    assert "on a hill" in out and "K 1000: b 40" in out


@pytest.mark.parametrize("argv, flag", [
    (["--local-write", "0.1"], "--local-write"),
    (["--local", "4", "--engine", "rig"], "--local"),
    (["--local-at", "0.5,0.2"], "--local-at"),
    (["--local-at", "0,1"], "--local-at"),
    (["--local", "3", "--local-at", "0,0.5"], "--local-at"),
    (["--local", "4", "--local-terms", "stiffness,mass"], "--local-terms"),
    (["--local", "4", "--local-rate-limit", "1,2"], "--local-rate-limit"),
    (["--local", "4", "--field-every", "2"], "--field-every"),
    (["--k-shape", "1,2"], "--k-shape"),
    (["--cases", "free,roof"], "--cases"),
])
def test_bad_local_flags_are_named(argv: list[str], flag: str, capsys) -> None:
    base = ["zwidth", "--rate", "25", "--engine", "float", "--k", "0", "--b", "0"]
    if "--engine" in argv:
        base = base[:3] + base[5:]
    assert main(base + argv) == 2
    assert flag in capsys.readouterr().err


def test_bad_choices_are_named(capsys) -> None:
    for argv, flag in ((["--local", "65"], "--local"),
                       (["--local", "4", "--local-window-bits", "12"], "--local-window-bits")):
        with pytest.raises(SystemExit) as bad:
            main(["zwidth", "--engine", "float", *argv])
        assert bad.value.code == 2 and flag in capsys.readouterr().err
