"""The enhanced quarter car assembled: generalized forces, their Jacobians, the continuous model.

This module is the single place where the force elements meet the kinematics:

* :func:`generalized_forces` evaluates q = q_i + q_a (eqs. 18-46) without the brake, and the
  Jacobians ∂q_a/∂y, ∂q_a/∂z of eqs. 67-70 from each element's dF/du;
* :func:`rhs` is the continuous-time model ẋ = f(x) for reference solvers, with the brake's
  exact sticking torque (docs/model.md §5);
* :func:`output_signals` derives the named signals (tire forces, slip, ...) from a state;
* :func:`static_equilibrium` finds the numerical rest position (docs/model.md §2);
* :func:`rhs_jacobian` differentiates :func:`rhs` numerically (:mod:`qcar_gym.model.jacobian`).

State x = [y, z, s] as in :mod:`qcar_gym.model.layout`; the brake enters through the direction
b = ∂ω/∂z = e_βW - e_βK (eq. 45), handled by :func:`brake_direction_response` and the integrators.
"""

from __future__ import annotations

from typing import TypeAlias

import numpy as np

from qcar_gym.model import layout as L
from qcar_gym.model.brake import brake_torque, static_brake_torque
from qcar_gym.model.compiled import FloatArray, njit
from qcar_gym.model.jacobian import difference_jacobian, relative_steps
from qcar_gym.model.kinematics import knuckle_point, mass_matrix
from qcar_gym.model.linalg import solve_6x2_in_place
from qcar_gym.model.road import road_height
from qcar_gym.model.suspension import (
    bush_forces,
    damper_extension,
    damper_state_rate,
    spring_element,
    top_mount_tension,
)
from qcar_gym.model.tire import (
    braking_slip,
    dynamic_radius,
    longitudinal_force,
    peak_braking_slip,
    rolling_resistance_torque,
    vertical_force,
)

#: Plausibility bounds: a state outside them has diverged, whatever the method (a bush cannot
#: stretch 0.2 m, the knuckle cannot turn 1.5 rad).
_MAX_BUSH_DISPLACEMENT = 0.2  # [m]
_MAX_KNUCKLE_ANGLE = 1.5  # [rad]
_MAX_SPEED = 1.0e3  # [m/s] and [rad/s]

#: What :func:`generalized_forces` returns besides q: ``(fx, fz, k_slip, r_dyn, r_static,
#: x_road, vx, road_z, mu, wheel_lever)`` (units in its docstring).
#: A 6-vector over the generalized coordinates held on the stack (no allocation in a kernel).
Vector6: TypeAlias = tuple[float, float, float, float, float, float]
TireQuantities: TypeAlias = tuple[
    float, float, float, float, float, float, float, float, float, float
]


@njit(cache=True)
def surface_mu(params: FloatArray, x_road: float) -> float:
    """Road friction μ_n at the road position ``x_road`` [m] (a μ-jump at P_MU_JUMP_X, §4)."""
    if x_road >= params[L.P_MU_JUMP_X]:
        return float(params[L.P_MU_AFTER_JUMP])
    return float(params[L.P_MU])


@njit(cache=True)
def _add_outer(mat: FloatArray, a: Vector6, b: Vector6, scale: float) -> None:
    """mat += scale · a bᵀ, skipping the zero entries of ``a`` (6-vectors as tuples)."""
    for i in range(L.N_COORDINATES):
        if a[i] != 0.0:
            for j in range(L.N_COORDINATES):
                mat[i, j] += scale * a[i] * b[j]


@njit(cache=True)
def _add_element(
    q: FloatArray,
    jac_y: FloatArray,
    gradient: tuple[float, float, float],
    idx: tuple[int, int, int],
    force: float,
    stiffness: float,
) -> None:
    """Add an element acting along u with ∂u/∂y = gradient on the entries ``idx`` (eqs. 21, 70)."""
    for a in range(3):
        q[idx[a]] += gradient[a] * force
        for b in range(3):
            jac_y[idx[a], idx[b]] += gradient[a] * gradient[b] * stiffness


