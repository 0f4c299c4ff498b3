"""Fault scenarios on the rig: every fault is noticed, the safe impedance follows within the
tick that notices it, and nothing invalid is accepted."""

import json

import can
import numpy as np
import pytest
from impctl.firmware import safety
from impctl.host.cli import main
from impctl.host.rig.faults import FAULTS, run_fault

SAFE_STATE_FAULTS = {"supervisor-loss": 3, "stale-state": 3, "partial-loss": 0, "flood": 3,
                     "overrun": 2, "reboot": 1, "second-supervisor": safety.HB_BREAKS,
                     "stall": 4}  # (the watchdog's two periods, then the boot)


@pytest.mark.parametrize("kind", FAULTS)
def test_every_fault_is_detected_and_nothing_invalid_accepted(kind):
    r = run_fault(kind)
    assert r["detected"] and r["accepted_invalid"] == 0
    if kind in SAFE_STATE_FAULTS:
        # detection within the stated timeouts, the safe set in the very tick (≤ 2 asked)
        assert r["detection_latency_ticks"] <= SAFE_STATE_FAULTS[kind]
        assert r["safe_state_ticks"] is not None and r["safe_state_ticks"] <= 2
    else:  # corrupted and replayed commands are rejected, not obeyed
        assert sum(r["rejected"].values()) > 0
    if kind in ("reboot", "stall"):  # the supervisor re-arms the axis that rebooted
        assert r["rearms"] >= 1 and all(not a["safe_at_end"] for a in r["axes"].values())
    if kind == "supervisor-loss":
        assert all(a["safe_at_end"] == ["heartbeat"] for a in r["axes"].values())
        for a in r["axes"].values():
            assert a["max_torque_after_detection"] <= a["safe_torque_limit"]


@pytest.mark.parametrize("kind", ["partial-loss", "overrun"])
def test_faults_on_the_exact_rig(kind):
    """``impctl run FAULT --exact``: the same detection on the exact lockstep; no frame reaches
    a board late but those that end while a hold keeps the CPU off the bus (the overrun
    fault's: they reach the controller when the hold ends)."""
    r = run_fault(kind, exact=True)
    assert r["exact"] and r["detected"] and r["accepted_invalid"] == 0
    assert r["detection_latency_ticks"] <= SAFE_STATE_FAULTS[kind]
    assert r["safe_state_ticks"] is not None and r["safe_state_ticks"] <= 2
    if kind != "overrun":
        assert r["late_deliveries"] == 0


