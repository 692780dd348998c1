"""Robustness study of the rule-based ABS: ``python benchmarks/bench_rule_based_abs.py``;
``--controller policy`` or ``policy_sensors`` (``--model DIR``) studies a trained policy instead
(behind its fail-safe, :class:`agents.policy.FailSafe`; ``--no-fail-safe`` for the bare policy;
with its actuator matched, ``--no-actuator-matching`` without),
``oracle`` / ``oracle_hold`` the privileged slip oracle (PI / hold torque) at the policies' 4 ms
control (``--slip-prediction P``: predicting a rising slip over P × the lag, see
:class:`agents.OracleSlipController`).

Every cell of a grid of surfaces μ_n, initial speeds, roads, sensor-noise levels and actuator
lags (plus μ-jump stops) is braked twice from the same reset (same seed: same road and noise
stream): by :class:`agents.RuleBasedABS` on the ``"sensors"`` observation and by
:class:`agents.LockedWheel` through the same actuator. The tables give, per μ_n, speed, road,
noise level, lag and μ-jump, the mean and the worst of d / d_locked and of d / d_ideal
(d_ideal = v0²/(2 μ_peak g)), how many stops ended more than 0.5 % behind the locked wheel and how
many ended on the controller's fail-safe (full braking for the rest of the stop) for another
reason than a start below its START_SPEED (``fail-safe``); then the reasons, and every stop
beyond that 0.5 %.

The full grid (μ_n 0.05 … 1.5 × 10 … 200 km/h × flat / ISO A / ISO B × noise 0 / 0.01 / 0.03 ×
lag 0 / 10 / 30 ms, and 6 μ-jump stops per noise level and lag: 1512 stops) takes about 5
minutes on one core; ``--quick`` runs 72 stops in about 10 s. The envs are built for
v0 up to ``--speed-scale`` km/h (200 by default), which sets v_scale and so the wheel-speed noise
in m/s (``sensor_noise`` × v_scale: 1.7 m/s at 0.03). None of these stops is one of the
project's evaluation grid (``qcar_gym.evaluation``: other speeds, seeds and roads); the
controller was tuned on yet other ones (see the RuleBasedABS docstring).
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from agents import LockedWheel, OracleSlipController, RuleBasedABS
from agents.baselines import LOW_SPEED_REASON
from qcar_gym.envs import QuarterCarBrakeEnv
from qcar_gym.files import write_json
from qcar_gym.reporting import print_table, progress

#: d_ABS / d_locked above 1 + this counts as worse than the locked wheel [-].
LOCKED_TOLERANCE = 0.005
#: Truncation time of every stop, beyond the slowest (μ_n 0.05 from 200 km/h, ≈ 125 s) [s].
MAX_EPISODE_TIME = 200.0

FULL_GRID = {
    "mu": (0.05, 0.08, 0.15, 0.3, 0.5, 0.8, 1.0, 1.2, 1.5),
    "speed_kmh": (10.0, 30.0, 60.0, 100.0, 150.0, 200.0),
    "road": ("flat", "iso_a", "iso_b"),
    "noise": (0.0, 0.01, 0.03),
    "lag": (0.0, 0.01, 0.03),
}
QUICK_GRID = {
    "mu": (0.05, 0.3, 1.0, 1.5),
    "speed_kmh": (30.0, 100.0),
    "road": ("flat", "iso_b"),
    "noise": (0.0, 0.03),
    "lag": (0.0, 0.03),
}
#: μ-jump stops on the flat road: (μ_n before, x of the jump [m], μ_n after, v0 [km/h]); the
#: first two are the UN R13-H tests (dry → ice after 3 m, ice → dry after 20 m at 50 km/h).
JUMPS = (
    (1.0, 3.0, 0.1, 50.0),
    (0.1, 20.0, 1.0, 50.0),
    (1.5, 10.0, 0.05, 100.0),
    (0.05, 30.0, 1.5, 100.0),
    (1.0, 15.0, 0.3, 100.0),
    (0.3, 40.0, 1.0, 100.0),
)
QUICK_JUMPS = JUMPS[:2]


@dataclass(frozen=True)
class Cell:
    """One stop: surface μ_n, v0 [km/h], road, sensor noise, actuator lag [s], μ-jump."""

    mu: float
    speed_kmh: float
    road: str
    noise: float
    lag: float
    jump: tuple[float, float] | None = None  # (x [m], μ_n after)

    def options(self) -> dict[str, Any]:
        """The env's ``reset(options=...)``."""
        jump = None if self.jump is None else {"x": self.jump[0], "surface": self.jump[1]}
        return {"surface": self.mu, "v0": self.speed_kmh / 3.6, "road": self.road, "mu_jump": jump}

    @property
    def jump_label(self) -> str:
        if self.jump is None:
            return "-"
        return f"{self.mu:g} → {self.jump[1]:g} at {self.jump[0]:g} m, {self.speed_kmh:g} km/h"


