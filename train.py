"""Train an ABS policy on QuarterCarBrake-v0 with Stable-Baselines3.

``python train.py`` trains the default PPO policy (agents/hyperparams/ppo.yml) on the batched
vector env and saves it in ``runs/ppo`` (``--out``). The run folder holds:

* ``config.json``: the full configuration, package versions and the seed;
* ``model.zip`` and ``vecnormalize.pkl``: the final model and its normaliser;
* ``best/``: the model with the best return on the fixed validation scenarios (EvalCallback);
* ``checkpoints/``: periodic checkpoints (with normaliser); ``evaluations.npz``: the eval log;
* ``tb/``: TensorBoard logs when tensorboard is installed.

Every save is atomic (write, then rename). Ctrl-C saves the model and the normaliser first.
``--resume`` continues a run folder or a checkpoint.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import torch

import qcar_gym
from agents.training import (
    ALGORITHMS,
    VALIDATION_SCENARIOS,
    AtomicCheckpointCallback,
    HyperparameterError,
    SaveBestCallback,
    ScenarioCycle,
    load_hyperparams,
    model_arguments,
    normalize_arguments,
    package_versions,
    save_json,
    save_model,
    save_normalizer,
)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description="Train an ABS policy on QuarterCarBrake-v0 (Stable-Baselines3).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--algo", choices=sorted(ALGORITHMS), help="algorithm (default: ppo, or the resumed run's)"
    )
    parser.add_argument(
        "--timesteps", type=float, help="total env steps (default: n_timesteps of the YAML)"
    )
    parser.add_argument("--n-envs", type=int, help="cars in the batched env (default: YAML)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the env, model and torch")
    parser.add_argument("--surface", help="env surface (name, μ_n or 'random'); default: env's")
    parser.add_argument("--road", choices=["flat", "iso_a", "iso_b"], help="env road")
    parser.add_argument(
        "--control-period", type=float, help="control period [s], a multiple of 0.002"
    )
    parser.add_argument("--observation", choices=["full", "sensors"], help="observation kind")
    parser.add_argument(
        "--hyperparams",
        help="YAML file in the RL Baselines3 Zoo layout (default: agents/hyperparams/<algo>.yml)",
    )
    parser.add_argument("--out", help="run folder (default: runs/<algo>)")
    parser.add_argument("--resume", help="run folder or checkpoint .zip to continue from")
    parser.add_argument(
        "--eval-freq", type=int, default=500_000, help="env steps between validations"
    )
    parser.add_argument(
        "--checkpoint-freq", type=int, default=1_000_000, help="env steps between checkpoints"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest here)")
    return parser.parse_args(argv)


def env_arguments(args: argparse.Namespace, entry: dict[str, Any]) -> dict[str, Any]:
    """Env kwargs: the YAML's ``env_kwargs`` overridden by the command line."""
    kwargs = dict(entry.get("env_kwargs") or {})
    for name, key in (
        ("surface", "surface"),
        ("road", "road"),
        ("control_period", "control_period"),
        ("observation", "observation"),
    ):
        value = getattr(args, name)
        if value is not None:
            kwargs[key] = _number_or_name(value) if key == "surface" else value
    return kwargs


def _number_or_name(value: str) -> str | float:
    try:
        return float(value)
    except ValueError:
        return value


