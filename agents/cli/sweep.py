"""Sweep hyperparameters, reward weights and the control period on Ray Tune, or run a
multi-seed study of one configuration.

``python sweep.py --trials 16 --timesteps 300000 --scheduler asha`` trains 16 PPO
configurations drawn from ``agents/hyperparams/ppo_space.yml`` (Optuna's TPE; the first trial
is the default configuration) on an embedded local Ray, each trial as ``train.py`` would with
``--cpus-per-trial`` CPUs, and writes ``results.csv``, ``best.yml`` (for ``train.py
--hyperparams``), ``best/`` (for ``evaluate.py --model``) and ``objective.png`` to ``--out``
(``--help`` lists the files). ``--seeds 0,1,2,3,4`` trains the ``--hyperparams`` configuration
once per seed instead and reports the interquartile mean of d/d_ideal with its 95 % bootstrap
interval. ``--address auto`` (or ``HOST:PORT``, or a ``RAY_ADDRESS`` in the environment) runs the
trials on a running Ray cluster.
``--resume`` continues an interrupted sweep in ``--out`` without repeating finished trials.

Exit code 2 with ``error: ...`` on bad input, a folder in use or holding another sweep, or
without Ray Tune installed (the ``tune`` extra), before any trial runs; 1 when no trial
finished or the outputs could not be written; 130 after Ctrl-C and 143 after SIGTERM (the
finished trials are kept and written; ``--resume`` continues). The work is done by
:mod:`agents.sweep`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from agents.sweep import EXTRA_HINT, SWEEP_FILES, SweepSettings, missing_packages, parse_seeds
from agents.sweep.settings import (
    DEFAULT_MAX_FAILURES,
    DEFAULT_TIMESTEPS,
    DEFAULT_TRIALS,
    SCHEDULERS,
    SEARCHES,
    default_out,
    recorded_settings,
)
from agents.training import ALGORITHMS
from qcar_gym.files import FolderLockedError

EPILOG = (
    "sweep folder (--out):\n"
    + "\n".join(f"  {name:<14} {text}" for name, text in SWEEP_FILES.items())
    + "\n\nexit codes: 0 done; 1 no trial finished or writing failed; 2 bad input, folder in "
    "use,\n  or Ray Tune missing; 130/143 stopped by SIGINT/SIGTERM (--resume continues)"
)
#: Options that define a sweep (recorded in sweep.json): --resume takes them from there.
SWEEP_OPTIONS = (
    "algo",
    "hyperparams",
    "space",
    "trials",
    "timesteps",
    "n_envs",
    "eval_freq",
    "seeds",
    "search",
    "scheduler",
    "cpus_per_trial",
    "max_failures",
    "no_default_trial",
)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description="Hyperparameter sweeps and multi-seed studies on Ray Tune.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add = parser.add_argument
    add("--trials", type=int, help=f"configurations to train (default: {DEFAULT_TRIALS})")
    add("--timesteps", type=float, help=f"env steps per trial (default: {DEFAULT_TIMESTEPS})")
    add("--out", help="sweep folder (default: runs/sweep_<algo>, a study runs/study_<algo>)")
    add("--algo", choices=sorted(ALGORITHMS), help="algorithm (default: ppo)")
    add(
        "--hyperparams",
        help="base Zoo YAML (default: agents/hyperparams/<algo>.yml, its qcar-gym warm start "
        "included)",
    )
    add("--space", help="search space YAML (default: agents/hyperparams/<algo>_space.yml)")
    add("--search", choices=SEARCHES, help="searcher (default: optuna, Optuna's TPE)")
    add("--scheduler", choices=SCHEDULERS, help="trial scheduler (default: fifo)")
    add("--cpus-per-trial", type=int, help="CPUs (and torch/numba threads) per trial (default: 1)")
    add(
        "--seeds",
        type=parse_seeds,
        help="comma list: one seed (default 0) for a search; several: a multi-seed study",
    )
    add(
        "--address",
        help="Ray cluster to join: auto, HOST:PORT or ray://HOST:PORT; local: a new local Ray "
        "(default: $RAY_ADDRESS if set, else local)",
    )
    add("--resume", action="store_true", help="continue the interrupted sweep in --out")
    add("--n-envs", type=int, help="cars per trial (default: n_envs of the YAML)")
    add("--eval-freq", type=int, help="env steps between validations (default: timesteps/10)")
    add(
        "--max-failures",
        type=int,
        help=f"retries of a failed trial, e.g. on a dead node (default: {DEFAULT_MAX_FAILURES})",
    )
    add(
        "--no-default-trial",
        action="store_true",
        default=None,
        help="do not train the base configuration as the first trial",
    )
    add("--no-progress", action="store_true", help="no progress bar")
    return parser.parse_args(argv)


def new_settings(args: argparse.Namespace) -> SweepSettings:
    """The settings of a new sweep from the command line (``ValueError`` when bad)."""
    return SweepSettings.from_options(
        algo=args.algo,
        hyperparams=args.hyperparams,
        space=args.space,
        trials=args.trials,
        timesteps=args.timesteps,
        n_envs=args.n_envs,
        eval_freq=args.eval_freq,
        seeds=args.seeds or (0,),
        search=args.search,
        scheduler=args.scheduler,
        cpus_per_trial=1 if args.cpus_per_trial is None else args.cpus_per_trial,
        max_failures=DEFAULT_MAX_FAILURES if args.max_failures is None else args.max_failures,
        default_trial=not args.no_default_trial,
    )


def resumed_settings(args: argparse.Namespace, out: Path) -> SweepSettings:
    """The recorded settings of the sweep in ``out``; ``ValueError`` when an option given on
    the command line differs from them (a resumed sweep trains what it started with)."""
    settings = recorded_settings(out)
    given = {name: getattr(args, name) for name in SWEEP_OPTIONS if getattr(args, name) is not None}
    recorded: dict[str, Any] = {
        "algo": settings.algo,
        "hyperparams": _resolved(settings.hyperparams),
        "space": _resolved(settings.space.source) if settings.space else None,
        "trials": settings.trials,
        "timesteps": settings.timesteps,
        "n_envs": settings.n_envs,
        "eval_freq": settings.eval_freq,
        "seeds": settings.seeds,
        "search": settings.search,
        "scheduler": settings.scheduler,
        "cpus_per_trial": settings.cpus_per_trial,
        "max_failures": settings.max_failures,
        "no_default_trial": not settings.default_trial,
    }
    for name in ("hyperparams", "space"):
        if name in given:
            given[name] = _resolved(given[name])
    differ = [name for name, value in given.items() if value != recorded[name]]
    if differ:
        options = ", ".join(f"--{name.replace('_', '-')}" for name in differ)
        raise ValueError(
            f"--resume continues the sweep in {str(out)!r} as it was started ({options} "
            "differ from its sweep.json): leave them out, or start a new sweep in another --out"
        )
    return settings


def _resolved(path: str) -> str:
    return str(Path(path).expanduser().resolve())


def sweep_folder(args: argparse.Namespace) -> Path:
    """``--out``, else the default folder of the algorithm (a study's when several seeds)."""
    if args.out:
        return Path(args.out)
    return default_out(args.algo, bool(args.seeds and len(args.seeds) > 1))


def report(outcome: Any, plain: bool = False) -> None:
    """The trials' table, a study's IQMs and where the files went."""
    from agents.sweep import results

    settings, best, default = outcome.settings, outcome.best, outcome.default
    if outcome.rows:
        results.print_trials(outcome.rows, plain=plain)
    if outcome.study is not None:
        results.print_study(outcome.study, plain=plain)
    elif best is not None:
        results.print_best(settings, best, default, plain=plain)
    print(f"{outcome.ended} of {settings.trials} trials ended in {outcome.wall_time_s:.0f} s")
    print(f"wrote {outcome.out}/: {', '.join(outcome.written)}")
    if outcome.failed:
        print(f"{outcome.failed} trial(s) failed: see the error column of results.csv")
    if outcome.interrupted:
        print(
            f"stopped: {outcome.unfinished} trial(s) did not end; continue with "
            f"python sweep.py --resume --out {outcome.out}",
            file=sys.stderr,
        )


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out = sweep_folder(args)
    study = bool(args.seeds and len(args.seeds) > 1)
    missing = missing_packages(args.search or ("grid" if study else None))
    if missing:
        needs = " and ".join(missing)
        print(f"error: sweep.py needs {needs} (the tune extra): {EXTRA_HINT}", file=sys.stderr)
        return 2
    from agents.sweep.runner import SweepFolderError, check_out, run_sweep

    try:
        check_out(out, resume=args.resume)
        settings = resumed_settings(args, out) if args.resume else new_settings(args)
        outcome = run_sweep(
            settings,
            out,
            address=args.address,
            resume=args.resume,
            show_progress=not args.no_progress,
        )
    except (ValueError, SweepFolderError, FolderLockedError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except ConnectionError as error:
        print(
            f"error: cannot reach the Ray cluster: {error}",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        print(
            "stopped at once: the outputs were not written (--resume writes them)", file=sys.stderr
        )
        return 130
    except OSError as error:
        print(f"error: writing the outputs of {out} failed: {error}", file=sys.stderr)
        return 1
    report(outcome)
    if outcome.stop_signal is not None:
        return 128 + int(outcome.stop_signal)
    return 0 if outcome.best is not None or outcome.study is not None else 1


if __name__ == "__main__":
    sys.exit(main())
