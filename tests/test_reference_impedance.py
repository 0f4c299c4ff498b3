"""Impedance components, their superposition, mobility, and the float closed loop."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from impctl.firmware.build import DEFAULT_RATE_HZ
from impctl.reference import closedloop, mobility, planar, scenarios, spherical
from impctl.reference.impedance import (
    OBSTACLE_PEAK_RATIO,
    ConstantForce,
    Damping,
    GravityCompensation,
    Impedance,
    Obstacle,
    Stiffness,
)

coord = st.floats(-1.0, 1.0)
point = st.tuples(coord, coord, coord).map(np.array)


def num_grad(f, x, h=1e-6):
    return np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(len(x))])


def sym_matrix(draw_vals):
    a = np.array(draw_vals).reshape(3, 3)
    return a @ a.T + np.eye(3)


matrices = st.lists(st.floats(-20, 20), min_size=9, max_size=9).map(sym_matrix)


@given(matrices, point, point)
def test_linear_stiffness_is_minus_gradient(k, x0, x):
    s = Stiffness(k, x0)
    np.testing.assert_allclose(s.force(x, 0 * x), -num_grad(s.potential, x), atol=1e-4)


@given(st.lists(st.floats(1, 900), min_size=3, max_size=3), point, point)
def test_valley_is_minus_gradient_and_bounded(kd, x0, x):
    s = Stiffness(np.diag(kd), x0, error_limit=0.08)
    if np.any(np.abs(np.abs(x0 - x) - 0.08) < 1e-4):
        return  # the Huber kink: the gradient is one-sided there
    np.testing.assert_allclose(s.force(x, 0 * x), -num_grad(s.potential, x), atol=1e-4)
    assert np.all(np.abs(s.force(x, 0 * x)) <= np.array(kd) * 0.08 + 1e-9)


@given(point, point, st.floats(0.05, 0.6), st.floats(1.0, 100.0))
def test_obstacle_is_minus_gradient_and_zero_beyond_radius(c, x, radius, peak):
    ob = Obstacle(c, radius, peak)
    np.testing.assert_allclose(ob.force(x, 0 * x), -num_grad(ob.potential, x), atol=1e-4)
    if np.linalg.norm(x - c) >= radius:
        assert np.all(ob.force(x, 0 * x) == 0.0)
        assert ob.potential(x) == 0.0


def test_obstacle_peak_force_and_smooth_rim():
    ob = Obstacle(np.zeros(3), 0.3, 40.0)
    d = np.linspace(0, 0.3, 30001)
    mags = [np.linalg.norm(ob.force(np.array([r, 0, 0]), np.zeros(3))) for r in d]
    assert max(mags) == pytest.approx(40.0, rel=1e-6)
    assert d[int(np.argmax(mags))] == pytest.approx(0.3 / np.sqrt(5), abs=1e-4)
    # C¹ at the rim: the force vanishes quadratically (twice as far in, four times the force).
    assert mags[-1] == 0.0 and mags[-2] < 1e-6
    assert mags[-3] / mags[-2] == pytest.approx(4.0, rel=1e-3)
    assert pytest.approx(6 * 16 / (25 * np.sqrt(5))) == OBSTACLE_PEAK_RATIO


@given(matrices, point)
def test_damping(b, v):
    np.testing.assert_allclose(Damping(b).force(np.zeros(3), v), -b @ v)


@settings(max_examples=50)
@given(
    st.floats(-3, 3), st.floats(-1, 1.2), st.floats(0.35, 1.1),
    st.floats(-2, 2), st.floats(-2, 2), st.floats(-1, 1), matrices, point, point,
)
def test_superposition_is_plain_addition(th, ph, r, a, b, c, k, x0, obc):
    q, qd = np.array([th, ph, r]), np.array([a, b, c])
    comps = [
        Stiffness(k, x0, 0.1),
        Damping(k / 10),
        Obstacle(obc, 0.5, 30.0),
        Obstacle(-obc, 0.4, 10.0),
        ConstantForce(np.array([1.0, -2.0, 3.0])),
        GravityCompensation(),
    ]
    whole = Impedance(comps).torque(q, qd)
    parts = sum(Impedance([comp]).torque(q, qd) for comp in comps)
    np.testing.assert_allclose(whole, parts, atol=1e-9)
    jac = spherical.jacobian(q)
    x, v = spherical.forward(q), jac @ qd
    forces = sum(comp.force(x, v) for comp in comps[:-1])
    np.testing.assert_allclose(whole, jac.T @ forces + spherical.gravity(q), atol=1e-9)


lengths = np.array([1.0, 2.0, 3.0])


@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3))
def test_mobility_symmetric_psd(a, b, c):
    w = mobility.planar_mobility(lengths, 1.0, np.array([a, b, c]))
    np.testing.assert_allclose(w, w.T)
    assert np.all(np.linalg.eigvalsh(w) >= -1e-12)


@settings(max_examples=25)
@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3), st.floats(-5, 5), st.floats(-5, 5))
def test_at_rest_acceleration_is_w_times_force(a, b, c, fx, fy):
    """Through the dynamics: τ = Jᵀ F, q̈ = M⁻¹ τ, end-point acceleration J q̈ (at rest, no
    velocity-product terms) equals W F."""
    q, f = np.array([a, b, c]), np.array([fx, fy])
    jac = planar.jacobian(lengths, q)
    qdd = np.linalg.solve(planar.mass_matrix(lengths, 1.0, q), jac.T @ f)
    # End-point acceleration by differentiating the position twice along q(t) = q + ½q̈t².
    h = 1e-4
    pos = [planar.forward(lengths, q + 0.5 * qdd * t * t) for t in (-h, 0.0, h)]
    acc = (pos[0] - 2 * pos[1] + pos[2]) / h**2
    np.testing.assert_allclose(acc, mobility.planar_mobility(lengths, 1.0, q) @ f, atol=1e-3)


def test_self_motion_keeps_end_point_and_best_configuration():
    target = np.array([2.0, 3.0])
    family = mobility.self_motion(lengths, target, np.linspace(-np.pi, np.pi, 721))
    valid = family[~np.isnan(family[:, 0])]
    assert len(valid) > 100
    for q in valid[::20]:
        np.testing.assert_allclose(planar.forward(lengths, q), target, atol=1e-9)
    n = np.array([1.0, 0.0])
    q_best, m_best = mobility.best_configuration(lengths, 1.0, target, n)
    np.testing.assert_allclose(planar.forward(lengths, q_best), target, atol=1e-9)
    for q in valid:
        assert n @ mobility.planar_mobility(lengths, 1.0, q) @ n <= m_best + 1e-9


def test_float_loop_reaches_target_within_1mm():
    sc = scenarios.figure3(seed=0)
    s = closedloop.summarize(sc, closedloop.run_float(sc))
    assert s.final_error_m < 1e-3
    assert s.collisions == 0 and s.min_clearance_m > 0.0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_float_loop_avoids_invader_for_other_seeds(seed):
    sc = scenarios.figure3(seed=seed)
    s = closedloop.summarize(sc, closedloop.run_float(sc))
    assert s.collisions == 0 and s.min_clearance_m > 0.0
    assert s.final_error_m < 1e-3


def test_without_the_hill_the_invader_is_hit():
    """The avoidance is the obstacle field's doing: with a zero-strength hill they collide."""
    from dataclasses import replace

    sc = replace(scenarios.figure3(seed=0), obstacle_peak_force=0.0)
    traj = closedloop.run_float(sc, rate_hz=DEFAULT_RATE_HZ)
    assert closedloop.summarize(sc, traj).collisions > 0


def test_float_contact_force_within_5_percent():
    sc = scenarios.contact()
    s = closedloop.summarize(sc, closedloop.run_float(sc))
    assert s.expected_force_n > 0
    assert s.force_error < 0.05


def test_float_twin_with_board_latency_and_differenced_rates():
    sc = scenarios.figure3(seed=0)
    rate = 50  # the whole law alone (at 25 Hz figure3's K needs the local loop to hold)
    ideal = closedloop.run_float(sc, rate_hz=rate)
    same = closedloop.run_float(sc, rate_hz=rate, latency=0.0, differenced_rates=False)
    np.testing.assert_array_equal(np.array(ideal.x), np.array(same.x))
    late = closedloop.run_float(sc, rate_hz=rate, latency=0.8, differenced_rates=True)
    s = closedloop.summarize(sc, late)
    assert s.collisions == 0 and s.final_error_m < 5e-3
    assert np.max(np.abs(np.array(late.x) - np.array(ideal.x))) > 1e-3  # it does differ