def grid_cells(grid: dict[str, Sequence[Any]], jumps: Iterable[tuple]) -> list[Cell]:
    """The cells of the factorial grid, then the μ-jump stops at every noise level and lag."""
    keys = ("mu", "speed_kmh", "road", "noise", "lag")
    cells = [Cell(*values) for values in itertools.product(*(grid[k] for k in keys))]
    for (before, x, after, speed), noise, lag in itertools.product(
        jumps, grid["noise"], grid["lag"]
    ):
        cells.append(Cell(before, speed, "flat", noise, lag, (x, after)))
    return cells


def stop(env: QuarterCarBrakeEnv, controller: Any, seed: int, options: dict) -> dict[str, Any]:
    """One stop without traces: the final info and whether it terminated."""
    obs, _ = env.reset(seed=seed, options=options)
    episode_start, state = True, None
    while True:
        action, state = controller.predict(obs, state, episode_start=episode_start)
        episode_start = False
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return {**info, "terminated": bool(terminated)}


def make_env(cell: Cell, speed_scale_kmh: float, noise: float) -> QuarterCarBrakeEnv:
    return QuarterCarBrakeEnv(
        observation="sensors",
        v0=(cell.speed_kmh / 3.6, speed_scale_kmh / 3.6),
        sensor_noise=noise,
        actuator_time_constant=cell.lag,
        max_episode_time=MAX_EPISODE_TIME,
    )


#: ``--controller`` names of the slip oracle and their ``torque_reference``.
ORACLE_REFERENCES = {"oracle": "integral", "oracle_hold": "hold"}
#: The oracle's env arguments: the shipped policies' control period and action mapping.
ORACLE_ENV = {"control_period": 0.004, "action_mapping": "log"}


def make_controller(
    name: str,
    model: str | None,
    fail_safe: bool = True,
    match_actuator: bool = True,
    slip_prediction: float = 0.0,
) -> Callable[[Cell, float], tuple[Any, Any]]:
    """``make(cell, speed_scale_kmh) -> (env, controller)`` for ``--controller``: the rule-based
    ABS on the sensors, or a trained policy (``policy``: the shipped full-observation one,
    ``policy_sensors``: the sensors one, or ``--model``) on its own env arguments with the
    cell's noise, lag and the v0 range up to the speed scale (the policy reads its channels
    rescaled to its training scale, clipped to its bounds above 1.1 × its v_scale; behind its
    :class:`agents.policy.FailSafe` unless not ``fail_safe``, with its actuator matched unless
    not ``match_actuator``), or the slip oracle (``oracle``,
    ``oracle_hold``, with ``slip_prediction``) at :data:`ORACLE_ENV`."""
    if name == "rule_based":

        def rule(cell: Cell, scale: float) -> tuple[Any, Any]:
            env = make_env(cell, scale, cell.noise)
            return env, RuleBasedABS(env)

        return rule
    if name in ORACLE_REFERENCES:

        def oracle(cell: Cell, scale: float) -> tuple[Any, Any]:
            env = QuarterCarBrakeEnv(
                **ORACLE_ENV,
                v0=(cell.speed_kmh / 3.6, scale / 3.6),
                sensor_noise=cell.noise,
                actuator_time_constant=cell.lag,
                max_episode_time=MAX_EPISODE_TIME,
            )
            reference = ORACLE_REFERENCES[name]
            return env, OracleSlipController(env, reference, slip_prediction)

        return oracle
    from agents.policy import load_policy

    policy = load_policy(model or ("sensors" if name == "policy_sensors" else None))

    def trained(cell: Cell, scale: float) -> tuple[Any, Any]:
        env = QuarterCarBrakeEnv(
            **{
                **policy.env_kwargs,
                "v0": (cell.speed_kmh / 3.6, scale / 3.6),
                "sensor_noise": cell.noise,
                "actuator_time_constant": cell.lag,
                "max_episode_time": MAX_EPISODE_TIME,
            }
        )
        return env, policy.for_env(env, fail_safe=fail_safe, match_actuator=match_actuator)

    return trained


