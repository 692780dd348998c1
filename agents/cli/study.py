"""Train one configuration with several seeds, evaluate each and report them together.

``python -m agents.cli.study --seeds 0,1,2 --out runs/study_full`` trains the default PPO
configuration (``agents/hyperparams/ppo.yml``) once per seed into ``<out>/seed_<s>/`` (through
the same code as ``train.py``; finished seeds are kept, so a stopped study continues), evaluates
each seed's ``best/`` policy on the evaluation grid, and writes ``study.json``, ``study.md``
(per seed: grid mean d/d_ideal, per surface, training time, time to quality; over the seeds:
mean and IQM with 95 % stratified-bootstrap CIs) and ``learning_curves.png``. The library is
:mod:`agents.study`.
"""

from __future__ import annotations

import argparse
import sys

from agents.study import run_study
from qcar_gym.evaluation import DEFAULT_ROADS, DEFAULT_SPEEDS, DEFAULT_SURFACES, parse_grid
from qcar_gym.evaluation.grid import comma_list


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="0,1,2", help="comma list (default: %(default)s)")
    parser.add_argument("--out", required=True, help="study folder")
    parser.add_argument("--algo", default="ppo", help="algorithm (default: %(default)s)")
    parser.add_argument("--hyperparams", help="Zoo YAML (default: agents/hyperparams/<algo>.yml)")
    parser.add_argument("--timesteps", type=float, help="env steps per seed (default: YAML)")
    parser.add_argument("--shipped", type=int, help="the seed that is shipped (marked)")
    parser.add_argument("--episodes", type=int, default=3, help="grid episodes (default: 3)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        seeds = [int(s) for s in comma_list(args.seeds)]
    except ValueError:
        print(f"error: --seeds {args.seeds!r} must be whole numbers", file=sys.stderr)
        return 2
    grid = parse_grid(
        ",".join(DEFAULT_SURFACES),
        ",".join(f"{v:g}" for v in DEFAULT_SPEEDS),
        ",".join(DEFAULT_ROADS),
        args.episodes,
        1000,
    )
    try:
        document = run_study(
            seeds,
            args.out,
            hyperparams=args.hyperparams,
            algo=args.algo,
            timesteps=args.timesteps,
            grid=grid,
            shipped=args.shipped,
            progress=not args.no_progress,
        )
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: the finished seeds are kept; run again to continue", file=sys.stderr)
        return 130
    overall = document["statistics"]["all"]
    print(
        f"{len(seeds)} seeds: IQM d/d_ideal {overall['iqm']['value']:.3f} "
        f"[{overall['iqm']['ci_low']:.3f}, {overall['iqm']['ci_high']:.3f}]; wrote {args.out}/"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
