"""Errors raised by the simulator."""

from __future__ import annotations

import numpy as np

from qcar_gym.model.layout import STATE_NAMES


class SimulationDivergedError(RuntimeError):
    """The numerical solution left the physically possible region or became non-finite.

    Attributes: ``method`` (integrator name), ``t`` (time of the first bad state [s]),
    ``state`` (that state, a copy), ``step`` (its step index).
    """

    def __init__(self, method: str, t: float, state: np.ndarray, step: int, h: float):
        self.method = method
        self.t = float(t)
        self.state = np.array(state, dtype=float)
        self.step = int(step)
        self.h = float(h)
        values = ", ".join(f"{n}={v:.4g}" for n, v in zip(STATE_NAMES, self.state, strict=True))
        super().__init__(
            f"{method} with h = {h:g} s diverged at t = {self.t:.4f} s (step {step}): "
            f"state [{values}]. Use a smaller step or a stable method."
        )