@njit(cache=True)
def _wheel_jacobians(drx: float, drz: float) -> tuple[Vector6, Vector6]:
    """J_Rx, J_Rz of the wheel centre (eq. 39) in layout's coordinate order (u_C, w_C, u_B,
    w_B, β_K, β_W), as tuples: values on the stack, no allocation in a step."""
    return (1.0, 0.0, 1.0, 0.0, drx, 0.0), (0.0, 1.0, 0.0, 1.0, drz, 0.0)


#: What :func:`_tire_contact` returns: x_road [m], v_x [m/s], road height [m] and slope [-],
#: F_z [N] with ∂F_z/∂deflection [N/m] and ∂F_z/∂rate [Ns/m], r_S, r_D [m], μ [-].
ContactQuantities: TypeAlias = tuple[
    float, float, float, float, float, float, float, float, float, float
]


@njit(cache=True)
def _tire_contact(
    params: FloatArray,
    road: FloatArray,
    x: FloatArray,
    rx: float,
    rz: float,
    drx: float,
    drz: float,
) -> ContactQuantities:
    """The tire's contact with the road for the wheel centre R (rx, rz relative to C, and
    their β_K derivatives): position and speed, vertical force, radii and friction
    (eqs. 36-37, docs/model.md §3-4); the part of :func:`generalized_forces` the slip needs."""
    y = x[: L.N_COORDINATES]
    z = x[L.X_SPEED : L.X_SPEED + L.N_COORDINATES]
    jr_x, jr_z = _wheel_jacobians(drx, drz)
    x_road = y[L.X_CHASSIS_X] + rx
    z_wheel = params[L.P_CHASSIS_HEIGHT] + y[L.X_CHASSIS_Z] + rz
    vx = 0.0
    vz = 0.0
    for i in range(L.N_COORDINATES):
        vx += jr_x[i] * z[i]
        vz += jr_z[i] * z[i]
    road_z, road_slope = road_height(road, x_road)
    deflection = params[L.P_TIRE_RADIUS] - (z_wheel - road_z)
    deflection_rate = -vz + road_slope * vx
    fz, dfz_dd, dfz_dr = vertical_force(params, deflection, deflection_rate)
    r_static, r_dyn = dynamic_radius(params, deflection)
    mu = surface_mu(params, x_road)
    return x_road, vx, road_z, road_slope, fz, dfz_dd, dfz_dr, r_static, r_dyn, mu


@njit(cache=True)
def tire_contact(params: FloatArray, road: FloatArray, x: FloatArray) -> ContactQuantities:
    """:func:`_tire_contact` at the state ``x``: x_road [m], v_x [m/s], road height [m] and
    slope, F_z [N] and its derivatives, r_S, r_D [m], μ — the same numbers
    :func:`generalized_forces` uses, without the other force elements (for the slip)."""
    rx, rz, drx, drz = knuckle_point(
        params, x[: L.N_COORDINATES], params[L.P_BR_X], params[L.P_BR_Z]
    )
    return _tire_contact(params, road, x, rx, rz, drx, drz)


