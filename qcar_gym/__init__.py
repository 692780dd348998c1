"""qcar-gym: G. Rill's enhanced quarter car with the modified implicit Euler, for ABS learning."""

from qcar_gym import scenarios
from qcar_gym.errors import SimulationDivergedError
from qcar_gym.simulation import METHODS, Trajectory, simulate

__version__ = "0.1.0"

__all__ = ["METHODS", "SimulationDivergedError", "Trajectory", "scenarios", "simulate"]