CONTROLLERS = {
    "rule_based": "Rule-based ABS",
    "policy": "Policy",
    "policy_sensors": "Sensors policy",
    "oracle": "Slip oracle (PI)",
    "oracle_hold": "Slip oracle (hold torque)",
}


def run_cell(
    cell: Cell,
    seed: int,
    speed_scale_kmh: float,
    locked: Callable[[Cell], float],
    make: Callable[[Cell, float], tuple[Any, Any]] | None = None,
) -> dict[str, Any]:
    """The controller's stop of ``cell`` against the locked wheel's (``locked(cell)``,
    cached); ``make`` builds env and controller (default: the rule-based ABS)."""
    env, controller = (make or make_controller("rule_based", None))(cell, speed_scale_kmh)
    final = stop(env, controller, seed, cell.options())
    distance = final["stopping_distance"]
    return {
        **asdict(cell),
        "d_abs": distance,
        "d_locked": locked(cell),
        "d_ideal": final["d_ideal"],
        "terminated": final["terminated"],
        "fail_safe": getattr(controller, "fail_safe", ""),
    }


def locked_distances(seed: int, speed_scale_kmh: float) -> Callable[[Cell], float]:
    """``locked(cell)``: the locked wheel's stopping distance, once per cell without noise."""
    cache: dict[Cell, float] = {}

    def locked(cell: Cell) -> float:
        key = Cell(cell.mu, cell.speed_kmh, cell.road, 0.0, cell.lag, cell.jump)
        if key not in cache:
            env = make_env(key, speed_scale_kmh, 0.0)
            cache[key] = stop(env, LockedWheel(env), seed, key.options())["stopping_distance"]
        return cache[key]

    return locked


def is_fault(reason: str) -> bool:
    """Whether a fail-safe reason is more than a start too slow for the ABS."""
    return bool(reason) and reason != LOW_SPEED_REASON


def is_worse(row: dict[str, Any]) -> bool:
    """Whether a stop ended more than 0.5 % behind the locked wheel (or did not end)."""
    return not row["terminated"] or row["d_abs"] > (1.0 + LOCKED_TOLERANCE) * row["d_locked"]


def summary_row(label: str, rows: list[dict[str, Any]]) -> list[str]:
    to_locked = np.array([r["d_abs"] / r["d_locked"] for r in rows])
    to_ideal = np.array([r["d_abs"] / r["d_ideal"] for r in rows])
    worse = sum(is_worse(r) for r in rows)
    faults = sum(is_fault(r["fail_safe"]) for r in rows)
    return [
        label, str(len(rows)),
        f"{to_locked.mean():.3f}", f"{to_locked.max():.3f}",
        f"{to_ideal.mean():.3f}", f"{to_ideal.max():.3f}",
        str(worse), str(faults),
    ]  # fmt: skip


COLUMNS = [
    "", "stops", "mean d/d_locked", "worst d/d_locked", "mean d/d_ideal", "worst d/d_ideal",
    "> locked + 0.5 %", "fail-safe",
]  # fmt: skip


def print_tables(rows: list[dict[str, Any]], plain: bool, label: str = "Rule-based ABS") -> None:
    plain_rows = [r for r in rows if r["jump"] is None]
    jump_rows = [r for r in rows if r["jump"] is not None]
    for key, title in (
        ("mu", "μ_n"), ("speed_kmh", "v0 [km/h]"), ("road", "road"),
        ("noise", "sensor noise"), ("lag", "actuator lag [s]"),
    ):  # fmt: skip
        values = sorted({r[key] for r in plain_rows})
        table = [summary_row(f"{v:g}" if not isinstance(v, str) else v,
                             [r for r in plain_rows if r[key] == v]) for v in values]  # fmt: skip
        print_table(f"{label} by {title}", [title, *COLUMNS[1:]], table, plain=plain)
    if jump_rows:
        labels = sorted({_jump_label(r) for r in jump_rows})
        table = [
            summary_row(label, [r for r in jump_rows if _jump_label(r) == label])
            for label in labels
        ]
        print_table(f"{label} on μ-jumps (flat road)", ["μ-jump", *COLUMNS[1:]], table,
                    plain=plain)  # fmt: skip
    print_table(f"{label}: all stops", COLUMNS, [summary_row("all", rows)], plain=plain)
    reasons = Counter(r["fail_safe"] or "(cycling to the end)" for r in rows)
    print_table(
        "Why the stops ended in full braking",
        ["reason", "stops"],
        [[reason, str(count)] for reason, count in reasons.most_common()],
        plain=plain,
    )
    worse = [r for r in rows if is_worse(r)]
    if worse:
        print_table(
            "Stops more than 0.5 % behind the locked wheel",
            ["μ_n", "v0 [km/h]", "road", "noise", "lag [s]", "μ-jump", "d/d_locked", "fail-safe"],
            [
                [f"{r['mu']:g}", f"{r['speed_kmh']:g}", r["road"], f"{r['noise']:g}",
                 f"{r['lag']:g}", _jump_label(r), f"{r['d_abs'] / r['d_locked']:.3f}",
                 r["fail_safe"] or "-"]
                for r in worse
            ],
            plain=plain,
        )  # fmt: skip


