"""Env throughput and robustness benchmark: ``python benchmarks/bench_env.py``.

Measures (after a warm-up that compiles the kernels):

* a single ``QuarterCarBrake-v0`` through ``gymnasium.make`` (with its wrappers), random actions,
  in steps per second;
* the batched VecEnv with 256 cars (and other sizes), in car-steps per second;
* robustness: ``--robustness-steps`` (default 10⁶) steps with random actions over all surfaces and
  roads, counting non-finite observations and observations outside the observation space.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import gymnasium as gym
import numpy as np

import qcar_gym
from qcar_gym.envs.episode import ENV_ROADS


def single_env_rate(steps: int, seed: int = 0) -> float:
    env = gym.make(qcar_gym.ENV_ID)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def batched_rate(num_envs: int, steps: int, seed: int = 0) -> float:
    venv = qcar_gym.make_batched_vec_env(num_envs, seed=seed)
    venv.reset()
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, size=(steps, num_envs, 1)).astype(np.float32)
    venv.step(actions[0])
    start = time.perf_counter()
    for a in actions:
        venv.step(a)
    return num_envs * steps / (time.perf_counter() - start)


def robustness(total_steps: int, seed: int = 0) -> dict:
    """Random actions over every surface and road; count bad observations."""
    surfaces = ("dry", "wet", "snow", "ice", "random")
    bad_finite = bad_space = episodes = 0
    per_case = max(total_steps // (len(surfaces) * len(ENV_ROADS)), 1)
    start = time.perf_counter()
    for surface in surfaces:
        for road in ENV_ROADS:
            venv = qcar_gym.make_batched_vec_env(16, seed=seed, surface=surface, road=road)
            space = venv.observation_space
            obs = venv.reset()
            rng = np.random.default_rng(seed)
            for _ in range(per_case // 16):
                obs, _, dones, _ = venv.step(rng.uniform(-1, 1, (16, 1)).astype(np.float32))
                bad_finite += int(np.sum(~np.all(np.isfinite(obs), axis=1)))
                bad_space += int(np.sum(np.any((obs < space.low) | (obs > space.high), axis=1)))
                episodes += int(dones.sum())
    steps = (per_case // 16) * 16 * len(surfaces) * len(ENV_ROADS)
    return {
        "steps": steps,
        "episodes": episodes,
        "non_finite_observations": bad_finite,
        "observations_outside_space": bad_space,
        "seconds": time.perf_counter() - start,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000, help="single-env steps")
    parser.add_argument("--batch-steps", type=int, default=2_000, help="batched steps per size")
    parser.add_argument("--robustness-steps", type=int, default=1_000_000)
    parser.add_argument("--json", help="also write the results to this JSON file")
    args = parser.parse_args(argv)
    print(
        f"machine: {platform.machine()} {platform.processor()}, {os.cpu_count()} CPUs, "
        f"python {platform.python_version()}"
    )
    single_env_rate(2_000)  # warm-up: compiles the kernels
    batched_rate(4, 10)
    results: dict = {"single_env_steps_per_s": single_env_rate(args.steps)}
    rate = results["single_env_steps_per_s"]
    print(f"single env (gymnasium.make, random actions): {rate:,.0f} steps/s")
    for n in (1, 16, 64, 256):
        rate = batched_rate(n, args.batch_steps)
        results[f"batched_{n}_car_steps_per_s"] = rate
        print(f"batched env, {n:3d} cars: {rate:,.0f} car-steps/s")
    if args.robustness_steps > 0:
        r = robustness(args.robustness_steps)
        results["robustness"] = r
        print(
            f"robustness: {r['steps']:,} random-action steps, {r['episodes']} episodes, "
            f"{r['non_finite_observations']} non-finite, {r['observations_outside_space']} "
            f"outside the space ({r['seconds']:.0f} s)"
        )
    if args.json:
        tmp = args.json + ".tmp"
        with open(tmp, "w") as f:
            json.dump(results, f, indent=2)
        os.replace(tmp, args.json)


if __name__ == "__main__":
    main()
