"""The float model of the spherical arm and of the planar linkage."""

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st
from impctl.reference import planar, spherical
from impctl.reference.params import DEFAULT_ARM, GRAVITY
from impctl.reference.plant import Plant, joints_for

angles = st.floats(-3.0, 3.0)
elev = st.floats(-1.0, 1.3)
ext = st.floats(0.35, 1.1)
rates = st.floats(-3.0, 3.0)


def num_jacobian(f, q, h=1e-6):
    cols = []
    for i in range(len(q)):
        dq = np.zeros(len(q))
        dq[i] = h
        cols.append((f(q + dq) - f(q - dq)) / (2 * h))
    return np.array(cols).T


@given(angles, elev, ext)
def test_jacobian_matches_finite_differences(th, ph, r):
    q = np.array([th, ph, r])
    np.testing.assert_allclose(
        spherical.jacobian(q), num_jacobian(spherical.forward, q), atol=1e-7
    )


@given(angles, elev, ext)
def test_mass_matrix_symmetric_positive_definite(th, ph, r):
    m = spherical.mass_matrix(np.array([th, ph, r]))
    np.testing.assert_allclose(m, m.T)
    assert np.all(np.linalg.eigvalsh(m) > 0)


def link_by_link_kinetic_energy(q, qd, samples=2000):
    """½∫v²dm over every body, from point velocities (independent of the mass matrix)."""
    arm = DEFAULT_ARM
    r = q[2]

    def point(s, q):
        t, p, _ = q
        return np.array([s * np.cos(p) * np.cos(t), s * np.cos(p) * np.sin(t), s * np.sin(p)])

    def vel(s, sdot):
        return num_jacobian(lambda qq: point(s + (qq[2] - r) * sdot, qq), np.array(q)) @ qd

    total = 0.5 * arm.turret_inertia * qd[0] ** 2
    for rod, slides in ((arm.boom, 0.0), (arm.tube, 1.0)):
        shift = r if slides else 0.0
        s = rod.a + shift + (np.arange(samples) + 0.5) / samples * (rod.b - rod.a)
        dm = rod.mass / samples
        total += sum(0.5 * dm * float(v @ v) for v in (vel(si, slides) for si in s))
    v_tip = vel(r, 1.0)
    return total + 0.5 * arm.payload_mass * float(v_tip @ v_tip)


@settings(max_examples=15, deadline=None)
@given(angles, elev, ext, rates, rates, rates)
def test_kinetic_energy_equals_sum_over_links(th, ph, r, a, b, c):
    q, qd = np.array([th, ph, r]), np.array([a, b, c])
    ke = spherical.kinetic_energy(q, qd)
    assert abs(ke - link_by_link_kinetic_energy(q, qd)) <= 1e-5 * max(1.0, ke)


@given(angles, elev, ext, rates, rates, rates)
def test_mdot_minus_2c_is_skew(th, ph, r, a, b, c):
    q, qd = np.array([th, ph, r]), np.array([a, b, c])
    mdot = np.einsum("kij,k->ij", spherical.mass_matrix_derivatives(q), qd)
    s = mdot - 2 * spherical.coriolis_matrix(q, qd)
    np.testing.assert_allclose(s, -s.T, atol=1e-12)


@given(angles, elev, ext)
def test_mass_matrix_derivatives_match_finite_differences(th, ph, r):
    q = np.array([th, ph, r])
    h = 1e-6
    for k in range(3):
        dq = np.zeros(3)
        dq[k] = h
        fd = (spherical.mass_matrix(q + dq) - spherical.mass_matrix(q - dq)) / (2 * h)
        np.testing.assert_allclose(spherical.mass_matrix_derivatives(q)[k], fd, atol=1e-6)


@given(angles, elev, ext)
def test_gravity_is_gradient_of_potential(th, ph, r):
    q = np.array([th, ph, r])
    grad = num_jacobian(lambda qq: np.array([spherical.potential_energy(qq)]), q)[0]
    np.testing.assert_allclose(spherical.gravity(q), grad, atol=1e-6)


def test_energy_conserved_without_friction_and_rk4_is_fourth_order():
    """Free motion (no torque, no friction) conserves T + V; halving the step cuts the
    energy drift by about 2⁴ = 16, as a 4th-order integrator must."""
    from dataclasses import replace

    arm = replace(DEFAULT_ARM, joint_friction=(0.0, 0.0, 0.0))
    q0, qd0 = np.array([0.1, 0.2, 0.7]), np.array([1.5, -0.8, 0.4])

    def drift(dt):
        plant = Plant(arm=arm, step_s=dt, q=q0.copy(), qd=qd0.copy())
        e0 = spherical.kinetic_energy(q0, qd0, arm) + spherical.potential_energy(q0, arm)
        plant.advance(np.zeros(3), 0.3)  # stays clear of the end stops
        e1 = spherical.kinetic_energy(plant.q, plant.qd, arm)
        return abs(e1 + spherical.potential_energy(plant.q, arm) - e0)

    d1, d2 = drift(4e-3), drift(2e-3)
    assert d2 < 1e-6
    assert 10.0 < d1 / d2 < 24.0


