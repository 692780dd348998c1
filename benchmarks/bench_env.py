"""Env throughput, scale and robustness benchmark: ``python benchmarks/bench_env.py``.

Measures in one run (after a warm-up that compiles the kernels), so the figures compare:

* a single ``QuarterCarBrake-v0`` through ``gymnasium.make`` (with its wrappers), random actions,
  in steps per second;
* the batched SB3 VecEnv with 16 / 64 / 256 cars, with each kernel (``auto``, ``serial``,
  ``parallel``), and Gymnasium's native vector env with 256 cars, in car-steps per second;
* ``--breakdown``: where a step of 256 batched cars goes (kernel, new episodes, Python);
* ``--scale 1000,10000,100000``: the batched env with that many cars on ISO class A roads from
  a pool of 64 (``road_pool``): memory per car beyond the shared road tables, and car-steps/s;
* robustness: ``--robustness-steps`` (default 10⁶) steps with random actions over all surfaces and
  roads, counting non-finite observations and observations outside the observation space.

Run it alone: numba's thread pool slows down badly when another CPU-bound process runs.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from typing import Any

import gymnasium as gym
import numpy as np

import qcar_gym
from qcar_gym.envs.episode import ENV_ROADS
from qcar_gym.files import write_json
from qcar_gym.reporting import print_table, progress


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


def _timed_steps(step: Any, num_envs: int, steps: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, size=(steps + 1, num_envs, 1)).astype(np.float32)
    step(actions[0])
    start = time.perf_counter()
    for a in actions[1:]:
        step(a)
    return num_envs * steps / (time.perf_counter() - start)


def batched_rate(num_envs: int, steps: int, kernel: str = "auto", **kwargs: Any) -> float:
    """Car-steps/s of the SB3 VecEnv."""
    venv = qcar_gym.make_batched_vec_env(num_envs, seed=0, kernel=kernel, **kwargs)
    venv.reset()
    return _timed_steps(venv.step, num_envs, steps, seed=0)


def vector_rate(num_envs: int, steps: int) -> float:
    """Car-steps/s of the Gymnasium vector env (next-step autoreset, full infos)."""
    env = gym.make_vec(qcar_gym.ENV_ID, num_envs, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    return _timed_steps(env.step, num_envs, steps, seed=0)


def step_breakdown(num_envs: int, steps: int, seed: int = 0) -> dict[str, float]:
    """Where a batched step goes [µs per step]: the compiled kernel, the new episodes of the cars
    that stopped (``CarBatch.start``) and the Python around them; random actions."""
    venv = qcar_gym.make_batched_vec_env(num_envs, seed=seed)
    venv.reset()
    batch = venv.vector.batch
    spent = {"kernel": 0.0, "new_episodes": 0.0}
    starts = [0]
    kernel, start = batch.step, batch.start

    def timed_kernel() -> None:
        t = time.perf_counter()
        kernel()
        spent["kernel"] += time.perf_counter() - t

    def timed_start(car: int) -> None:
        t = time.perf_counter()
        start(car)
        spent["new_episodes"] += time.perf_counter() - t
        starts[0] += 1

    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, size=(steps + 200, num_envs, 1)).astype(np.float32)
    for a in actions[:200]:  # past the first episodes' starts
        venv.step(a)
    batch.step, batch.start = timed_kernel, timed_start  # type: ignore[method-assign]
    t0 = time.perf_counter()
    for a in actions[200:]:
        venv.step(a)
    total = time.perf_counter() - t0
    per_step = {k: v / steps * 1e6 for k, v in spent.items()}
    per_step["python"] = total / steps * 1e6 - sum(per_step.values())
    per_step["new_episodes_per_step"] = starts[0] / steps
    per_step["car_steps_per_s"] = num_envs * steps / total
    return per_step


def scale(num_envs: int, steps: int) -> dict[str, float]:
    """Memory per car (beyond the shared road tables) and car-steps/s with many cars."""
    start = time.perf_counter()
    venv = qcar_gym.make_batched_vec_env(num_envs, seed=0, road="iso_a", road_pool=64)
    venv.reset()
    reset_s = time.perf_counter() - start
    batch = venv.vector.batch
    per_car = (batch.memory_bytes - batch.roads.tables.nbytes) / num_envs
    return {
        "cars": num_envs,
        "bytes_per_car": per_car,
        "road_tables_mib": batch.roads.tables.nbytes / 2**20,
        "reset_s": reset_s,
        "car_steps_per_s": _timed_steps(venv.step, num_envs, steps, seed=0),
    }


def robustness(total_steps: int, seed: int = 0, show_progress: bool = True) -> dict:
    """Random actions over every surface and road; count bad observations."""
    surfaces = ("dry", "wet", "snow", "ice", "random")
    bad_finite = bad_space = episodes = 0
    per_case = max(total_steps // (len(surfaces) * len(ENV_ROADS)), 1)
    start = time.perf_counter()
    cases = [(s, r) for s in surfaces for r in ENV_ROADS]
    with progress(len(cases), "robustness", disable=not show_progress) as bar:
        for surface, road in cases:
            venv = qcar_gym.make_batched_vec_env(16, seed=seed, surface=surface, road=road)
            space = venv.observation_space
            rng = np.random.default_rng(seed)
            venv.reset()
            for _ in range(per_case // 16):
                obs, _, dones, _ = venv.step(rng.uniform(-1, 1, (16, 1)).astype(np.float32))
                bad_finite += int(np.sum(~np.all(np.isfinite(obs), axis=1)))
                bad_space += int(np.sum(np.any((obs < space.low) | (obs > space.high), axis=1)))
                episodes += int(dones.sum())
            bar.advance()
    steps = (per_case // 16) * 16 * len(cases)
    return {
        "steps": steps,
        "episodes": episodes,
        "non_finite_observations": bad_finite,
        "observations_outside_space": bad_space,
        "seconds": time.perf_counter() - start,
    }


def _throughput(args: argparse.Namespace) -> tuple[dict[str, float], list[list[str]]]:
    results = {"single_env_steps_per_s": single_env_rate(args.steps)}
    rows = [["single env (gymnasium.make)", "1", "-", f"{results['single_env_steps_per_s']:,.0f}"]]
    for n in (16, 64, 256):
        for kernel in ("auto", "serial", "parallel"):
            rate = batched_rate(n, args.batch_steps, kernel)
            results[f"batched_{n}_{kernel}_car_steps_per_s"] = rate
            rows.append(["batched SB3 VecEnv", str(n), kernel, f"{rate:,.0f}"])
    rate = vector_rate(256, args.batch_steps)
    results["vector_env_256_car_steps_per_s"] = rate
    rows.append(["Gymnasium vector env", "256", "auto", f"{rate:,.0f}"])
    return results, rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000, help="single-env steps")
    parser.add_argument("--batch-steps", type=int, default=2_000, help="batched steps per size")
    parser.add_argument("--robustness-steps", type=int, default=1_000_000)
    parser.add_argument(
        "--scale", default="", help="car counts for the scale test, e.g. 1000,10000"
    )
    parser.add_argument("--scale-steps", type=int, default=20, help="steps per scale test")
    parser.add_argument(
        "--breakdown", action="store_true",
        help="also time the parts of a 256-car step (kernel, new episodes, Python)",
    )  # fmt: skip
    parser.add_argument("--json", help="also write the results to this JSON file")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    print(
        f"machine: {platform.machine()} {platform.processor()}, {os.cpu_count()} CPUs, "
        f"python {platform.python_version()}"
    )
    single_env_rate(2_000)  # warm-up: compiles the kernels
    batched_rate(32, 10, "auto")
    results, rows = _throughput(args)
    print_table("Env throughput (random actions)", ["env", "cars", "kernel", "steps/s"], rows)
    if args.breakdown:
        parts = step_breakdown(256, args.batch_steps)
        results["breakdown_256"] = parts
        print(
            f"256-car step: kernel {parts['kernel']:.0f} µs + new episodes "
            f"{parts['new_episodes']:.0f} µs ({parts['new_episodes_per_step']:.3f} per step) + "
            f"Python {parts['python']:.0f} µs ({parts['car_steps_per_s']:,.0f} car-steps/s)"
        )
    counts = [int(c) for c in args.scale.split(",") if c.strip()]
    if counts:
        scaled = [scale(n, args.scale_steps) for n in counts]
        results["scale"] = scaled
        print_table(
            "Scale: ISO class A roads from a pool of 64",
            ["cars", "bytes/car", "road tables [MiB]", "reset [s]", "car-steps/s"],
            [
                [f"{s['cars']:,}", f"{s['bytes_per_car']:,.0f}", f"{s['road_tables_mib']:.1f}",
                 f"{s['reset_s']:.1f}", f"{s['car_steps_per_s']:,.0f}"]
                for s in scaled
            ],
        )  # fmt: skip
    if args.robustness_steps > 0:
        r = robustness(args.robustness_steps, show_progress=not args.no_progress)
        results["robustness"] = r
        print(
            f"robustness: {r['steps']:,} random-action steps, {r['episodes']} episodes, "
            f"{r['non_finite_observations']} non-finite, {r['observations_outside_space']} "
            f"outside the space ({r['seconds']:.0f} s)"
        )
    if args.json:
        write_json(args.json, results)


if __name__ == "__main__":
    main()