@njit(cache=True)
def generalized_forces(
    params: FloatArray,
    road: FloatArray,
    x: FloatArray,
    drive_torque: float,
    q: FloatArray,
    jac_y: FloatArray,
    jac_z: FloatArray,
    with_jacobians: bool,
) -> TireQuantities:
    """Generalized forces q(y, z, s) [N, Nm] of everything but the brake, and ∂q_a/∂y, ∂q_a/∂z.

    Fills ``q`` (6) and, if ``with_jacobians``, ``jac_y`` and ``jac_z`` (6×6). Returns the tire
    quantities ``(fx, fz, k_slip, r_dyn, r_static, x_road, vx, road_z, mu, wheel_lever)`` where
    ``wheel_lever`` = ∂x_R/∂β_K [m/rad], the β_K entry of J_Rx (eq. 39).
    """
    y = x[: L.N_COORDINATES]
    z = x[L.X_SPEED : L.X_SPEED + L.N_COORDINATES]
    s = x[L.X_DAMPER]
    g = params[L.P_GRAVITY]
    m_c = params[L.P_CHASSIS_MASS]
    m_k = params[L.P_KNUCKLE_MASS]
    m_w = params[L.P_WHEEL_MASS]
    beta_rate = z[L.X_KNUCKLE_ANGLE]
    q[:] = 0.0
    jac_y[:, :] = 0.0
    jac_z[:, :] = 0.0

    # weight and inertia forces q_i (eqs. 19-20): centrifugal m β̇² A r_B· and gravity
    q[L.X_CHASSIS_Z] -= m_c * g
    kx, kz, dkx, dkz = knuckle_point(params, y, params[L.P_BK_X], params[L.P_BK_Z])
    rx, rz, drx, drz = knuckle_point(params, y, params[L.P_BR_X], params[L.P_BR_Z])
    for mass, px, pz, dpx, dpz in ((m_k, kx, kz, dkx, dkz), (m_w, rx, rz, drx, drz)):
        fix = mass * beta_rate * beta_rate * (px - params[L.P_CB_X] - y[L.X_BUSH_X])
        fiz = mass * beta_rate * beta_rate * (pz - params[L.P_CB_Z] - y[L.X_BUSH_Z]) - mass * g
        q[L.X_CHASSIS_X] += fix
        q[L.X_CHASSIS_Z] += fiz
        q[L.X_BUSH_X] += fix
        q[L.X_BUSH_Z] += fiz
        q[L.X_KNUCKLE_ANGLE] += dpx * fix + dpz * fiz

    # bush (eqs. 22-23)
    fbx, fbz, kbx, kbz = bush_forces(
        params, y[L.X_BUSH_X], y[L.X_BUSH_Z], z[L.X_BUSH_X], z[L.X_BUSH_Z]
    )
    q[L.X_BUSH_X] += fbx
    q[L.X_BUSH_Z] += fbz
    jac_y[L.X_BUSH_X, L.X_BUSH_X] += kbx
    jac_y[L.X_BUSH_Z, L.X_BUSH_Z] += kbz
    jac_z[L.X_BUSH_X, L.X_BUSH_X] -= params[L.P_BUSH_DAMPING_X]
    jac_z[L.X_BUSH_Z, L.X_BUSH_Z] -= params[L.P_BUSH_DAMPING_Z]

    axle = (L.X_BUSH_X, L.X_BUSH_Z, L.X_KNUCKLE_ANGLE)
    # coil spring with stops (eqs. 24-32)
    _, fs, ks, g1, g2, g3 = spring_element(params, y)
    _add_element(q, jac_y, (g1, g2, g3), axle, fs, ks)
    # damper top mount (eqs. 33-35): transmits the top-mount tension, which shortens the element
    u_d, g1, g2, g3 = damper_extension(params, y)
    tension, kt = top_mount_tension(params, u_d - s)
    _add_element(q, jac_y, (g1, g2, g3), axle, -tension, -kt)

    # tire (eqs. 36-40): forces at the wheel centre R, torque T_T = -r_S F_x on the wheel
    jr_x, jr_z = _wheel_jacobians(drx, drz)
    contact = _tire_contact(params, road, x, rx, rz, drx, drz)
    x_road, vx, road_z, road_slope, fz, dfz_dd, dfz_dr, r_static, r_dyn, mu = contact
    omega = z[L.X_WHEEL_ANGLE]
    fx, k_slip = longitudinal_force(params, vx, omega, r_dyn, fz, mu)
    t_roll, dt_roll = rolling_resistance_torque(params, fz, r_static, omega, r_dyn)
    for i in range(L.N_COORDINATES):
        q[i] += jr_x[i] * fx + jr_z[i] * fz
    q[L.X_WHEEL_ANGLE] += -r_static * fx + t_roll + drive_torque  # eqs. 38, 42

    if with_jacobians:
        # vertical: u = deflection, ∂u/∂y = -J_Rz + ξ' J_Rx (eq. 70)
        grad_defl = (
            road_slope * jr_x[0] - jr_z[0],
            road_slope * jr_x[1] - jr_z[1],
            road_slope * jr_x[2] - jr_z[2],
            road_slope * jr_x[3] - jr_z[3],
            road_slope * jr_x[4] - jr_z[4],
            road_slope * jr_x[5] - jr_z[5],
        )
        _add_outer(jac_y, jr_z, grad_defl, dfz_dd)
        _add_outer(jac_z, jr_z, grad_defl, dfz_dr)
        # longitudinal: F_x = -k (ẋ_R - r_D Ω) with the global derivative k = f_G / v*
        force_dir = (jr_x[0], jr_x[1], jr_x[2], jr_x[3], jr_x[4], jr_x[5] - r_static)
        slip_dir = (jr_x[0], jr_x[1], jr_x[2], jr_x[3], jr_x[4], jr_x[5] - r_dyn)
        _add_outer(jac_z, force_dir, slip_dir, -k_slip)
        jac_z[L.X_WHEEL_ANGLE, L.X_WHEEL_ANGLE] += dt_roll
    return fx, fz, k_slip, r_dyn, r_static, x_road, vx, road_z, mu, drx