def test_gravity_holds_arm_at_rest():
    q = np.array([0.3, 0.4, 0.8])
    plant = Plant(q=q.copy())
    plant.advance(spherical.gravity(q), 0.5)
    np.testing.assert_allclose(plant.q, q, atol=1e-9)
    assert GRAVITY > 0


@given(st.floats(-0.9, 0.9), st.floats(-0.9, 0.9), st.floats(0.5, 1.0))
@example(0.0, 2.884736331707586e-09, 1.0)  # over the base: asin lost the 3 nm offset
def test_joints_for_inverts_forward(x, y, z):
    xyz = np.array([x, y, z])
    if np.linalg.norm(xyz - [0, 0, DEFAULT_ARM.base_height]) < 0.3:
        return
    # metres, absolute: near the vertical axis the angles are ill-conditioned (~1e-10 m)
    np.testing.assert_allclose(spherical.forward(joints_for(xyz)), xyz, rtol=0, atol=1e-9)


lengths3 = np.array([1.0, 2.0, 3.0])


@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3))
def test_planar_jacobian_and_mass(a, b, c):
    q = np.array([a, b, c])
    np.testing.assert_allclose(
        planar.jacobian(lengths3, q),
        num_jacobian(lambda qq: planar.forward(lengths3, qq), q),
        atol=1e-6,
    )
    m = planar.mass_matrix(lengths3, 2.0, q)
    np.testing.assert_allclose(m, m.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(m) > 0)


@settings(max_examples=10, deadline=None)
@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3), rates, rates, rates)
def test_planar_kinetic_energy_by_links(a, b, c, d, e, f):
    q, qd = np.array([a, b, c]), np.array([d, e, f])
    ke = 0.5 * qd @ planar.mass_matrix(lengths3, 1.5, q) @ qd
    by_links = planar.kinetic_energy_by_links(lengths3, 1.5, q, qd, samples=300)
    assert abs(ke - by_links) <= 1e-4 * max(1.0, ke)


def test_plant_scalar_rate_equals_the_matrix_dynamics():
    """The integrator's closed-form rate ≡ M⁻¹(τ + Jᵀ F_wall + stops − C q̇ − g − friction)."""
    from impctl.reference import scenarios
    from impctl.reference.plant import Plant

    rng = np.random.default_rng(0)
    for wall in (None, scenarios.contact().wall):
        plant = Plant(wall=wall)
        for _ in range(500):
            y = np.concatenate([rng.uniform([-3.2, -1.3, 0.2], [3.2, 1.5, 1.3]),
                                rng.normal(0, 2, 3)])
            tau = rng.normal(0, 30, 3)
            np.testing.assert_allclose(plant._rate(tuple(y), tuple(tau)),
                                       plant.derivative(y, tau), rtol=1e-12, atol=1e-9)


def test_a_plant_given_a_new_wall_or_arm_integrates_with_it():
    """The unrolled rate function follows the plant's wall, arm and stops when they are
    replaced after construction (it is built from them), the same as a plant built so."""
    from dataclasses import replace

    from impctl.reference import scenarios
    from impctl.reference.params import DEFAULT_ARM
    from impctl.reference.plant import Plant

    y, tau = (0.1, 0.3, 0.8, 0.2, -0.1, 0.3), (1.0, -2.0, 3.0)
    wall = scenarios.contact().wall
    heavier = replace(DEFAULT_ARM, payload_mass=DEFAULT_ARM.payload_mass + 1.0)
    for attr, value in (("wall", wall), ("arm", heavier), ("stop_stiffness", (1e3, 1e3, 1e4))):
        later = Plant()
        setattr(later, attr, value)
        assert later._rate(y, tau) == Plant(**{attr: value})._rate(y, tau)
        np.testing.assert_allclose(later._rate(y, tau), later.derivative(np.array(y), tau),
                                   rtol=1e-12, atol=1e-9)


def test_plant_advance_is_the_plain_rk4_loop_bit_for_bit():
    """``advance`` (the rate written out with its parameters bound, RK4 unrolled) gives the
    same bits as the plain loop over ``_rate``, in free space, on the wall, past the stops."""
    from impctl.reference import scenarios
    from impctl.reference.plant import Plant

    rng = np.random.default_rng(1)
    for wall in (None, scenarios.contact().wall):
        for _ in range(300):
            q = rng.uniform([-4.0, -2.0, 0.0], [4.0, 2.0, 1.6])
            qd = rng.normal(0, 2, 3)
            tau = rng.normal(0, 30, 3)
            dur = float(rng.choice([0.5e-3, 0.37e-3, 2.1e-3]))
            fast, ref = Plant(wall=wall, q=q.copy(), qd=qd.copy()), Plant(wall=wall, q=q.copy(),
                                                                           qd=qd.copy())
            fast.advance(tau, dur)
            ref.advance_reference(tau, dur)
            assert fast.q.tobytes() == ref.q.tobytes() and fast.qd.tobytes() == ref.qd.tobytes()