def _jump_label(row: dict[str, Any]) -> str:
    jump = None if row["jump"] is None else tuple(row["jump"])
    return Cell(row["mu"], row["speed_kmh"], row["road"], row["noise"], row["lag"], jump).jump_label


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a small grid (about 10 s)")
    parser.add_argument("--seed", type=int, default=0, help="reset seed of every stop")
    parser.add_argument(
        "--speed-scale", type=float, default=200.0, help="v0 range top of the envs [km/h]"
    )
    parser.add_argument(
        "--controller",
        choices=list(CONTROLLERS),
        default="rule_based",
        help="the controller studied (default: %(default)s)",
    )
    parser.add_argument("--model", help="a policy's run folder (default: the shipped one)")
    parser.add_argument(
        "--no-fail-safe",
        action="store_true",
        help="a policy without its fail-safe (agents.policy.FailSafe)",
    )
    parser.add_argument(
        "--no-actuator-matching",
        action="store_true",
        help="a policy without matching a faster actuator (agents.policy.CommandLag)",
    )
    parser.add_argument(
        "--slip-prediction",
        type=float,
        default=None,
        help="the oracles' slip_prediction, a share of the lag (agents.OracleSlipController; "
        "default 0)",
    )
    parser.add_argument("--json", help="also write every stop to this JSON file")
    parser.add_argument("--plain", action="store_true", help="plain-text tables")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    for flag, given in (
        ("--no-fail-safe", args.no_fail_safe),
        ("--no-actuator-matching", args.no_actuator_matching),
    ):
        if given and not args.controller.startswith("policy"):
            parser.error(f"{flag} is for a policy, not --controller {args.controller}")
    if args.slip_prediction is not None and args.controller not in ORACLE_REFERENCES:
        parser.error(f"--slip-prediction is for an oracle, not --controller {args.controller}")
    prediction = 0.0 if args.slip_prediction is None else args.slip_prediction
    if not (math.isfinite(prediction) and prediction >= 0.0):
        parser.error(f"--slip-prediction {prediction!r} must be finite and ≥ 0")
    if not (math.isfinite(args.speed_scale) and 10.0 <= args.speed_scale <= 200.0):
        raise SystemExit(f"--speed-scale {args.speed_scale!r} must be in [10, 200] km/h")
    grid, jumps = (QUICK_GRID, QUICK_JUMPS) if args.quick else (FULL_GRID, JUMPS)
    cells = [c for c in grid_cells(grid, jumps) if c.speed_kmh <= args.speed_scale]
    locked = locked_distances(args.seed, args.speed_scale)
    make = make_controller(
        args.controller,
        args.model,
        fail_safe=not args.no_fail_safe,
        match_actuator=not args.no_actuator_matching,
        slip_prediction=prediction,
    )
    start = time.perf_counter()
    rows = []
    with progress(len(cells), "stops", disable=args.no_progress) as bar:
        for cell in cells:
            rows.append(run_cell(cell, args.seed, args.speed_scale, locked, make))
            bar.advance()
    print(f"{len(rows)} stops in {time.perf_counter() - start:.0f} s (seed {args.seed})")
    label = CONTROLLERS[args.controller]
    if prediction:
        label += f", slip predicted over {prediction:g} × the lag"
    print_tables(rows, args.plain, label)
    if args.json:
        write_json(args.json, {"controller": args.controller,
                               "fail_safe": not args.no_fail_safe,
                               "actuator_matching": (not args.no_actuator_matching
                                                     if args.controller.startswith("policy")
                                                     else None),
                               "slip_prediction": (prediction
                                                   if args.controller in ORACLE_REFERENCES
                                                   else None),
                               "seed": args.seed, "speed_scale_kmh": args.speed_scale,
                               "stops": rows})  # fmt: skip


if __name__ == "__main__":
    main()
