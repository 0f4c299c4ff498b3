"""The multi-rate float law (reference.multirate): the plain law when it refreshes the field
every tick, the field held and late otherwise; zwidth measures it with the float engine."""

from __future__ import annotations

import json

import numpy as np
import pytest
from impctl.host.campaigns import zwidth
from impctl.host.cli import main
from impctl.reference import closedloop, spherical
from impctl.reference.multirate import FieldEvery
from impctl.reference.scenarios import figure3


def test_every_tick_and_no_delay_is_the_plain_law() -> None:
    """FieldEvery(1, 0) gives the torques of the plain law, tick by tick, on figure3 (the hill,
    the clamped spring, gravity: every component)."""
    sc = figure3(0)
    plain = closedloop.run_float(sc, rate_hz=100, duration_s=0.5)
    mr = closedloop.run_float(sc, rate_hz=100, duration_s=0.5, controller=FieldEvery(1, 0))
    # to float rounding: the damping is added after the field (torques of 1-20 N·m)
    assert np.allclose(np.array(mr.tau), np.array(plain.tau), rtol=1e-9, atol=1e-9)


def test_the_field_is_held_and_late_and_the_damping_is_not() -> None:
    """With every=2, late=1 the field of tick 2m (its state's force) acts in ticks 2m+1 and
    2m+2, while the damping follows each tick's speed."""
    sc = figure3(0)
    cmd = sc.command
    law = FieldEvery(2, 1)
    rng = np.random.default_rng(3)
    states = [(np.array([0.1, 0.3, 0.8]) + 0.01 * rng.standard_normal(3),
               0.2 * rng.standard_normal(3)) for _ in range(5)]
    no_damp = type(cmd)(**{**cmd.__dict__, "b": np.zeros((3, 3))})
    fields = [no_damp.impedance().endpoint_force(q, np.zeros(3)) for q, _ in states]
    for k, (q, qd) in enumerate(states):
        tau = law.torque(k / 100, cmd, q, qd)
        jac = spherical.jacobian(q)
        held = np.zeros(3) if k == 0 else fields[2 * ((k - 1) // 2)]
        damping = np.asarray(cmd.b) @ (np.asarray(cmd.v0) - jac @ qd)
        want = jac.T @ (held + damping) + spherical.gravity(q)
        assert np.allclose(tau, want, rtol=1e-9, atol=1e-9), k
    with pytest.raises(ValueError, match="every ≥ 1"):
        FieldEvery(0, 1)


def test_zwidth_measures_the_multirate_law(capsys) -> None:
    """``impctl zwidth --engine float --field-every 2 --latency 0.9``: the float trials carry
    the design and the report names it; a stiff spring the whole law holds at 100 Hz is held
    by the multi-rate law at 100 Hz only with more damping; the rig refuses the options."""
    whole = zwidth.run_trial("float", 100, "wall", 800.0, 20.0, latency=0.9)
    multi = zwidth.run_trial("float", 100, "wall", 800.0, 20.0, field_every=2, latency=0.9)
    assert whole.held and not multi.held
    assert (multi.field_every, multi.latency) == (2, 0.9)
    assert zwidth.run_trial("float", 100, "wall", 800.0, 60.0, field_every=2,
                            latency=0.9).held
    with pytest.raises(ValueError, match="float law only"):
        zwidth.run_trial("rig", 100, "wall", 400.0, 40.0, field_every=2)
    assert main(["zwidth", "--rate", "25", "--engine", "float", "--field-every", "2",
                 "--latency", "0.5", "--k", "0,100", "--b", "40", "--workers", "1",
                 "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["criteria"]["float_field_every"] == 2 and r["criteria"]["float_latency"] == 0.5
    assert r["summary"]["float@25"]["field_every"] == 2
    assert all(t["field_every"] == (2 if t["engine"] == "float" else 1) for t in r["trials"])
    assert main(["zwidth", "--engine", "rig", "--field-every", "2"]) == 2
    assert "--field-every and --latency" in capsys.readouterr().err
    with pytest.raises(SystemExit) as bad:
        main(["zwidth", "--engine", "float", "--latency", "1.5"])
    assert bad.value.code == 2 and "--latency: 1.5 out of range" in capsys.readouterr().err
