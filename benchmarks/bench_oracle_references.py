"""The slip oracle's two torque references side by side:
``python benchmarks/bench_oracle_references.py``.

:class:`agents.OracleSlipController` with ``torque_reference="integral"`` (the PI, the default and
the evaluations' "slip oracle") and ``"hold"`` (the hold torque from the wheel's equation in place
of the integrator, the full policy's DAgger teacher) brake the same stops: every surface
(dry, wet, snow, ice and μ_n 1.5) × 30 / 100 km/h × flat / ISO B road, at the policies' 4 ms control
with the log action mapping and a 2 ms actuator lag (``--lag`` for another). The table gives
d/d_ideal of each and the hold oracle's change against the PI. About 3 s.
"""

from __future__ import annotations

import argparse
from typing import Any

from agents import OracleSlipController
from agents.baselines import ORACLE_TORQUE_REFERENCES
from qcar_gym.envs import QuarterCarBrakeEnv
from qcar_gym.evaluation.episode import run_episode
from qcar_gym.reporting import print_table

SURFACES: tuple[Any, ...] = ("dry", "wet", "snow", "ice", 1.5)
SPEEDS_KMH = (30.0, 100.0)
ROADS = ("flat", "iso_b")


def ratio(surface: Any, speed_kmh: float, road: str, lag: float, reference: str) -> float:
    """d/d_ideal of one stop of the oracle with ``reference`` (reset seed 0)."""
    env = QuarterCarBrakeEnv(
        surface=surface, v0=speed_kmh / 3.6, road=road, control_period=0.004,
        action_mapping="log", actuator_time_constant=lag,
    )  # fmt: skip
    result = run_episode(env, OracleSlipController(env, torque_reference=reference), seed=0)
    return float(result["stopping_distance"] / result["d_ideal"])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--lag", type=float, default=0.002, help="actuator lag [s] (default: 0.002)"
    )
    parser.add_argument("--plain", action="store_true", help="plain-text table")
    args = parser.parse_args(argv)
    if not args.lag >= 0.0:
        parser.error(f"--lag {args.lag!r} must be ≥ 0")
    rows = []
    for surface in SURFACES:
        for speed in SPEEDS_KMH:
            for road in ROADS:
                pi, hold = (
                    ratio(surface, speed, road, args.lag, r) for r in ORACLE_TORQUE_REFERENCES
                )
                rows.append(
                    [str(surface), f"{speed:g}", road, f"{pi:.4f}", f"{hold:.4f}",
                     f"{100 * (hold / pi - 1):+.1f} %"]
                )  # fmt: skip
    headers = ["surface", "v0 [km/h]", "road", "PI d/d_ideal", "hold d/d_ideal", "hold vs PI"]
    print_table(f"Slip oracle, PI against hold torque ({1000 * args.lag:g} ms lag)", headers, rows,
                plain=args.plain)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
