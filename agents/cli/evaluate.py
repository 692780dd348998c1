"""Evaluate ABS controllers on QuarterCarBrake-v0: stopping distances, ε and UN R13-H checks.

``python evaluate.py`` evaluates the shipped pretrained policies (agents/pretrained: the full
observation; agents/pretrained/sensors: wheel speed and accelerometer only) and the baselines
(locked wheel, rule-based ABS, slip oracle) on the default grid: surfaces dry, wet, snow, ice
× v0 50, 80, 110, 130 km/h × roads flat and iso_b × 3 episodes (seeds). Each controller runs at
its own setting: a policy with the env arguments it was trained with, the rule-based ABS on the
production-sensor observation, the others on the default env; ``--sensor-noise`` and
``--actuator-time-constant`` put every controller under the same conditions. Then the
robustness table (noise 0 / 0.01 / 0.03 × lag 0 / 10 / 30 ms on a small grid of its own;
``--no-robustness`` skips it).

Writes to ``--out`` (default runs/evaluate): ``episodes.csv`` (one row per stop),
``summary.csv`` / ``summary.json`` / ``summary.md`` (per surface and controller),
``r13h.json`` (adhesion utilisation ε per surface and the μ-jump tests), and the plots
``stopping_distance.png`` and ``time_histories.png`` (``--help`` says what each holds). The
files replace the old ones as one set, only once all are written: a failure (a full disk)
leaves the old ones. Exit code 2 on bad arguments, an unloadable model or an ``--out`` that
cannot be written, before the grid runs; nothing in ``--out`` is overwritten then. Exit code 1
when writing the results fails.

The work is done by the library :mod:`qcar_gym.evaluation` (grid, protocol, tables and plots)
with the controllers of :mod:`agents.comparison`; this script only parses the command line.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agents.comparison import CONTROLLER_NAMES, default_controllers
from qcar_gym.envs.setup import EnvSetup
from qcar_gym.evaluation import (
    DEFAULT_ROADS,
    DEFAULT_SPEEDS,
    DEFAULT_SURFACES,
    OUTPUT_FILES,
    comma_list,
    evaluate,
    parse_grid,
)
from qcar_gym.evaluation.result import OUTPUT_DESCRIPTIONS
from qcar_gym.files import check_writable


def _epilog() -> str:
    files = "\n".join(f"  {name:<22} {text}" for name, text in OUTPUT_DESCRIPTIONS.items())
    return (
        f"outputs (in --out, replaced as one set once all are written):\n{files}\n\n"
        "exit codes: 0 done; 1 writing the outputs failed (the old ones are kept);\n"
        "  2 bad arguments, an unloadable model or an --out that cannot be written (nothing runs)"
    )


def evaluation_conditions(
    sensor_noise: float | None, actuator_time_constant: float | None
) -> dict[str, float]:
    """The env arguments given on the command line, checked by the env's own validation
    (``ValueError`` naming the value and the allowed range)."""
    given = {"sensor_noise": sensor_noise, "actuator_time_constant": actuator_time_constant}
    conditions = {k: v for k, v in given.items() if v is not None}
    EnvSetup.from_kwargs(**conditions)
    return conditions


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description="Evaluate ABS controllers on QuarterCarBrake-v0.",
        epilog=_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--model", help="run folder or model .zip (default: agents/pretrained)")
    parser.add_argument(
        "--sensors-model",
        help="the policy_sensors controller's run folder or model .zip "
        "(default: agents/pretrained/sensors)",
    )
    parser.add_argument(
        "--controllers",
        default=",".join(CONTROLLER_NAMES),
        help="comma list of controllers (default: %(default)s)",
    )
    parser.add_argument(
        "--surfaces",
        default=",".join(DEFAULT_SURFACES),
        help="comma list of surfaces (default: %(default)s)",
    )
    parser.add_argument(
        "--speeds",
        default=",".join(f"{v:g}" for v in DEFAULT_SPEEDS),
        help="comma list of v0 [km/h] (default: %(default)s)",
    )
    parser.add_argument(
        "--roads",
        default=",".join(DEFAULT_ROADS),
        help="comma list of roads (default: %(default)s)",
    )
    parser.add_argument(
        "--episodes", type=int, default=3, help="episodes (seeds) per cell (default: %(default)s)"
    )
    parser.add_argument("--seed", type=int, default=1000, help="first seed (default: %(default)s)")
    parser.add_argument(
        "--out", default="runs/evaluate", help="output folder (default: %(default)s)"
    )
    parser.add_argument(
        "--sensor-noise",
        type=float,
        help="sensor noise std for every controller (default: each its own, 0 for the baselines)",
    )
    parser.add_argument(
        "--actuator-time-constant",
        type=float,
        help="actuator lag [s] for every controller (default: each its own, 0 for the baselines)",
    )
    parser.add_argument(
        "--no-robustness",
        action="store_true",
        help="skip the robustness table (noise 0/0.01/0.03 × lag 0/10/30 ms on a small grid)",
    )
    parser.add_argument(
        "--no-fail-safe",
        action="store_true",
        help="run the policies without their fail-safe (agents.policy.FailSafe), which brakes "
        "fully through stops outside their training",
    )
    parser.add_argument(
        "--no-actuator-matching",
        action="store_true",
        help="run the policies without matching a faster actuator to their nominal one "
        "(agents.policy.CommandLag)",
    )
    parser.add_argument(
        "--trust-model",
        action="store_true",
        help="load old-format (pickled) model files: this EXECUTES CODE from them",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out = Path(args.out)
    try:
        names = comma_list(args.controllers)
        grid = parse_grid(args.surfaces, args.speeds, args.roads, args.episodes, args.seed)
        conditions = evaluation_conditions(args.sensor_noise, args.actuator_time_constant)
        for flag, given in (
            ("--no-fail-safe", args.no_fail_safe),
            ("--no-actuator-matching", args.no_actuator_matching),
        ):
            if given and not any(n.startswith("policy") for n in names):
                raise ValueError(f"{flag} is for a policy; --controllers {args.controllers}")
        controllers = default_controllers(
            names,
            args.model,
            trust=args.trust_model,
            sensors_model_path=args.sensors_model,
            fail_safe=not args.no_fail_safe,
            match_actuator=not args.no_actuator_matching,
        )
        check_writable(out, OUTPUT_FILES)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"error: --out {str(out)!r} cannot be written: {error}", file=sys.stderr)
        return 2
    result = evaluate(
        controllers,
        grid,
        progress=not args.no_progress,
        conditions=conditions,
        robustness=not args.no_robustness,
    )
    result.print_tables()
    try:
        result.write(out, model=args.model)
    except OSError as error:
        print(f"error: writing {out}/ failed, its old files are kept: {error}", file=sys.stderr)
        return 1
    print(
        f"wrote {out}/: episodes.csv, summary.csv/json/md, r13h.json, stopping_distance.png, "
        "time_histories.png"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
