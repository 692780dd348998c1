"""Fixed-step integration loop over a whole input history, compiled, one loop for every method."""

from __future__ import annotations

from qcar_gym.integrators.euler import step_explicit, step_implicit
from qcar_gym.integrators.modified_euler import step_joint, step_split
from qcar_gym.model.compiled import FloatArray, njit, unmanaged
from qcar_gym.model.quarter_car import state_is_plausible

MODIFIED_EULER_JOINT = 0
MODIFIED_EULER_SPLIT = 1
IMPLICIT_EULER = 2
EXPLICIT_EULER = 3

STATUS_OK = 0
STATUS_DIVERGED = 1


@njit(cache=True)
def step(
    method: int,
    params: FloatArray,
    road: FloatArray,
    x: FloatArray,
    drive_torque: float,
    brake_torque_max: float,
    h: float,
    x_new: FloatArray,
) -> tuple[float, int]:
    """One step of ``method`` (a code above); returns (brake torque [Nm], Newton iterations)."""
    if method == MODIFIED_EULER_JOINT:
        return step_joint(params, road, x, drive_torque, brake_torque_max, h, x_new), 0
    if method == MODIFIED_EULER_SPLIT:
        return step_split(params, road, x, drive_torque, brake_torque_max, h, x_new), 0
    if method == IMPLICIT_EULER:
        return step_implicit(params, road, x, drive_torque, brake_torque_max, h, x_new)
    return step_explicit(params, road, x, drive_torque, brake_torque_max, h, x_new), 0


@njit(cache=True)
def integrate(
    method: int,
    params: FloatArray,
    road: FloatArray,
    x0: FloatArray,
    drive_torque: FloatArray,
    brake_torque_max: FloatArray,
    h: float,
    states: FloatArray,
    torques: FloatArray,
) -> tuple[int, int, int]:
    """Integrate from ``x0`` over the grid t_k = k h, k = 0..n, with inputs sampled on it.

    ``drive_torque`` and ``brake_torque_max`` have n + 1 samples; the explicit method uses the
    input at t_k, the implicit ones at t_{k+1}. Fills ``states`` ((n + 1)×13) and ``torques``
    (brake torque applied in the step ending at t_k). Returns ``(status, k, newton_failures)``:
    STATUS_DIVERGED with the first implausible step k, or STATUS_OK with k = n.
    """
    # views of unmanaged aliases (the rows of states) cost no reference counting
    params, road, x0 = unmanaged(params), unmanaged(road), unmanaged(x0)
    drive_torque, brake_torque_max = unmanaged(drive_torque), unmanaged(brake_torque_max)
    states, torques = unmanaged(states), unmanaged(torques)
    n = states.shape[0] - 1
    states[0, :] = x0
    newton_failures = 0
    for k in range(n):
        j = k if method == EXPLICIT_EULER else k + 1
        torque, iterations = step(
            method, params, road, states[k], drive_torque[j], brake_torque_max[j], h, states[k + 1]
        )
        torques[k + 1] = torque
        if iterations < 0:
            newton_failures += 1
        if not state_is_plausible(states[k + 1]):
            return STATUS_DIVERGED, k + 1, newton_failures
    return STATUS_OK, n, newton_failures
