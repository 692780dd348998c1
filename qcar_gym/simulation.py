"""``simulate``: run a scenario with one of the integrators and return named signal histories."""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field

import numpy as np

from qcar_gym.errors import SimulationDivergedError
from qcar_gym.grid import steps_in
from qcar_gym.integrators.fixed_step import (
    EXPLICIT_EULER,
    IMPLICIT_EULER,
    MODIFIED_EULER_JOINT,
    MODIFIED_EULER_SPLIT,
    STATUS_OK,
    integrate,
)
from qcar_gym.model import layout as L
from qcar_gym.model.compiled import njit
from qcar_gym.model.quarter_car import N_SIGNALS, SIGNAL_NAMES, output_signals
from qcar_gym.scenarios import PiecewiseLinear, Scenario

#: Fixed-step methods by name. "modified_euler" is the default form (the joint form: it meets
#: the agreement bar against BDF, see README), "modified_euler_split" the paper's split form.
FIXED_STEP_METHODS: dict[str, int] = {
    "modified_euler": MODIFIED_EULER_JOINT,
    "modified_euler_joint": MODIFIED_EULER_JOINT,
    "modified_euler_split": MODIFIED_EULER_SPLIT,
    "implicit_euler": IMPLICIT_EULER,
    "explicit_euler": EXPLICIT_EULER,
}
#: The reference solver: scipy's variable-order BDF (Gear), rtol = atol = 1e-6 (docs/model.md §7).
REFERENCE_METHOD = "bdf"
METHODS = (*FIXED_STEP_METHODS, REFERENCE_METHOD)


@dataclass
class Trajectory:
    """Result of :func:`simulate`: times ``t`` [s], ``signals`` (name → array), raw ``states``."""

    t: np.ndarray
    signals: dict[str, np.ndarray]
    states: np.ndarray
    method: str
    h: float
    info: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]


@njit(cache=True)
def _all_signals(params, road, states, drive, brake, out):
    for k in range(states.shape[0]):
        output_signals(params, road, states[k], drive[k], brake[k], out[k])


def _check_step(h: float, t_end: float) -> int:
    """The number of steps h [s] in t_end [s]; ``ValueError`` for a bad h or a fraction."""
    if isinstance(h, bool) or not isinstance(h, numbers.Real) or not math.isfinite(h) or h <= 0:
        raise ValueError(f"step size h = {h!r} s must be a positive finite number")
    return steps_in("t_end", t_end, h, "step size h")


def _sample(profile, t: np.ndarray) -> np.ndarray:
    """A torque history on the grid t: one vectorised call where the profile allows it."""
    if profile is None:
        return np.zeros_like(t)
    if isinstance(profile, PiecewiseLinear):
        return np.asarray(profile(t), dtype=float)
    return np.array([profile(tk) for tk in t], dtype=float)


def _sample_inputs(scenario: Scenario, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    drive = _sample(scenario.drive_torque, t)
    brake = _sample(scenario.brake_torque, t)
    for name, samples in (("drive_torque", drive), ("brake_torque", brake)):
        if samples.shape != t.shape or not np.all(np.isfinite(samples)):
            bad = np.flatnonzero(~np.isfinite(samples))
            where = f" at t = {t[bad[0]]} s: {samples[bad[0]]}" if bad.size else ""
            raise ValueError(f"{name} must give one finite torque per time{where}")
    return drive, brake


def simulate(scenario: Scenario, h: float = 0.002, method: str = "modified_euler") -> Trajectory:
    """Simulate ``scenario`` from its static equilibrium ``x0`` to ``t_end``.

    ``method``: one of :data:`METHODS`. Fixed-step methods use step ``h`` [s]; ``"bdf"`` is the
    reference solution, reported on the same grid. Raises :class:`SimulationDivergedError`
    (with time and state) when the solution becomes non-finite or leaves the physical bounds,
    ``ValueError`` for an unknown method or a bad ``h``.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; allowed: {list(METHODS)}")
    n = _check_step(h, scenario.t_end)
    t = np.arange(n + 1) * h
    drive, brake = _sample_inputs(scenario, t)
    params, road = scenario.param_array, scenario.road
    x0 = np.array(scenario.x0)
    start = time.perf_counter()
    info: dict = {}
    if method == REFERENCE_METHOD:
        states = reference_states(scenario, t, info)
        torques = None
    else:
        states = np.empty((n + 1, L.N_STATES))
        torques = np.empty(n + 1)
        status, k, newton_failures = integrate(
            FIXED_STEP_METHODS[method], params, road, x0, drive, brake, h, states, torques
        )
        if status != STATUS_OK:
            raise SimulationDivergedError(method, k * h, states[k], k, h)
        info["newton_failures"] = int(newton_failures)
    info["wall_time"] = time.perf_counter() - start
    out = np.empty((n + 1, N_SIGNALS))
    _all_signals(params, road, states, drive, brake, out)
    signals = {name: out[:, i].copy() for i, name in enumerate(SIGNAL_NAMES)}
    if torques is not None:  # what the integrator applied, not the continuous model's value
        signals["t_b"][1:] = torques[1:]
    return Trajectory(t=t, signals=signals, states=states, method=method, h=h, info=info)


def reference_states(scenario: Scenario, t: np.ndarray, info: dict | None = None) -> np.ndarray:
    """BDF solution (scipy ``solve_ivp``, rtol = atol = 1e-6, analytic-structure Jacobian) on t.

    ``max_step`` is 10 ms so that the solver cannot step over the start of an input ramp.
    """
    from scipy.integrate import solve_ivp

    sol = solve_ivp(
        scenario.rhs,
        (float(t[0]), float(t[-1])),
        np.array(scenario.x0),
        method="BDF",
        t_eval=t,
        rtol=1e-6,
        atol=1e-6,
        jac=scenario.jac,
        max_step=0.01,
    )
    if not sol.success:
        raise RuntimeError(f"BDF reference failed: {sol.message}")
    if info is not None:
        info.update(nfev=int(sol.nfev), njev=int(sol.njev), nlu=int(sol.nlu))
    return sol.y.T.copy()