@njit(cache=True)
def brake_direction_response(
    matrix: FloatArray, q: FloatArray, response: FloatArray
) -> tuple[float, float]:
    """Solve ``matrix`` [r_q, r_b] = [q, b] in place for b = e_βW - e_βK; return (bᵀr_q, bᵀr_b).

    ``matrix`` (6×6) is destroyed; ``response`` (6×2) receives r_q and r_b. With the mass matrix
    these are the ω-accelerations without brake and per unit brake torque (docs/model.md §5).
    """
    for i in range(L.N_COORDINATES):
        response[i, 0] = q[i]
        response[i, 1] = 0.0
    response[L.X_WHEEL_ANGLE, 1] = 1.0
    response[L.X_KNUCKLE_ANGLE, 1] = -1.0
    solve_6x2_in_place(matrix, response)
    free = response[L.X_WHEEL_ANGLE, 0] - response[L.X_KNUCKLE_ANGLE, 0]
    per_torque = response[L.X_WHEEL_ANGLE, 1] - response[L.X_KNUCKLE_ANGLE, 1]
    return free, per_torque


@njit(cache=True)
def relative_wheel_speed(x: FloatArray) -> float:
    """ω = β̇_W - β̇_K [rad/s], the brake's slip speed (eq. 44)."""
    return float(x[L.X_WHEEL_SPEED] - x[L.X_SPEED + L.X_KNUCKLE_ANGLE])


@njit(cache=True)
def _rhs_and_tire(
    params: FloatArray,
    road: FloatArray,
    x: FloatArray,
    drive_torque: float,
    brake_torque_max: float,
    dx: FloatArray,
) -> tuple[float, TireQuantities]:
    """:func:`rhs`, also returning the tire quantities of :func:`generalized_forces` at ``x``."""
    q = np.empty(L.N_COORDINATES)
    jac = np.empty((L.N_COORDINATES, L.N_COORDINATES))
    mass = np.empty((L.N_COORDINATES, L.N_COORDINATES))
    response = np.empty((L.N_COORDINATES, 2))
    tire = generalized_forces(params, road, x, drive_torque, q, jac, jac, False)
    mass_matrix(params, x[L.X_KNUCKLE_ANGLE], mass)
    free, per_torque = brake_direction_response(mass, q, response)
    omega = relative_wheel_speed(x)
    static = static_brake_torque(omega, free, per_torque, 0.0)
    torque, _ = brake_torque(static, omega, brake_torque_max, params[L.P_BRAKE_DAMPING])
    for i in range(L.N_COORDINATES):
        dx[i] = x[L.X_SPEED + i]
        dx[L.X_SPEED + i] = response[i, 0] + response[i, 1] * torque
    dx[L.X_DAMPER], _ = damper_state_rate(params, x[: L.N_COORDINATES], x[L.X_DAMPER])
    return torque, tire


