"""The Z-width: what the rig and the float law hold, the acceptance limits derived from it,
and the corners of the accepted region run on the rig."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from impctl.firmware import acceptance, domain
from impctl.firmware.build import DEFAULT_RATE_HZ, cached
from impctl.firmware.formats import FORMATS
from impctl.host.campaigns import zwidth
from impctl.host.cli import main
from impctl.protocol.codec import CommandError, Encoder, validate
from impctl.reference.command import isotropic

LIM = domain.render_limits(DEFAULT_RATE_HZ)


def _t(k: float, b: float, held: bool, case: str = "free") -> zwidth.Trial:
    return zwidth.Trial("rig", 50, case, k, b, held=held)


def test_largest_box_is_held_throughout() -> None:
    """The box grows in K while every damping of the band is held in every case and ends at
    the first column that is not (its k_fail); of the bands, the one covering the most grid
    points wins."""
    ok = {(0, 10): True, (0, 20): True, (0, 40): True, (400, 10): False, (400, 20): True,
          (400, 40): True, (800, 20): True, (800, 40): False, (1000, 20): True}
    trials = [_t(k, b, v) for (k, b), v in ok.items()] + [_t(k, b, True, "wall")
                                                          for (k, b) in ok]
    trials += [_t(800, 10, False), _t(1000, 10, False), _t(1000, 40, False)]
    # b = 20 alone holds to the grid's end (1000 × 1 point) against 20–40 to 400 (400 × 2)
    assert zwidth.largest_box(trials) == zwidth.Region(1000, 20, 20, None)
    trials.append(_t(0, 20, False, "wall"))  # one case failing removes the point
    assert zwidth.largest_box(trials) == zwidth.Region(400, 40, 40, 800)


def test_float_law_holds_less_at_a_lower_rate() -> None:
    """K = 800 N/m with b = 40 N·s/m is held in continuous time and by the float law sampled
    at 50 Hz, not at 25 Hz; with no damping a stiff impedance does not settle."""
    assert all(zwidth.run_trial("continuous", 0, c, 800.0, 40.0).held for c in zwidth.CASES)
    assert zwidth.run_trial("float", 50, "free", 800.0, 40.0).held
    slow = zwidth.run_trial("float", 25, "free", 800.0, 40.0)
    assert not slow.held and slow.p2p_m > zwidth.AMPLITUDE_M
    assert not zwidth.run_trial("float", 50, "free", 400.0, 0.0).held


def test_acceptance_limits_come_from_the_measured_region() -> None:
    """The firmware built for a rate accepts K and b in the rig's largest held box at the
    measured rate, K with the margin; the codec refuses outside it naming the limit."""
    table = json.loads(domain.RENDER_LIMITS_PATH.read_text())
    box = table["rates"][str(LIM.measured_rate_hz)]
    assert LIM.k_max == pytest.approx(min(domain.K_MAX, box["k_max"] * (1 - table["margin"])))
    assert (LIM.b_min, LIM.b_max) == (box["b_min"], min(domain.B_MAX, box["b_max"]))
    lim = acceptance.limits(DEFAULT_RATE_HZ)
    assert lim["K_ROW"] == round(LIM.k_max / FORMATS["k"].scale)
    sym = cached("axis", DEFAULT_RATE_HZ).image.symbols
    assert sym["LIM_K_ROW"] == lim["K_ROW"] and sym["LIM_B_MIN"] == lim["B_MIN"]
    k_low = LIM.k_max_at(LIM.b_min)  # the stiffest accepted with the least damping
    cmd = zwidth.trial_scenario(k_low, LIM.b_min, "free").command
    validate(cmd)
    from dataclasses import replace
    with pytest.raises(CommandError, match=f"≤ {k_low:g} N/m"):
        validate(replace(cmd, k=isotropic(k_low + 1)))
    with pytest.raises(CommandError, match=f"{LIM.b_min:g}..{LIM.b_max:g}"):
        validate(replace(cmd, b=isotropic(LIM.b_max + 1)))
    if LIM.b_min > 0:
        with pytest.raises(CommandError, match="damping"):
            validate(replace(cmd, b=isotropic(LIM.b_min / 2)))


def test_the_firmware_refuses_damping_below_the_region() -> None:
    """A damping record below LIM_B_MIN (or above LIM_B) is rejected for its limit, by the
    golden acceptance model as by the firmware's limit table."""
    lo, hi = acceptance.RECORD_LIMITS["DAMP"][0]
    assert (lo, hi) == (acceptance.LIMITS["B_MIN"], acceptance.LIMITS["B"])
    k = acceptance.PARAM_RECORDS.index("DAMP")
    ok = (lo).to_bytes(2, "little", signed=True) + (100).to_bytes(2, "little") + bytes(2)
    assert acceptance.record_within_limits(k, ok)
    high = (hi + 1).to_bytes(2, "little", signed=True) + (100).to_bytes(2, "little") + bytes(2)
    assert not acceptance.record_within_limits(k, high)
    if lo > 0:
        low = (lo - 1).to_bytes(2, "little", signed=True) + (100).to_bytes(2, "little") + \
            bytes(2)
        assert not acceptance.record_within_limits(k, low)


