"""Gymnasium environments of qcar-gym (observation, reward and episode logic only)."""

from qcar_gym.envs.quarter_car_brake import QuarterCarBrakeEnv

__all__ = ["QuarterCarBrakeEnv"]