@njit(cache=True)
def rhs(
    params: FloatArray,
    road: FloatArray,
    x: FloatArray,
    drive_torque: float,
    brake_torque_max: float,
    dx: FloatArray,
) -> float:
    """Continuous model ẋ = f(x) into ``dx``; returns the brake torque T_B [Nm] it applied.

    ẏ = z, M ż = q + b T_B, ṡ = g(y, s) (eqs. 48-52). T_B^st is the sticking torque that holds
    ω̇ = 0 (docs/model.md §5); T_B = clip(T_B^st - d_N ω, ±T_B^mx) (eq. 43).
    """
    torque, _ = _rhs_and_tire(params, road, x, drive_torque, brake_torque_max, dx)
    return torque


@njit(cache=True)
def state_is_plausible(x: FloatArray) -> bool:
    """False for a non-finite state or one outside the physical bounds (a diverged solution)."""
    for i in range(L.N_STATES):
        if not np.isfinite(x[i]):
            return False
    if abs(x[L.X_BUSH_X]) > _MAX_BUSH_DISPLACEMENT or abs(x[L.X_BUSH_Z]) > _MAX_BUSH_DISPLACEMENT:
        return False
    if abs(x[L.X_KNUCKLE_ANGLE]) > _MAX_KNUCKLE_ANGLE:
        return False
    for i in range(L.X_SPEED, L.X_SPEED + L.N_COORDINATES):
        if abs(x[i]) > _MAX_SPEED:
            return False
    return True


#: Names of the rows filled by :func:`output_signals`, in order (units in the docstring).
SIGNAL_NAMES = (
    "v",
    "x",
    "omega_w",
    "w_c",
    "u_b",
    "w_b",
    "beta_k",
    "s_damper",
    "fx",
    "fz",
    "t_b",
    "slip",
    "slip_target",
    "t_d",
    "t_b_max",
    "road_z",
    "mu",
    "spring_deflection",
    "spring_force",
    "damper_force",
    "wheel_circumferential_speed",
)
N_SIGNALS = len(SIGNAL_NAMES)


@njit(cache=True)
def output_signals(
    params: FloatArray,
    road: FloatArray,
    x: FloatArray,
    drive_torque: float,
    brake_torque_max: float,
    out: FloatArray,
) -> None:
    """Fill ``out`` (N_SIGNALS) with the signals of state ``x``, in the order of SIGNAL_NAMES.

    v, x [m/s, m]: chassis speed and distance; omega_w [rad/s]; w_c, u_b, w_b [m], beta_k [rad],
    s_damper [m]; fx, fz [N] tire forces; t_b [Nm] the continuous model's brake torque; slip λ and
    slip_target λ* [-] (docs/model.md §4); t_d, t_b_max [Nm] inputs; road_z [m]; mu [-]; spring
    deflection u_S [m] (< 0 compressed) and force [N]; damper (top-mount) tension [N];
    wheel circumferential speed r_D Ω [m/s].
    """
    dx = np.empty(L.N_STATES)
    torque, tire = _rhs_and_tire(params, road, x, drive_torque, brake_torque_max, dx)
    fx, fz, _, r_dyn, _, _, vx, road_z, mu, _ = tire
    y = x[: L.N_COORDINATES]
    u_s, f_s, _, _, _, _ = spring_element(params, y)
    u_d, _, _, _ = damper_extension(params, y)
    tension, _ = top_mount_tension(params, u_d - x[L.X_DAMPER])
    omega = x[L.X_WHEEL_SPEED]
    out[0] = x[L.X_VEHICLE_SPEED]
    out[1] = x[L.X_CHASSIS_X]
    out[2] = omega
    out[3] = x[L.X_CHASSIS_Z]
    out[4] = x[L.X_BUSH_X]
    out[5] = x[L.X_BUSH_Z]
    out[6] = x[L.X_KNUCKLE_ANGLE]
    out[7] = x[L.X_DAMPER]
    out[8] = fx
    out[9] = fz
    out[10] = torque
    out[11] = braking_slip(vx, omega, r_dyn)
    out[12] = peak_braking_slip(params, max(fz, 1.0), mu)
    out[13] = drive_torque
    out[14] = brake_torque_max
    out[15] = road_z
    out[16] = mu
    out[17] = u_s
    out[18] = f_s
    out[19] = tension
    out[20] = r_dyn * omega


