"""Rill's modified implicit Euler (paper §4.4-4.5), in the split and the joint form.

Both forms share, per step k → k+1 of size h:

1. the damper's internal state first, eq. 61;
2. the displacement prediction y_E = y_k + h z_k (eq. 62), where the applied forces and their
   Jacobians (eqs. 67-70, applied forces only) are evaluated with the new internal state;
3. the implicit mass matrix M_I = M(y_k) - h ∂q/∂z - h² ∂q/∂y (eq. 66) and
   z_{k+1} = z_k + h M_I⁻¹ q, y_{k+1} = y_k + h z_{k+1} (eq. 65);
4. the brake with its reconstructed static torque and global derivative (eq. 74, MODEL.md §5).

Split form: the wheel rotation is solved on its own first (eq. 60), then the 5×5 framework with
the new wheel speed, as the paper does. Joint form: the wheel joins the framework in one 6×6
solve over the paper's full y of eq. 1, so the tire's Jacobian couples wheel spin and chassis.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from qcar_gym.model import layout as L
from qcar_gym.model.brake import brake_torque, static_brake_torque
from qcar_gym.model.kinematics import mass_matrix
from qcar_gym.model.linalg import solve_in_place
from qcar_gym.model.quarter_car import (
    brake_direction_response,
    generalized_forces,
    relative_wheel_speed,
)
from qcar_gym.model.suspension import damper_state_update

N = L.N_COORDINATES


@njit(cache=True)
def _predict(params, x, h, x_pred):
    """Steps 1-2: new damper state (eq. 61) and predicted displacements y_E (eq. 62)."""
    for i in range(L.N_STATES):
        x_pred[i] = x[i]
    for i in range(N):
        x_pred[i] = x[i] + h * x[L.X_SPEED + i]
    x_pred[L.X_DAMPER] = damper_state_update(params, x[:N], x[L.X_DAMPER], h)


@njit(cache=True)
def _finish(x, dz, h, x_pred, x_new):
    """Step 3's update z_{k+1} = z_k + Δz, y_{k+1} = y_k + h z_{k+1} (eq. 65)."""
    for i in range(N):
        speed = x[L.X_SPEED + i] + dz[i]
        x_new[L.X_SPEED + i] = speed
        x_new[i] = x[i] + h * speed
    x_new[L.X_DAMPER] = x_pred[L.X_DAMPER]


@njit(cache=True)
def step_joint(
    params: np.ndarray,
    road: np.ndarray,
    x: np.ndarray,
    drive_torque: float,
    brake_torque_max: float,
    h: float,
    x_new: np.ndarray,
) -> float:
    """One joint-form step x_k → x_{k+1} into ``x_new``; returns the brake torque applied [Nm].

    The brake's static torque makes ω_{k+1} = 0 in the same 6×6 update (the response of ω to a
    brake torque comes from M_I⁻¹ b); its secant slope enters M_I as a rank-one term, solved
    by Sherman-Morrison on the same factorisation.
    """
    x_pred = np.empty(L.N_STATES)
    q = np.empty(N)
    jac_y = np.empty((N, N))
    jac_z = np.empty((N, N))
    implicit = np.empty((N, N))
    response = np.empty((N, 2))
    dz = np.empty(N)
    _predict(params, x, h, x_pred)
    generalized_forces(params, road, x_pred, drive_torque, q, jac_y, jac_z, True)
    mass_matrix(params, x[L.X_KNUCKLE_ANGLE], implicit)
    for i in range(N):
        for j in range(N):
            implicit[i, j] -= h * jac_z[i, j] + h * h * jac_y[i, j]  # eq. 66
    free, per_torque = brake_direction_response(implicit, q, response)
    omega = relative_wheel_speed(x)
    static = static_brake_torque(omega, free, per_torque, 1.0 / h)
    torque, slope = brake_torque(static, omega, brake_torque_max, params[L.P_BRAKE_DAMPING])
    # (M_I0 + α b bᵀ)⁻¹ (q + b T_B) with α = -h dT_B/dω (Sherman-Morrison)
    alpha = -h * slope
    b_dot = free + per_torque * torque
    correction = alpha * b_dot / (1.0 + alpha * per_torque)
    for i in range(N):
        dz[i] = h * (response[i, 0] + response[i, 1] * (torque - correction))
    _finish(x, dz, h, x_pred, x_new)
    # torque at the end of the step on the secant: T_B + dT_B/dω (ω_{k+1} - ω_k)
    return torque + slope * (relative_wheel_speed(x_new) - omega)


@njit(cache=True)
def step_split(
    params: np.ndarray,
    road: np.ndarray,
    x: np.ndarray,
    drive_torque: float,
    brake_torque_max: float,
    h: float,
    x_new: np.ndarray,
) -> float:
    """One split-form step (wheel by eq. 60, then the 5×5 framework); returns T_B applied [Nm]."""
    x_pred = np.empty(L.N_STATES)
    q = np.empty(N)
    jac_y = np.empty((N, N))
    jac_z = np.empty((N, N))
    mass = np.empty((N, N))
    rhs = np.empty((L.N_FRAMEWORK, 1))
    dz = np.empty(N)
    _predict(params, x, h, x_pred)
    # wheel, eq. 60, with the static torque that stops ω at the end of the step (MODEL.md §5)
    generalized_forces(params, road, x_pred, drive_torque, q, jac_y, jac_z, True)
    wheel = L.X_WHEEL_ANGLE
    inertia = params[L.P_WHEEL_INERTIA] - h * jac_z[wheel, wheel]
    omega = relative_wheel_speed(x)
    static = static_brake_torque(omega, q[wheel] / inertia, 1.0 / inertia, 1.0 / h)
    torque, slope = brake_torque(static, omega, brake_torque_max, params[L.P_BRAKE_DAMPING])
    dz[wheel] = h * (q[wheel] + torque) / (inertia - h * slope)
    applied = torque + slope * dz[wheel]  # the torque the implicit wheel update applied
    # framework, eq. 65, with the new wheel speed; the knuckle takes the brake reaction -T_B
    x_pred[L.X_WHEEL_SPEED] = x[L.X_WHEEL_SPEED] + dz[wheel]
    generalized_forces(params, road, x_pred, drive_torque, q, jac_y, jac_z, True)
    knuckle = L.X_KNUCKLE_ANGLE
    q[knuckle] -= applied
    jac_z[knuckle, knuckle] += slope  # ∂(-T_B)/∂β̇_K
    mass_matrix(params, x[knuckle], mass)
    frame = mass[: L.N_FRAMEWORK, : L.N_FRAMEWORK]
    for i in range(L.N_FRAMEWORK):
        rhs[i, 0] = q[i]
        for j in range(L.N_FRAMEWORK):
            frame[i, j] -= h * jac_z[i, j] + h * h * jac_y[i, j]  # eq. 66
    solve_in_place(frame, rhs)
    for i in range(L.N_FRAMEWORK):
        dz[i] = h * rhs[i, 0]
    _finish(x, dz, h, x_pred, x_new)
    return applied