def test_fault_run_from_the_cli(capsys):
    assert main(["run", "stale-state", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    for key in ("detected", "detection_latency_ticks", "safe_state_ticks", "peak_speed_mps",
                "peak_force_n", "accepted_invalid"):
        assert key in r
    # Axis 3's joint states no longer arrive: axes 1 and 2 run on its last good state, with its
    # age, and take its partial forces (their TICK is the last state's plus that age) until the
    # state is STALE_TICKS old, then hold their safe impedance (stale_state); axis 3 still hears
    # their states, but once they are safe they send no partial force: it follows them (the
    # force is shared)
    assert r["axes"]["3"]["safe_at_end"] == ["partial"]
    for axis in ("1", "2"):
        assert r["axes"][axis]["safe_at_end"] == ["stale_state"]
    assert safety.reasons(safety.SAFE_STALE) == ["stale_state"]


def test_safety_doc_states_the_constants_the_firmware_is_built_with():
    """docs/safety.md quotes the safe-state constants: they must be the built ones."""
    from pathlib import Path

    from impctl.firmware import domain

    doc = (Path(__file__).parents[1] / "docs" / "safety.md").read_text()
    assert f"no HEARTBEAT frame for more than {safety.HB_TIMEOUT_TICKS} ticks" in doc
    assert f"older than {safety.STALE_TICKS} ticks" in doc
    assert f"b = {safety.SAFE_B:g} N·s/m" in doc
    assert safety.SAFE_TORQUE_FRACTION == 0.25 and "a quarter of its torque range" in doc
    assert f"{safety.SAFE_RATE_LIMIT} DAC counts of change per tick" in doc
    lim = domain.render_limits()  # the default rate's staircase, as the doc states it
    stair = ", ".join(f"{'K ' if i == 0 else ''}≤ {k:g} N/m at b {lo:g}–{hi:g}"
                      for i, (lo, hi, k) in enumerate(lim.bands()))
    assert f"at {lim.rate_hz} Hz the staircase, **{stair}**" in doc
    assert f"the stiffest row times the error clamp pulls at most {domain.KE_MAX:g} N" in doc


def test_one_broken_heartbeat_is_not_a_second_supervisor():
    """A heartbeat lost on the way (the COUNTER jumps by two) is one break: the axes stay armed;
    two senders interleaving their counters make a break at every heartbeat and the axes hold
    their safe impedance (supervisors) until the last eight heartbeats break fewer than
    HB_BREAKS times again — then a re-arm takes them out."""
    from impctl.emulator.harness import BoardsOnBus
    from impctl.firmware import domain
    from impctl.firmware.build import cached
    from impctl.protocol import dbc

    fw = cached("axis")
    h = BoardsOnBus(fw)
    h.run_until(h.period_t // 2)
    p = domain.fit_to(domain.draw(np.random.default_rng(2)).params, domain.render_limits())
    h.set_params(p)
    h.run_ticks(4)
    safe = lambda: {n: h.peek(n, "safe", 1)[0] for n in (1, 2, 3)}  # noqa: E731
    assert safe() == {1: 0, 2: 0, 3: 0}
    h._hb_count += 1  # one heartbeat lost
    h.run_ticks(10)
    assert safe() == {1: 0, 2: 0, 3: 0}
    hb = dbc.message("HEARTBEAT").frame_id
    for k in range(4):  # a second sender, a quarter period after the first
        h.send([can.Message(arbitration_id=hb, data=bytes([200 + k, 0]), is_extended_id=False)],
               at_t=h.next_edge + h.period_t // 4)
        h.run_ticks(1)
    assert all(v & safety.SAFE_SUPERVISORS for v in safe().values())
    h.poke("arm_req", b"\x08")  # what adopting a set with FLAG_ARM requests: refused while
    h.run_ticks(1)               # the breaks are in the last eight heartbeats
    assert all(v & safety.SAFE_SUPERVISORS for v in safe().values())
    h.run_ticks(9)  # the second sender has stopped: eight clean heartbeats
    assert all(h.peek(n, "hb_hist", 1)[0] == 0 == h.peek(n, "hb_broken", 1)[0]
               for n in (1, 2, 3))
    h.poke("arm_req", b"\x08")
    h.run_ticks(2)
    assert safe() == {1: 0, 2: 0, 3: 0}


def test_a_stalled_full_law_leaves_the_local_loop_on_damping_alone_then_the_watchdog():
    """At 25 Hz (the local loop's design): axis 2's main line hangs, its interrupts served. Its
    corrections go on on the last base, and from two periods of age on by damping alone (its
    stiffness coefficient taken as 0: the writes follow the velocity, not the offset); the
    watchdog resets the board, which boots on the safe set and is re-armed; nothing invalid
    accepted."""
    r = run_fault("stall", rate_hz=25)
    assert r["detected"] and r["detection_latency_ticks"] <= 4 and r["rearms"] >= 1
    assert r["accepted_invalid"] == 0
    assert all(not a["safe_at_end"] for a in r["axes"].values())


@pytest.mark.parametrize("kind", ["reboot", "stall"])
def test_a_stiff_rearm_comes_back_without_ringing(kind):
    """Axis 2 reset at K = 2 000 N/m: the arm sags on the safe set; re-armed at once with the
    whole stiffness it came back with its error clamped, where the local loop has no
    stiffness and the full law's torque is most of a period old, and rang at axis 2's torque
    limit to the end of the run (144 N peak, 9 cm off at the end). The supervisor ramps the
    stiffness after a re-arm (REARM_RAMP_S): the move ends on its equilibrium, axis 2 off its
    limit, the peak force no more than the move's own pull without a fault (73 N)."""
    from impctl.host.rig.faults import base_scenario
    from impctl.host.rig.scenario_runner import run_rig

    sc = base_scenario(2000.0)
    r = run_rig(sc, rate_hz=25, fault=FAULTS[kind](25))
    tau = np.array(r.traj.tau)
    assert np.abs(tau[-10:, 1]).max() < 0.9 * r.rig.arm.torque_limits[1]  # the last 0.4 s
    assert np.linalg.norm(np.array(r.traj.x[-1]) - sc.moves[-1][1]) < 0.01
    assert r.supervisor.rearms == 1
    assert run_fault(kind, rate_hz=25, stiffness=2000.0)["peak_force_n"] < 73.0