@pytest.mark.parametrize("rate", sorted({DEFAULT_RATE_HZ, 25, 50, 70}))
@pytest.mark.parametrize("case", zwidth.CASES)
def test_accepted_corners_are_held_on_the_rig(case: str, rate: int) -> None:
    """Every corner of what the firmware accepts, sent over the bus to the rig: the stiffest
    accepted K of each damping band with the band's least and most damping, and no stiffness
    with either — at 25 Hz (the default: the local loop's staircase), at 50 Hz (the whole law
    alone) and at 70 Hz (the fastest the whole law fits with a margin): every one is held."""
    lim = domain.render_limits(rate)
    assert lim.measured_rate_hz == rate
    for lo, hi, k_max in lim.bands():
        for k in (k_max, 0.0):
            for b in (lo, hi):
                t = zwidth.run_trial("rig", rate, case, k, b)
                assert t.via_bus, (k, b)
                assert t.held, t


def test_zwidth_cli(tmp_path: Path, capsys) -> None:
    """``impctl zwidth --engine float``: the grid at each rate, the plot and the files; the
    limits come only from the rig."""
    out = tmp_path / "zw"
    assert main(["zwidth", "--rate", "50", "--engine", "float", "--k", "0,400", "--b",
                 "20,40", "--workers", "1", "--out", str(out), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["rates_hz"] == [25, 50]
    assert set(r["summary"]) == {"float@25", "float@50", "continuous@2000"}
    assert len(r["trials"]) == 2 * 2 * 2 * 3
    assert {Path(f).name for f in r["files"]} == {"grid.json", "grid.csv", "zwidth.png"}
    assert (out / "zwidth.png").read_bytes()[:4] == b"\x89PNG"
    grid = json.loads((out / "grid.json").read_text())
    assert len(grid["trials"]) == len(r["trials"])
    assert main(["zwidth", "--engine", "float", "--write-limits"]) == 2
    assert main(["zwidth", "--k=-1,2"]) == 2


def test_run_takes_stiffness_and_damping(capsys) -> None:
    """``impctl run contact --stiffness K --damping B`` with the stiffest accepted K normal to
    the wall presses with K·penetration within 2 %; outside the region it is refused with exit
    code 2 naming the limit."""
    b = max(LIM.b_min, 40.0 if LIM.b_max >= 40 else LIM.b_max)
    k = min(LIM.k_max_at(b), 1000.0)  # (stiffer: the wall's own stiffness in series)
    elim = min(0.1, domain.KE_MAX / k)
    assert main(["run", "contact", "--stiffness", f"{k:g},400,400", "--damping", f"{b:g}",
                 "--error-limit", f"{elim:g}", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["force_error"] < 0.02 and r["expected_force_n"] == pytest.approx(k * 0.02, 0.05)
    top = LIM.k_max_at(b)
    assert main(["run", "contact", "--stiffness", f"{top + 50:g}", "--damping", f"{b:g}",
                 "--error-limit", "0.01"]) == 2
    assert f"≤ {top:g} N/m" in capsys.readouterr().err
    assert main(["run", "free", "--damping", f"{LIM.b_max + 5:g}"]) == 2
    assert "damping" in capsys.readouterr().err


def test_encoder_validates_at_its_rate() -> None:
    """The supervisor's encoder holds a command to the limits of the rate its axes run at:
    what the rig holds at 25 Hz with its local loop and not with 50 Hz's whole law is refused
    for 50 Hz axes."""
    slow, whole = domain.render_limits(25), domain.render_limits(50)
    assert slow.k_max > whole.k_max and slow.b_max > whole.b_max
    cmd = zwidth.trial_scenario(slow.k_max, slow.b_max, "free").command
    assert len(Encoder(rate_hz=25).command(cmd)) == 11
    with pytest.raises(CommandError, match="at 50 Hz"):
        Encoder(rate_hz=50).command(cmd)


def test_new_limits_name_the_scenarios_they_would_refuse() -> None:
    """``impctl zwidth --write-limits`` warns of a scenario whose own command the derived
    limits refuse (a box traded for a wider damping band at lower stiffness, say)."""
    table = json.loads(domain.RENDER_LIMITS_PATH.read_text())
    assert zwidth.scenarios_refused(table, DEFAULT_RATE_HZ) == []
    softer = {**table, "rates": {**table["rates"],
                                 "50": {"k_max": 300.0, "b_min": 20.0, "b_max": 80.0,
                                        "k_fail": 400.0}}}
    refused = zwidth.scenarios_refused(softer, 50)
    assert {line.split()[0] for line in refused} == {"figure3", "contact", "free"}
    assert all("outside K ≤ 300 N/m, b 20–80 N·s/m at 50 Hz" in line for line in refused)
    narrow = {**table, "rates": {"50": {"k_max": 600.0, "b_min": 30.0, "b_max": 35.0}}}
    assert all("b 40" in line for line in zwidth.scenarios_refused(narrow, 50))


def test_written_limits_keep_a_box_the_rig_still_holds() -> None:
    """``--write-limits``: a rate whose accepted box the new measurement holds throughout keeps
    it (accepted commands stay accepted), even where another box covers more grid points; a
    rate whose box no longer holds, or a new rate, gets its largest held box."""
    ok = {(k, b): k <= 300 or (k == 600 and b in (30, 40))
          for k in (0, 300, 600, 800) for b in (10, 20, 30, 40, 60)}
    trials = [zwidth.Trial("rig", rate, case, k, b, held=v) for rate in (50, 70)
              for (k, b), v in ok.items() for case in zwidth.CASES]
    report = {"summary": zwidth.summary(trials)}
    assert report["summary"]["rig@50"]["largest_box"]["k_max"] == 300  # 300 × 5 > 600 × 2
    keep = {"k_max": 600.0, "b_min": 30.0, "b_max": 40.0}
    gone = {"k_max": 800.0, "b_min": 40.0, "b_max": 40.0}
    prev = {"rates": {"50": keep, "70": gone}}
    table = zwidth.limits_table(report, 0.0, "cmd", trials, prev)
    assert table["rates"]["50"] == keep
    assert table["rates"]["70"] == report["summary"]["rig@70"]["largest_box"]
    assert zwidth.limits_table(report, 0.0, "cmd")["rates"]["50"]["k_max"] == 300
    assert zwidth.box_held([t for t in trials if t.rate_hz == 50], keep)
    assert not zwidth.box_held([t for t in trials if t.rate_hz == 50], gone)


def test_write_limits_derives_the_staircase_the_rig_held() -> None:
    """For each damping band between neighbouring grid dampings, the largest stiffness held
    (with every smaller one) in both cases at both ends; equal neighbours merge; the plot's
    outline of what the firmware accepts follows the bands of render_limits.json."""
    held = {(0, 20): 1, (400, 20): 1, (1000, 20): 0, (0, 30): 1, (400, 30): 1, (1000, 30): 1,
            (2000, 30): 1, (3000, 30): 0, (0, 40): 1, (400, 40): 1, (1000, 40): 1,
            (2000, 40): 1, (3000, 40): 1, (0, 60): 1, (400, 60): 1, (1000, 60): 1,
            (2000, 60): 1, (3000, 60): 1, (0, 80): 1, (400, 80): 1, (1000, 80): 1,
            (2000, 80): 1, (3000, 80): 1}
    trials = [zwidth.Trial("rig", 25, case, float(k), float(b), held=bool(h))
              for (k, b), h in held.items() for case in ("free", "wall")]
    trials[-1].held = False  # one case not held: (3000, 80) is not held
    st = zwidth.staircase(trials)
    assert st["steps"] == [[20.0, 30.0, 400.0], [30.0, 40.0, 2000.0], [40.0, 60.0, 3000.0],
                           [60.0, 80.0, 2000.0]]
    assert (st["k_max"], st["b_min"], st["b_max"]) == (3000.0, 20.0, 80.0)
    outline = zwidth.accepted_outline(25)
    for lo, hi, k in domain.render_limits(25).bands():
        assert (k, lo) in outline and (k, hi) in outline


def test_write_limits_keeps_unmeasured_rates_and_the_domains_damping() -> None:
    """``--write-limits`` from a measurement of one rate keeps the other rates' rows (the
    table is every rate's, not the last command's), and a staircase never reaches past the
    arithmetic domain's damping (limits.B_MAX), however far the grid measured."""
    from impctl.protocol.limits import B_MAX

    bs = (20.0, 60.0, B_MAX, B_MAX + 30.0)
    trials = [zwidth.Trial("rig", 25, case, k, b, held=True)
              for k in (0.0, 1000.0) for b in bs for case in zwidth.CASES]
    report = {"summary": zwidth.summary(trials)}
    other = {"k_max": 600.0, "b_min": 30.0, "b_max": 40.0, "k_fail": 800.0}
    table = zwidth.limits_table(report, 0.0, "cmd", trials, {"rates": {"50": other}})
    assert table["rates"]["50"] == other
    assert table["rates"]["25"]["b_max"] == B_MAX
    assert table["rates"]["25"]["steps"] == [[20.0, B_MAX, 1000.0]]