#: The unknowns (w_C, u_B, w_B, β_K) of :func:`static_equilibrium` and their finite-difference
#: steps [m, m, m, rad].
_EQUILIBRIUM_UNKNOWNS = (L.X_CHASSIS_Z, L.X_BUSH_X, L.X_BUSH_Z, L.X_KNUCKLE_ANGLE)
_EQUILIBRIUM_STEPS = (1e-6, 1e-7, 1e-8, 1e-6)
_EquilibriumArgs: TypeAlias = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]


@njit(cache=True)
def _equilibrium_residual(values: FloatArray, args: _EquilibriumArgs, out: FloatArray) -> None:
    """Residual q at rest [N, Nm] of the unknowns set to ``values``, into ``out`` (4).

    ``args`` = (params, road, x, q, jac): ``x`` (13) receives the unknowns and the unloaded
    damper state s = u and keeps them; ``q`` (6) and ``jac`` (6×6) are work arrays.
    """
    params, road, x, q, jac = args
    for i in range(len(_EQUILIBRIUM_UNKNOWNS)):
        x[_EQUILIBRIUM_UNKNOWNS[i]] = values[i]
    x[L.X_DAMPER] = damper_extension(params, x[: L.N_COORDINATES])[0]
    generalized_forces(params, road, x, 0.0, q, jac, jac, False)
    for i in range(len(_EQUILIBRIUM_UNKNOWNS)):
        out[i] = q[_EQUILIBRIUM_UNKNOWNS[i]]


_equilibrium_difference = difference_jacobian(_equilibrium_residual)


@njit(cache=True)
def _equilibrium_jacobian(
    values: FloatArray,
    args: _EquilibriumArgs,
    steps: FloatArray,
    residual: FloatArray,
    out: FloatArray,
) -> None:
    """Forward-difference ∂q/∂(unknowns) (4×4) at ``values`` with ``residual`` = q there."""
    _equilibrium_difference(values, args, steps, residual, False, out)


@njit(cache=True)
def _equilibrium_newton(
    values: FloatArray, args: _EquilibriumArgs, steps: FloatArray, residual: FloatArray
) -> bool:
    """Newton's method on :func:`_equilibrium_residual` from ``values`` (updated in place),
    with forward-difference Jacobians and LAPACK's solve (``np.linalg.solve``, as numpy's);
    True once every step is below 1e-6 of its finite-difference step (a NaN step never is),
    False after 50 iterations. ``residual`` receives q at the last iterate but one."""
    n = values.shape[0]
    jacobian = np.empty((n, n))
    for _ in range(50):
        _equilibrium_residual(values, args, residual)
        _equilibrium_jacobian(values, args, steps, residual, jacobian)
        if not (np.all(np.isfinite(residual)) and np.all(np.isfinite(jacobian))):
            return False  # numba's solve refuses them; numpy's gave NaN steps: no convergence
        step = np.linalg.solve(jacobian, -residual)
        converged = True
        for i in range(n):
            values[i] = values[i] + step[i]
            if not abs(step[i] / steps[i]) < 1e-6:
                converged = False
        if converged:
            return True
    return False


