"""impctl accuracy's sampler and its float reference: --k-max bounds what is drawn, and the
corrections' float law takes the valley's clamp mask fairly at the clamp's edge."""

import json

import numpy as np
import pytest
from impctl.firmware import domain, error_bound, golden
from impctl.host.campaigns import fixedpoint
from impctl.host.cli import main
from impctl.protocol.codec import K_LSB
from impctl.reference import spherical


def test_draw_bounds_the_row_sums_and_the_hills_gains_by_k_max():
    """With k_max and hill_k_max every row sum of |K| and every hill's gain (its steepest
    gradient) is at most the bound, the edge samples reach the row sums' bound, and the
    poses are those of the default draw (the same draws from the generator)."""
    kw = {"k_max": 200.0, "hill_k_max": 200.0}
    rng, ref = np.random.default_rng(7), np.random.default_rng(7)
    top_row = 0.0
    for i in range(300):
        s, d = domain.draw(rng, edge=i % 10 == 0, **kw), domain.draw(ref, edge=i % 10 == 0)
        assert (s.inp.th, s.inp.ph, s.inp.rho, s.inp.dq) == (d.inp.th, d.inp.ph, d.inp.rho,
                                                            d.inp.dq)
        rows = np.abs(np.array(s.params.k_matrix())).sum(axis=1) * K_LSB
        assert rows.max() <= 200.0
        top_row = max(top_row, rows.max())
        assert max(s.params.obs_gain) * domain.GAIN_LSB <= 200.0
    assert top_row > 199.0
    # without the hills' bound, gains go far beyond it (small hills at up to 45 N)
    gains = [max(domain.draw(ref).params.obs_gain) * domain.GAIN_LSB for _ in range(300)]
    assert max(gains) > 1000.0


def test_accuracy_k_max_is_drawn_and_reported(capsys):
    """impctl accuracy --k-max: 0 mismatches, the report carries the bound (row sums and
    hills), the valley mask's counts, and no mask disagreement beyond X's error band."""
    argv = ["accuracy", "--k-max", "300", "--samples", "40", "--seed", "2", "--workers", "1",
            "--json"]
    assert main(argv) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["k_max_n_per_m"] == 300.0 and r["hill_gain_max_n_per_m"] == 300.0
    assert r["mismatches_vs_golden"] == 0 and r["samples"] == 40
    assert r["valley_mask"]["beyond_band"] == 0
    assert r["valley_mask"]["band_m"] == error_bound.EPS_E
    assert all(a["max_err_lsb_float_mask"] >= a["max_err_lsb"] for a in r["corrections"])
    for a in r["axes"]:  # every sample within its own bound; the domain's from --k-max
        assert 0 < a["max_ratio_to_sample_bound"] <= 1.0
        assert a["bound_lsb"] == error_bound.bound_lsb(a["axis"], 25, 300.0)
        assert a["bound_lsb"] < error_bound.bound_lsb(a["axis"])
    default = fixedpoint.accuracy(20, seed=2, workers=1)
    assert default["k_max_n_per_m"] == domain.K_DRAW_MAX
    assert default["hill_gain_max_n_per_m"] is None


@pytest.mark.parametrize("value", ["0", "-5", "8001", "nan", "stiff"])
def test_accuracy_refuses_a_bad_k_max(capsys, value):
    with pytest.raises(SystemExit) as stop:
        main(["accuracy", "--k-max", value, "--samples", "1"])
    assert stop.value.code == 2 and "--k-max" in capsys.readouterr().err


def _edge_case() -> tuple[domain.Sample, golden.TickTrace]:
    """A sample whose X component 0 lies 0–3.8 µm inside the clamp by the firmware's X, so
    its rounded error sits on the clamp (golden.linear_mask: clamped), while the float law's
    exact X has it inside (unclamped): found by stepping the azimuth."""
    c = golden.AxisConstants(rate_hz=25)
    s = domain.draw(np.random.default_rng(11))
    p = s.params
    p.k_diag, p.k_off, p.elim = (4000, 4000, 4000), (0, 0, 0), 164  # 1 000 N/m, 10 mm
    p.force, p.flags, p.b = (0, 0, 0), 0, 0  # the valley alone: nothing near the limits
    lim = p.elim << 15
    for th in range(0x1800, 0x2800):
        s.inp.th = th
        g = golden.tick(1, s.inp, p, c)
        x0 = (g.x[0] + lim + (1 << 14)) >> 15
        p.x0 = (x0, *((v + (1 << 14)) >> 15 for v in g.x[1:]))  # y and z inside the clamp
        e32 = (x0 << 15) - g.x[0]
        e_f = x0 * 2.0**-14 - spherical.forward(s.q)[0]
        if lim - 2048 <= e32 < lim and e_f < p.elim * 2.0**-14:
            return s, golden.tick(1, s.inp, p, c)
    raise AssertionError("no edge case found")


def test_the_float_correction_takes_the_firmwares_mask_within_xs_error():
    """At the clamp's edge the firmware (its X within EPS_X, its e rounded) and the float law
    decide the mask differently, and κ steps by a whole k·lever²: the float correction with
    its own decision is tens of LSB from the firmware's, with the firmware's decision (within
    EPS_E of the edge: valley_mask) a few; |X_int − X_float| within EPS_X."""
    s, g = _edge_case()
    c = golden.AxisConstants(rate_hz=25)
    assert np.abs(np.array(g.x) * 2.0**-29 - spherical.forward(s.q)).max() <= error_bound.EPS_X
    mask, own, near = fixedpoint.valley_mask(s, g.x)
    assert near[0] and own[0] == 1 and mask[0] == 0 == golden.linear_mask(g.x, s.params)[0]
    assert list(mask[1:]) == list(own[1:]) == [1, 1]
    q0 = s.inp.th
    base = golden.LocalBase(g.base, q0, s.inp.dq, g.kc, g.bc, 1)
    q = (q0 + 200) & 0xFFFF
    want = golden.correction(base, q, q, g.counts, s.params, c)
    d = golden.sat16(-s.inp.dq)
    fair = fixedpoint.float_correction(1, s, c, g.base, 200, d, mask)
    theirs = fixedpoint.float_correction(1, s, c, g.base, 200, d)
    assert g.kc > 0 and abs(want - fair) < 2.0 and abs(want - theirs) > 20.0, \
        (g.kc, want, fair, theirs)