def build_envs(env_kwargs, n_envs, seed, normalize, resume_normalizer=None):
    """(training VecEnv, validation VecEnv), normalised when configured."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

    venv = VecMonitor(qcar_gym.make_batched_vec_env(n_envs, seed=seed, **env_kwargs))
    eval_env = DummyVecEnv(
        [
            lambda: ScenarioCycle(
                qcar_gym.envs.QuarterCarBrakeEnv(**env_kwargs), VALIDATION_SCENARIOS
            )
        ]
    )
    eval_env = VecMonitor(eval_env)
    if normalize is not None:
        if resume_normalizer is not None:
            venv = VecNormalize.load(str(resume_normalizer), venv)
        else:
            venv = VecNormalize(venv, **normalize)
        eval_env = VecNormalize(eval_env, training=False, **normalize)
    return venv, eval_env


def _resume_files(resume: str) -> tuple[Path, Path | None, dict[str, Any]]:
    """(model, normaliser or None, the run's config) of a run folder or a checkpoint."""
    from agents.policy import _resolve, checkpoint_normalizer

    path = Path(resume).expanduser()
    if path.is_dir() and (path / "model.zip").is_file():
        model, folder = path / "model.zip", path  # a run folder resumes from its final model
    else:
        try:
            model, folder = _resolve(path)
        except ValueError as error:
            raise FileNotFoundError(f"--resume {resume!r}: {error}") from None
    normalizer = checkpoint_normalizer(model)
    config_file = folder / "config.json"
    config = json.loads(config_file.read_text()) if config_file.is_file() else {}
    return model, normalizer if normalizer.is_file() else None, config


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    torch.set_num_threads(max(args.threads, 1))
    for name in ("n_envs", "timesteps"):
        value = getattr(args, name)
        if value is not None and value < 1:
            print(
                f"error: --{name.replace('_', '-')} {value:g} must be at least 1", file=sys.stderr
            )
            return 2
    try:
        resume = _resume_files(args.resume) if args.resume else None
    except (ValueError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    resumed_config = resume[2] if resume else {}
    args.algo = args.algo or resumed_config.get("algo", "ppo")
    try:
        entry = load_hyperparams(args.algo, args.hyperparams)
    except HyperparameterError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if resumed_config.get("env_kwargs"):  # the resumed run's env, unless overridden below
        entry = {
            **entry,
            "env_kwargs": {**(entry.get("env_kwargs") or {}), **resumed_config["env_kwargs"]},
        }
    out = Path(args.out or f"runs/{args.algo}")
    n_envs = int(args.n_envs if args.n_envs is not None else entry.get("n_envs", 64))
    timesteps = int(args.timesteps if args.timesteps is not None else entry.get("n_timesteps", 1e6))
    env_kwargs = env_arguments(args, entry)
    normalize = normalize_arguments(entry)
    if normalize is not None:
        normalize.setdefault("gamma", entry.get("gamma", 0.99))
    algorithm = ALGORITHMS[args.algo]
    model_kwargs = model_arguments(args.algo, entry)
    if args.algo == "ppo":
        buffer = int(model_kwargs.get("n_steps", 2048)) * n_envs
        if int(model_kwargs.get("batch_size", 64)) > buffer:
            print(
                f"note: batch_size {model_kwargs['batch_size']} > n_steps * n_envs = {buffer}; "
                f"using {buffer}"
            )
            model_kwargs["batch_size"] = buffer
    try:
        venv, eval_env = build_envs(
            env_kwargs, n_envs, args.seed, normalize, resume[1] if resume else None
        )
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    tensorboard = str(out / "tb") if importlib.util.find_spec("tensorboard") else None
    if resume:
        model = algorithm.load(resume[0], env=venv, device="cpu", tensorboard_log=tensorboard)
    else:
        model = algorithm(
            entry.get("policy", "MlpPolicy"),
            venv,
            seed=args.seed,
            device="cpu",
            tensorboard_log=tensorboard,
            verbose=0,
            **model_kwargs,
        )
    out.mkdir(parents=True, exist_ok=True)
    config = {
        "algo": args.algo,
        "env_id": qcar_gym.ENV_ID,
        "env_kwargs": env_kwargs,
        "hyperparams": entry,
        "n_envs": n_envs,
        "timesteps": timesteps,
        "seed": args.seed,
        "resumed_from": args.resume,
        "command": [sys.executable, *sys.argv],
        "started": datetime.now(UTC).isoformat(timespec="seconds"),
        "versions": package_versions(),
    }
    save_json(out / "config.json", config)
    from stable_baselines3.common.callbacks import CallbackList, EvalCallback

    per_call = n_envs  # callbacks count calls of env.step, each n_envs steps
    callbacks = CallbackList(
        [
            EvalCallback(
                eval_env,
                callback_on_new_best=SaveBestCallback(out / "best"),
                n_eval_episodes=len(VALIDATION_SCENARIOS),
                eval_freq=max(args.eval_freq // per_call, 1),
                log_path=str(out),
                deterministic=True,
                verbose=0,
            ),
            AtomicCheckpointCallback(
                save_freq=max(args.checkpoint_freq // per_call, 1),
                save_path=str(out / "checkpoints"),
                name_prefix="model",
                save_vecnormalize=True,
            ),
        ]
    )
    start = time.perf_counter()
    interrupted = False
    try:
        model.learn(
            total_timesteps=timesteps,
            callback=callbacks,
            progress_bar=not args.no_progress,
            reset_num_timesteps=resume is None,
        )
    except KeyboardInterrupt:
        interrupted = True
        print("\ninterrupted: saving the model and the normaliser", file=sys.stderr)
    save_model(model, out / "model.zip")
    normalizer = model.get_vec_normalize_env()
    if normalizer is not None:
        save_normalizer(normalizer, out / "vecnormalize.pkl")
    elapsed = time.perf_counter() - start
    config.update(
        finished=datetime.now(UTC).isoformat(timespec="seconds"),
        wall_time_s=round(elapsed, 1),
        num_timesteps=int(model.num_timesteps),
        interrupted=interrupted,
    )
    save_json(out / "config.json", config)
    print(
        f"{'interrupted' if interrupted else 'done'}: {model.num_timesteps:,} steps in "
        f"{elapsed:.0f} s ({model.num_timesteps / max(elapsed, 1e-9):,.0f} steps/s); saved {out}"
    )
    return 130 if interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
