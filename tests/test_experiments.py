"""Scenario runs end to end: the files a run writes, the conventional controller, compare."""

import csv
import json

import numpy as np
from impctl.firmware.build import DEFAULT_RATE_HZ
from impctl.host.cli import main
from impctl.reference import closedloop, scenarios, spherical
from impctl.reference.conventional import JointPD, inverse_kinematics


def test_inverse_kinematics_places_the_end_point():
    for x in ([0.5, 0.0, 1.0], [0.7, 0.25, 0.6], [-0.12, 0.07, 1.02]):
        np.testing.assert_allclose(spherical.forward(inverse_kinematics(np.array(x))), x,
                                   atol=1e-12)


def test_conventional_servo_reaches_the_target_but_meets_the_invader():
    hit = 0
    for seed in range(5):
        sc = scenarios.figure3(seed)
        # at 50 Hz, the rate the servo's gains are for (the whole law's rate without the
        # local loop; the default 25 Hz design's fast loop has no float servo counterpart)
        traj = closedloop.run_float(sc, rate_hz=50, latency=0.5,
                                    differenced_rates=True, controller=JointPD())
        s = closedloop.summarize(sc, traj)
        hit += s.collisions > 0  # it knows nothing of the invader
        assert s.final_error_m < 0.01
    assert hit >= 4  # (the invader's path is random: on one of these five it misses the arm)


def test_twin_latency_per_axis_is_a_plain_delay():
    """An array of equal fractions behaves exactly like the scalar latency."""
    sc = scenarios.contact()
    a = closedloop.run_float(sc, rate_hz=25, duration_s=0.4, latency=0.4)
    b = closedloop.run_float(sc, rate_hz=25, duration_s=0.4, latency=np.full((10, 3), 0.4))
    np.testing.assert_array_equal(np.array(a.x), np.array(b.x))


def test_run_writes_trajectory_log_cycles_plot_and_report(tmp_path, capsys):
    out = tmp_path / "f3"
    assert main(["run", "figure3", "--duration", "0.6", "--out", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    for name in ("trajectory.csv", "bus.log", "cycles.json", "figure3.png", "report.json"):
        assert (out / name).stat().st_size > 0, name
    rows = list(csv.reader((out / "trajectory.csv").open()))
    assert len(rows) == 1 + round(0.6 * DEFAULT_RATE_HZ)  # 0.6 s at the default rate
    assert json.loads((out / "report.json").read_text())["final_error_m"] == \
        report["final_error_m"]
    cycles = json.loads((out / "cycles.json").read_text())
    assert [a["axis"] for a in cycles["axes"]] == [1, 2, 3]
    for a in cycles["axes"]:
        assert 0 < a["busy_t"]["max"] <= cycles["budget_t"] and a["overruns"] == 0
    assert 0 < report["bus_load"] < 1 and report["engine"] == "rig"


def test_compare_reports_both_controllers_side_by_side(capsys):
    assert main(["run", "compare", "--engine", "float", "--rate", "50", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    imp, conv = r["impedance"], r["conventional"]
    assert imp["collisions"] == 0 and conv["collisions"] > 0
    assert abs(imp["contact_force_n"] - imp["expected_force_n"]) < 0.05 * imp["expected_force_n"]
    assert conv["contact_force_n"] > 0


def test_the_readme_python_example_runs(capsys):
    """The README's Python API block, executed as written."""
    from pathlib import Path

    readme = (Path(__file__).parents[1] / "README.md").read_text()
    block = readme.split("<!-- api-example:begin -->\n```python\n")[1].split("```")[0]
    exec(compile(block, "README.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("final error ") and " mm, clearance " in out[0]
    assert out[1].startswith("contact ") and "K·penetration" in out[1]
    assert out[2].endswith(" routines") and out[3].startswith("0 [")


def test_figure3_at_1000_n_per_m_clears_the_invader_as_the_float_twin_does(capsys):
    """Issue 25 item 5's figure3: K = 1 000 N/m, the clamp at 0.04 m (40 N against the 45 N
    hill), at the default design. The float twin runs the command as the boards hold it (a
    clamp of 0.02 m is 328 counts, 0.020 020 m: against the sent value, seeds 0 and 1 drifted
    1.2 and 4.5 mm, the 0.02 N more each clamped component pulls integrated along the clamped
    approach and amplified by the hill). At 0.02 m the trajectory itself is that sensitive:
    the float twin started one encoder count away parts from itself by up to 1.3 mm (seed 1);
    at 0.038-0.045 m by 0.11-0.22 mm, and 0.025-0.03 m collide: 0.04 m is the robust clamp."""
    for seed in range(5):
        assert main(["run", "figure3", "--stiffness", "1000", "--error-limit", "0.04",
                     "--seed", str(seed), "--json"]) == 0
        r = json.loads(capsys.readouterr().out)
        assert r["collisions"] == 0 and r["max_deviation_from_golden_m"] == 0.0
        assert r["max_deviation_from_float_m"] < 1e-3, seed
