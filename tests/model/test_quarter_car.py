"""The assembled quarter car: static equilibrium, continuous model, linearisation.

docs/model.md §2, §3 and §9.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import fsolve

from qcar_gym import scenarios, simulate
from qcar_gym.linearization import linearize
from qcar_gym.model import layout as L
from qcar_gym.model.kinematics import mass_matrix
from qcar_gym.model.parameters import QuarterCarParameters
from qcar_gym.model.quarter_car import (
    SIGNAL_NAMES,
    generalized_forces,
    output_signals,
    rhs,
    rhs_jacobian,
    static_equilibrium,
)
from qcar_gym.model.road import flat_road

PARAMS = QuarterCarParameters().to_array()
FLAT = flat_road()
G = 9.81
M_V = 345.0  # m_C + m_K + m_W [kg]


def rotate(beta, r):
    c, s = np.cos(beta), np.sin(beta)
    return np.array([c * r[0] + s * r[1], -s * r[0] + c * r[1]])


def independent_statics():
    """Force and moment balance of chassis and knuckle + wheel, from Table I and docs/model.md §3.

    Unknowns (w_C, u_B, w_B, β_K); the damper is unloaded at rest, the bush and spring are in
    their linear ranges, the tire force is vertical at R. Newtonian statics, no Jourdain.
    """
    k_pt, r_pt, b_pt = np.array([0.05, -0.275]), np.array([0.0, -0.3]), np.array([0.4, -0.31])
    s_pt, p_pt = np.array([0.075, -0.25]), np.array([0.1, -0.05])
    length0 = np.linalg.norm(p_pt - s_pt)

    def moment(r, f):  # about +y in the x-z plane
        return r[1] * f[0] - r[0] * f[1]

    def residual(v):
        w_c, u_b, w_b, beta = v
        bush = b_pt + np.array([u_b, w_b])
        spring_seat = bush + rotate(beta, s_pt - b_pt)
        wheel = bush + rotate(beta, r_pt - b_pt)
        knuckle = bush + rotate(beta, k_pt - b_pt)
        length = np.linalg.norm(p_pt - spring_seat)
        e = (p_pt - spring_seat) / length  # from the knuckle seat towards the chassis seat
        f_spring = 3637.0 - 28.0e3 * (length - length0)
        f_tire = 220.0e3 * (0.315 - (0.6 + w_c + wheel[1]))
        f_bush = np.array([-1.0e6 * u_b, -28.0e6 * w_b])  # on the knuckle
        chassis = f_spring * e - f_bush + np.array([0.0, -300.0 * G])
        axle = -f_spring * e + f_bush + np.array([0.0, -45.0 * G + f_tire])
        torque = (
            moment(spring_seat - bush, -f_spring * e)
            + moment(knuckle - bush, np.array([0.0, -30.0 * G]))
            + moment(wheel - bush, np.array([0.0, -15.0 * G + f_tire]))
        )
        return [chassis[1], axle[0], axle[1], torque]

    return fsolve(residual, np.zeros(4), xtol=1e-14)


@pytest.fixture(scope="module")
def x0():
    return static_equilibrium(PARAMS, FLAT, 0.0)


# --- static equilibrium --------------------------------------------------------------------------


def test_equilibrium_agrees_with_independent_newtonian_statics(x0):
    w_c, u_b, w_b, beta = independent_statics()
    idx = [L.X_CHASSIS_Z, L.X_BUSH_X, L.X_BUSH_Z, L.X_KNUCKLE_ANGLE]
    np.testing.assert_allclose(x0[idx], [w_c, u_b, w_b, beta], rtol=1e-6, atol=1e-12)


def test_equilibrium_offsets_of_model_md_section_9(x0):
    """docs/model.md §9: u_B −0.46 mm, w_B −0.02 mm, β_K −2.3 mrad, w_C +0.6 mm.

    This implementation (and the independent statics above) gives β_K = −2.49 mrad and
    w_C = +0.63 mm; the ±10 % bands hold both (see the report on the −2.3 mrad figure).
    """
    assert x0[L.X_BUSH_X] * 1e3 == pytest.approx(-0.46, abs=0.01)
    assert x0[L.X_BUSH_Z] * 1e3 == pytest.approx(-0.02, abs=0.005)
    assert x0[L.X_KNUCKLE_ANGLE] * 1e3 == pytest.approx(-2.3, rel=0.1)
    assert x0[L.X_CHASSIS_Z] * 1e3 == pytest.approx(0.6, rel=0.1)
    # bush carries about (450, 640) N (docs/model.md §2)
    assert -1.0e6 * x0[L.X_BUSH_X] == pytest.approx(450.0, rel=0.03)
    assert -28.0e6 * x0[L.X_BUSH_Z] == pytest.approx(640.0, rel=0.03)


def test_equilibrium_tire_load_is_the_vehicle_weight(x0):
    q = np.empty(6)
    jac = np.empty((6, 6))
    fx, fz, *_ = generalized_forces(PARAMS, FLAT, x0, 0.0, q, jac, jac, False)
    assert fz == pytest.approx(M_V * G, rel=1e-10)  # 3384.45 N
    assert fx == 0.0
    assert np.abs(q).max() < 1e-8
    # the damper is unloaded (top-mount tension 0), hence inside its friction band
    out = np.empty(len(SIGNAL_NAMES))
    output_signals(PARAMS, FLAT, x0, 0.0, 0.0, out)
    assert abs(out[SIGNAL_NAMES.index("damper_force")]) < 1e-9
    assert out[SIGNAL_NAMES.index("fz")] == pytest.approx(M_V * G, rel=1e-10)


def test_equilibrium_rolling_has_zero_slip():
    x = static_equilibrium(PARAMS, FLAT, 25.0)
    q = np.empty(6)
    jac = np.empty((6, 6))
    fx, *_ = generalized_forces(PARAMS, FLAT, x, 0.0, q, jac, jac, False)
    assert abs(fx) < 1e-9
    assert x[L.X_VEHICLE_SPEED] == 25.0
    assert x[L.X_WHEEL_SPEED] * 0.300 == pytest.approx(25.0, rel=0.05)  # r_D ≈ r_S ≈ 0.30 m


def test_rest_on_flat_road_stays_at_rest_for_10_s():
    """ACCEPTANCE: from x0, no torques, flat road: 10 s of modified Euler move nothing."""
    scenario = scenarios.reference_manoeuvre(
        road="flat", v0=0.0, drive_torque=None, brake_torque=None, t_end=10.0
    )
    trajectory = simulate(scenario, 0.002, "modified_euler")
    drift = np.abs(trajectory.states - np.asarray(scenario.x0)).max(axis=0)
    assert drift[: L.N_COORDINATES].max() <= 1e-6  # m or rad
    assert drift[L.X_DAMPER] <= 1e-6
    assert np.abs(trajectory["omega_w"]).max() <= 1e-9  # the wheel stays at rest
    assert np.abs(trajectory["v"]).max() <= 1e-9
    assert np.abs(trajectory["x"]).max() <= 1e-9


# --- continuous model -----------------------------------------------------------------------------


def rolling_state(speed=20.0, omega_rel=0.0):
    x = static_equilibrium(PARAMS, FLAT, speed)
    x[L.X_SPEED + L.X_KNUCKLE_ANGLE] = 0.3
    x[L.X_WHEEL_SPEED] = 0.3 + omega_rel
    return x


def test_rhs_is_the_equation_of_motion_with_the_brake_on_wheel_and_knuckle():
    """M ż = q + b T_B with b = e_βW − e_βK (eqs. 45, 48-52); ẏ = z."""
    x = rolling_state(omega_rel=40.0)
    dx = np.empty(L.N_STATES)
    torque = rhs(PARAMS, FLAT, x, 100.0, 800.0, dx)
    assert torque == -800.0  # slipping forward: full torque, opposing
    q = np.empty(6)
    jac = np.empty((6, 6))
    generalized_forces(PARAMS, FLAT, x, 100.0, q, jac, jac, False)
    m = np.empty((6, 6))
    mass_matrix(PARAMS, x[L.X_KNUCKLE_ANGLE], m)
    b = np.zeros(6)
    b[L.X_WHEEL_ANGLE], b[L.X_KNUCKLE_ANGLE] = 1.0, -1.0
    np.testing.assert_allclose(m @ dx[6:12], q + b * torque, rtol=1e-10, atol=1e-8)
    np.testing.assert_array_equal(dx[:6], x[6:12])


def test_rhs_brake_sticks_with_exact_holding_torque():
    """A locked wheel (ω = 0) with enough T_B^mx keeps ω̇ = 0, |T_B| < T_B^mx (docs/model.md §5)."""
    x = rolling_state(speed=10.0, omega_rel=0.0)
    x[L.X_WHEEL_SPEED] = x[L.X_SPEED + L.X_KNUCKLE_ANGLE]  # wheel locked to the knuckle
    dx = np.empty(L.N_STATES)
    torque = rhs(PARAMS, FLAT, x, 0.0, 5000.0, dx)
    assert abs(torque) < 5000.0
    assert dx[L.X_WHEEL_SPEED] - dx[L.X_SPEED + L.X_KNUCKLE_ANGLE] == pytest.approx(0.0, abs=1e-9)
    # the sliding tire pulls the wheel forward; the brake holds it back
    assert torque < 0.0
    # with too little torque available the wheel is driven back into rotation
    torque = rhs(PARAMS, FLAT, x, 0.0, 0.5 * abs(torque), dx)
    assert dx[L.X_WHEEL_SPEED] - dx[L.X_SPEED + L.X_KNUCKLE_ANGLE] > 0.0


def test_rhs_jacobian_matches_central_differences():
    x = rolling_state(omega_rel=0.0)
    x[L.X_DAMPER] -= 2e-3  # damper sliding in rebound: away from the friction kink
    out = np.empty((L.N_STATES, L.N_STATES))
    rhs_jacobian(PARAMS, FLAT, x, 0.0, 0.0, out)
    ref = np.empty_like(out)
    f_plus, f_minus = np.empty(L.N_STATES), np.empty(L.N_STATES)
    for j in range(L.N_STATES):
        step = 1e-6 * max(abs(x[j]), 1e-3)
        probe = x.copy()
        probe[j] += step
        rhs(PARAMS, FLAT, probe, 0.0, 0.0, f_plus)
        probe[j] -= 2 * step
        rhs(PARAMS, FLAT, probe, 0.0, 0.0, f_minus)
        ref[:, j] = (f_plus - f_minus) / (2 * step)
    scale = np.abs(ref).max(axis=1, keepdims=True) + 1e-12
    np.testing.assert_allclose(out / scale, ref / scale, atol=1e-4)


# --- linearisation (docs/model.md §9) -------------------------------------------------------------


@pytest.fixture(scope="module")
def sliding():
    return linearize(QuarterCarParameters().with_damper_friction(0.0), 30.0)


@pytest.fixture(scope="module")
def stuck():
    return linearize(QuarterCarParameters(), 30.0)  # F_F^mx = 50 N: at rest the damper sticks


def test_body_mode(sliding):
    body = sliding.mode("body")
    assert body.frequency == pytest.approx(1.2, abs=0.05)
    assert body.damping_ratio == pytest.approx(0.28, abs=0.02)


def test_body_mode_matches_the_ride_rate_estimate(sliding):
    """Sprung mass on the spring (at motion ratio 0.825) in series with the tire."""
    ride_rate = 1.0 / (1.0 / (28.0e3 * 0.825**2) + 1.0 / 220.0e3)
    expected = np.sqrt(ride_rate / 300.0) / (2 * np.pi)  # 1.216 Hz
    assert sliding.mode("body").frequency == pytest.approx(expected, rel=0.02)


def test_wheel_hop_mode(sliding):
    hop = sliding.mode("wheel hop")
    assert hop.frequency == pytest.approx(12.0, abs=0.5)
    assert hop.damping_ratio == pytest.approx(0.2, abs=0.02)


def test_bush_modes_and_stiff_ratio(sliding):
    assert sliding.mode("bush x").frequency == pytest.approx(23.0, abs=0.5)
    assert sliding.mode("bush z").frequency == pytest.approx(236.0, abs=2.0)
    assert sliding.stiff_ratio == pytest.approx(194.0, abs=3.0)  # paper: about 200


def test_stuck_damper_stiffens_the_body_mode(stuck):
    """docs/model.md §9: ≈ 2.9 Hz, almost undamped: the top mount (200 kN/m) joins the spring."""
    body = stuck.mode("body")
    assert body.frequency == pytest.approx(2.9, abs=0.1)
    assert body.damping_ratio < 0.02
    ride_rate = 1.0 / (1.0 / (28.0e3 * 0.825**2 + 200.0e3 * 0.94**2) + 1.0 / 220.0e3)
    assert body.frequency == pytest.approx(np.sqrt(ride_rate / 300.0) / (2 * np.pi), rel=0.05)


def test_all_modes_are_stable(sliding, stuck):
    for lin in (sliding, stuck):
        for mode in lin.modes:
            assert mode.eigenvalue.real <= 1e-9


def _equilibrium_by_numpy(params, road):
    """The Newton iteration of static_equilibrium written with numpy's solve (its former form)."""
    from qcar_gym.model.quarter_car import (
        _EQUILIBRIUM_STEPS,
        _EQUILIBRIUM_UNKNOWNS,
        _equilibrium_jacobian,
        _equilibrium_residual,
        free_rolling,
    )
    from qcar_gym.model.road import road_height

    n = len(_EQUILIBRIUM_UNKNOWNS)
    x = np.zeros(L.N_STATES)
    args = (params, road, x, np.empty(L.N_COORDINATES), np.empty((L.N_COORDINATES,) * 2))
    steps = np.array(_EQUILIBRIUM_STEPS)
    residual, jacobian, values = np.empty(n), np.empty((n, n)), np.zeros(n)
    values[0] = road_height(road, params[L.P_CB_X] + params[L.P_BR_X])[0]
    for _ in range(50):
        _equilibrium_residual(values, args, residual)
        _equilibrium_jacobian(values, args, steps, residual, jacobian)
        step = np.linalg.solve(jacobian, -residual)
        values = values + step
        if np.max(np.abs(step / steps)) < 1e-6:
            break
    _equilibrium_residual(values, args, residual)
    return free_rolling(params, road, x, 0.0)


@pytest.mark.parametrize("road_class", ["A", "B", "C", "D"])
def test_static_equilibrium_is_the_numpy_newton_iteration_bit_for_bit(road_class):
    from qcar_gym.model.road import iso8608_road

    base = QuarterCarParameters()
    for seed in range(5):
        road = iso8608_road(road_class, seed, length=100.0, dx=0.05)
        params = base.with_surface(0.1 + 0.3 * seed).to_array()
        assert static_equilibrium(params, road).tobytes() == (
            _equilibrium_by_numpy(params, road).tobytes()
        )


def test_static_equilibrium_with_a_nan_parameter_does_not_converge():
    params = PARAMS.copy()
    params[L.P_CHASSIS_MASS] = np.nan
    with pytest.raises(RuntimeError, match="did not converge"):
        static_equilibrium(params, FLAT)