def static_equilibrium(params: FloatArray, road: FloatArray, speed: float = 0.0) -> FloatArray:
    """State at rest on the road under gravity, rolling freely at ``speed`` [m/s].

    See docs/model.md §2.5.

    Solves q(y, 0, s) = 0 for (w_C, u_B, w_B, β_K) by Newton's method with a finite-difference
    Jacobian (forward steps :data:`_EQUILIBRIUM_STEPS`), with u_C = β_W = 0, the damper unloaded
    (s = u, F_T = 0) and the tire at its static load; the wheel then turns at Ω = v / r_D, i.e.
    zero slip and no longitudinal force. ``RuntimeError`` if Newton does not converge in 50
    iterations (every step below 1e-6 of its finite-difference step) or meets a non-finite
    residual; ``numpy.linalg.LinAlgError`` for an exactly singular Jacobian.
    """
    n = len(_EQUILIBRIUM_UNKNOWNS)
    x = np.zeros(L.N_STATES)
    args = (params, road, x, np.empty(L.N_COORDINATES), np.empty((L.N_COORDINATES,) * 2))
    residual = np.empty(n)
    values = np.zeros(n)
    # start with the tire on the road: the chassis follows the road height under the wheel, so
    # that a dip deeper than the tire's static deflection does not start it off the ground
    values[0] = road_height(road, params[L.P_CB_X] + params[L.P_BR_X])[0]
    if not _equilibrium_newton(values, args, np.array(_EQUILIBRIUM_STEPS), residual):
        _equilibrium_residual(values, args, residual)
        raise RuntimeError(f"static equilibrium did not converge; residual {residual} N")
    _equilibrium_residual(values, args, residual)  # leaves x at the solution
    return free_rolling(params, road, x, speed)


def free_rolling(params: FloatArray, road: FloatArray, x: FloatArray, speed: float) -> FloatArray:
    """A copy of state ``x`` moving at ``speed`` [m/s] with the wheel rolling free (zero slip).

    Ω = v / r_D with the dynamic radius at the state's tire deflection, so F_x = 0.
    """
    x = np.array(x, dtype=float)
    x[L.X_SPEED : L.X_SPEED + L.N_COORDINATES] = 0.0
    q = np.empty(L.N_COORDINATES)
    jac = np.empty((L.N_COORDINATES, L.N_COORDINATES))
    r_dyn = generalized_forces(params, road, x, 0.0, q, jac, jac, False)[3]
    x[L.X_VEHICLE_SPEED] = speed
    x[L.X_WHEEL_SPEED] = speed / r_dyn
    return x


_RhsArgs: TypeAlias = tuple[FloatArray, FloatArray, float, float]


@njit(cache=True)
def _rhs_of_state(x: FloatArray, args: _RhsArgs, out: FloatArray) -> None:
    """:func:`rhs` at ``x`` into ``out`` with ``args`` = (params, road, T_D, T_B^mx)."""
    params, road, drive_torque, brake_torque_max = args
    rhs(params, road, x, drive_torque, brake_torque_max, out)


_rhs_difference = difference_jacobian(_rhs_of_state)


@njit(cache=True)
def rhs_jacobian(
    params: FloatArray,
    road: FloatArray,
    x: FloatArray,
    drive_torque: float,
    brake_torque_max: float,
    out: FloatArray,
    relative_step: float = 1e-7,
    central: bool = False,
) -> None:
    """∂f/∂x (13×13) of :func:`rhs` by finite differences with a fixed relative step.

    The step of column j is ``relative_step`` · max(|x_j|, 1e-3), fixed, never grown (docs/model.md
    §7: scipy's own estimate inflates the probe of a column with zero derivative, β_W for one,
    until the rhs sees inf). Forward differences by default (BDF reference, implicit Euler);
    ``central`` for central differences (the linearisation).
    """
    n = L.N_STATES
    args = (params, road, drive_torque, brake_torque_max)
    f0 = np.empty(n)
    steps = np.empty(n)
    if not central:
        rhs(params, road, x, drive_torque, brake_torque_max, f0)
    relative_steps(x, relative_step, 1e-3, steps)
    _rhs_difference(x, args, steps, f0, central, out)
