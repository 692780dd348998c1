"""Evaluate ABS controllers on QuarterCarBrake-v0: stopping distances, ε and UN R13-H checks.

``python evaluate.py`` evaluates the shipped pretrained policy (agents/pretrained) and the
baselines (locked wheel, rule-based ABS, slip oracle) on the default grid: surfaces dry, wet,
snow, ice × v0 50, 80, 110, 130 km/h × roads flat and iso_b × 3 episodes (seeds). Each
controller runs at its own setting: the policy with the env arguments it was trained with, the
rule-based ABS on the production-sensor observation, the others on the default env.

Writes to ``--out`` (default runs/evaluate): ``episodes.csv`` (one row per stop),
``summary.csv`` / ``summary.json`` / ``summary.md`` (per surface and controller),
``r13h.json`` (adhesion utilisation ε per surface and the μ-jump tests), and the plots
``stopping_distance.png`` and ``time_histories.png``. Exit code 2 on bad arguments or an
unloadable model; nothing in ``--out`` is overwritten then.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import qcar_gym
from agents import LockedWheel, OracleSlipController, RuleBasedABS, load_policy, run_episode
from agents.policy import PolicyLoadError
from qcar_gym.envs import QuarterCarBrakeEnv
from qcar_gym.files import atomic_write_bytes, save_figure
from qcar_gym.metrics import (
    JUMP_SETTLE,
    JUMP_WINDOW,
    LOCK_MIN_DURATION,
    jump_time,
    longest_lock,
    mean_deceleration,
    stop_metrics,
)
from qcar_gym.model.parameters import SURFACES

CONTROLLER_NAMES = ("policy", "locked", "rule_based", "oracle")
LABELS = {
    "policy": "PPO policy",
    "locked": "locked wheel",
    "rule_based": "rule-based ABS",
    "oracle": "slip oracle",
}
DEFAULT_SPEEDS = (50.0, 80.0, 110.0, 130.0)  # [km/h]
DEFAULT_ROADS = ("flat", "iso_b")
#: μ-jump tests at 50 km/h (UN R13-H annex 6): dry → ice after 3 m, ice → dry after 20 m.
JUMP_SPEED = 50.0 / 3.6
HIGH_TO_LOW = {"surface": "dry", "mu_jump": {"x": 3.0, "surface": "ice"}}
LOW_TO_HIGH = {"surface": "ice", "mu_jump": {"x": 20.0, "surface": "dry"}}
EPSILON_REQUIRED = 0.75  # UN R13-H


@dataclass
class Controller:
    """A named controller with the env arguments it runs with."""

    name: str
    env_kwargs: dict[str, Any]
    make: Callable[[QuarterCarBrakeEnv], Any]


def _csv_list(text: str, kind: Callable[[str], Any] = str) -> list:
    return [kind(part.strip()) for part in text.split(",") if part.strip()]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description="Evaluate ABS controllers on QuarterCarBrake-v0.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--model", help="run folder or model .zip (default: agents/pretrained)")
    parser.add_argument(
        "--controllers", default=",".join(CONTROLLER_NAMES), help="comma list of controllers"
    )
    parser.add_argument("--surfaces", default="dry,wet,snow,ice", help="comma list of surfaces")
    parser.add_argument(
        "--speeds", default=",".join(f"{v:g}" for v in DEFAULT_SPEEDS), help="v0 list [km/h]"
    )
    parser.add_argument("--roads", default=",".join(DEFAULT_ROADS), help="comma list of roads")
    parser.add_argument("--episodes", type=int, default=3, help="episodes (seeds) per cell")
    parser.add_argument("--seed", type=int, default=1000, help="first seed")
    parser.add_argument("--out", default="runs/evaluate", help="output folder")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser.parse_args(argv)


def validate(args: argparse.Namespace) -> dict[str, Any]:
    """Parse the lists; ``ValueError`` naming a bad entry and what is allowed."""
    controllers = _csv_list(args.controllers)
    for name in controllers:
        if name not in CONTROLLER_NAMES:
            raise ValueError(f"unknown controller {name!r}; allowed: {list(CONTROLLER_NAMES)}")
    surfaces = _csv_list(args.surfaces)
    for name in surfaces:
        if name not in SURFACES:
            raise ValueError(f"unknown surface {name!r}; allowed: {list(SURFACES)}")
    try:
        speeds = _csv_list(args.speeds, float)
    except ValueError:
        raise ValueError(f"--speeds {args.speeds!r} must be numbers in km/h") from None
    for v in speeds:
        if not (math.isfinite(v) and 0.0 < v <= 200.0):
            raise ValueError(f"speed {v!r} km/h is outside the allowed range (0, 200]")
    roads = _csv_list(args.roads)
    for name in roads:
        if name not in ("flat", "iso_a", "iso_b"):
            raise ValueError(f"unknown road {name!r}; allowed: ['flat', 'iso_a', 'iso_b']")
    if args.episodes < 1:
        raise ValueError(f"--episodes {args.episodes} must be at least 1")
    if args.seed < 0:
        raise ValueError(f"--seed {args.seed} must be a non-negative integer")
    if not (controllers and surfaces and speeds and roads):
        raise ValueError("controllers, surfaces, speeds and roads must each name at least one")
    return {"controllers": controllers, "surfaces": surfaces, "speeds": speeds, "roads": roads}


def build_controllers(names: list[str], model_path: str | None) -> list[Controller]:
    controllers = []
    for name in names:
        if name == "policy":
            policy = load_policy(model_path)
            LABELS["policy"] = f"{policy.config.get('algo', 'ppo').upper()} policy"
            controllers.append(Controller(name, dict(policy.env_kwargs), lambda env, p=policy: p))
        elif name == "locked":
            controllers.append(Controller(name, {}, LockedWheel))
        elif name == "rule_based":
            controllers.append(Controller(name, {"observation": "sensors"}, RuleBasedABS))
        else:
            controllers.append(Controller(name, {}, OracleSlipController))
    return controllers


def run_stop(controller: Controller, options: dict[str, Any], seed: int) -> dict[str, Any]:
    """One stop of ``controller`` with the reset ``options``; its metrics and histories."""
    env = QuarterCarBrakeEnv(**controller.env_kwargs)
    agent = controller.make(env)
    result = run_episode(env, agent, seed=seed, options=options)
    metrics = stop_metrics(
        result["time"],
        result["vehicle_speed"],
        result["slip"],
        result["slip_target"],
        result["brake_torque"],
        result["stopping_distance"],
        result["d_ideal"],
        result["mu_peak"],
    )
    env.close()
    return {"metrics": metrics.as_dict(), "result": result}


def mu_jump_tests(controller: Controller, seed: int) -> dict[str, Any]:
    """High→low (no wheel lock) and low→high (deceleration rises) at 50 km/h, flat road."""
    out: dict[str, Any] = {}
    high = run_stop(controller, {"v0": JUMP_SPEED, "road": "flat", **HIGH_TO_LOW}, seed)["result"]
    t_jump = jump_time(high["time"], high["distance"], HIGH_TO_LOW["mu_jump"]["x"])
    lock = longest_lock(high["time"], high["slip"], t_jump) if np.isfinite(t_jump) else 0.0
    out["high_to_low"] = {
        "jump_time": t_jump,
        "longest_lock_after_jump": lock,
        "pass": bool(np.isfinite(t_jump) and lock < LOCK_MIN_DURATION),
    }
    low = run_stop(controller, {"v0": JUMP_SPEED, "road": "flat", **LOW_TO_HIGH}, seed)["result"]
    t_jump = jump_time(low["time"], low["distance"], LOW_TO_HIGH["mu_jump"]["x"])
    before = mean_deceleration(low["time"], low["vehicle_speed"], t_jump - JUMP_WINDOW, t_jump)
    after = mean_deceleration(
        low["time"],
        low["vehicle_speed"],
        t_jump + JUMP_SETTLE,
        t_jump + JUMP_SETTLE + JUMP_WINDOW,
    )
    out["low_to_high"] = {
        "jump_time": t_jump,
        "deceleration_before": before,
        "deceleration_after": after,
        "pass": bool(np.isfinite(before) and np.isfinite(after) and after > 1.5 * before),
    }
    return out


def aggregate(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Means per (surface, controller) of the episode metrics."""
    keys = (
        "stopping_distance",
        "d_ideal",
        "distance_ratio",
        "stopping_time",
        "mean_deceleration",
        "adhesion_utilisation",
        "rms_slip_error",
        "time_locked",
        "peak_brake_torque",
    )
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["surface"], row["controller"]), []).append(row)
    summary = []
    for (surface, controller), items in groups.items():
        entry: dict[str, Any] = {
            "surface": surface,
            "controller": controller,
            "episodes": len(items),
        }
        for key in keys:
            values = np.array([r[key] for r in items], dtype=float)
            entry[key] = float(np.nanmean(values)) if np.any(np.isfinite(values)) else float("nan")
        summary.append(entry)
    return summary


def _csv_bytes(rows: list[dict[str, Any]]) -> bytes:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue().encode()


def _ordered(summary, surfaces: list[str], controllers: list[str]):
    """Rows in the order of the grid's surfaces and controllers."""
    return sorted(
        summary, key=lambda e: (surfaces.index(e["surface"]), controllers.index(e["controller"]))
    )


def markdown_table(
    summary: list[dict[str, Any]], surfaces: list[str], controllers: list[str]
) -> str:
    """Per surface: mean d/d_ideal, ε and time locked of each controller."""
    lines = [
        "| surface | controller | d / d_ideal | stopping distance [m] | ε | RMS λ error "
        "| locked [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for entry in _ordered(summary, surfaces, controllers):
        lines.append(
            f"| {entry['surface']} | {LABELS[entry['controller']]} | {entry['distance_ratio']:.3f} "
            f"| {entry['stopping_distance']:.1f} | {entry['adhesion_utilisation']:.3f} "
            f"| {entry['rms_slip_error']:.3f} | {entry['time_locked']:.2f} |"
        )
    return "\n".join(lines) + "\n"


def print_table(summary, surfaces, controllers, r13h) -> None:
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:  # pragma: no cover - rich is a dependency
        print(markdown_table(summary, surfaces, controllers))
        return
    table = Table(title="Emergency stops: mean per surface (d_ideal = v0²/(2 μ_peak g))")
    for column in (
        "surface",
        "controller",
        "d/d_ideal",
        "distance [m]",
        "ε",
        "RMS λ err",
        "locked [s]",
    ):
        table.add_column(column, justify="right")
    for entry in _ordered(summary, surfaces, controllers):
        table.add_row(
            entry["surface"],
            LABELS[entry["controller"]],
            f"{entry['distance_ratio']:.3f}",
            f"{entry['stopping_distance']:.1f}",
            f"{entry['adhesion_utilisation']:.3f}",
            f"{entry['rms_slip_error']:.3f}",
            f"{entry['time_locked']:.2f}",
        )
    console = Console()
    console.print(table)
    checks = Table(title="UN R13-H style checks (MODEL.md §8)")
    for column in (
        "controller",
        "ε ≥ 0.75 on every surface",
        "high→low: no lock",
        "low→high: decel rises",
    ):
        checks.add_column(column)
    for name, r in r13h.items():
        eps = ", ".join(f"{s} {v:.2f}" for s, v in r["epsilon"].items())
        h2l, l2h = r["mu_jump"]["high_to_low"], r["mu_jump"]["low_to_high"]
        checks.add_row(
            LABELS[name],
            f"{'PASS' if r['epsilon_pass'] else 'FAIL'} ({eps})",
            f"{'PASS' if h2l['pass'] else 'FAIL'} "
            f"(longest lock {h2l['longest_lock_after_jump']:.2f} s)",
            f"{'PASS' if l2h['pass'] else 'FAIL'} ({l2h['deceleration_before']:.1f} → "
            f"{l2h['deceleration_after']:.1f} m/s²)",
        )
    console.print(checks)


def plot(rows, histories, controllers, surfaces, speeds, out: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    colours = {"policy": "C0", "locked": "C3", "rule_based": "C2", "oracle": "C1"}
    fig = Figure(figsize=(4.2 * len(surfaces), 4.2), dpi=110)
    FigureCanvasAgg(fig)
    width = 0.8 / len(controllers)
    for i, surface in enumerate(surfaces):
        ax = fig.add_subplot(1, len(surfaces), i + 1)
        for j, name in enumerate(controllers):
            means = [
                np.mean(
                    [
                        r["stopping_distance"]
                        for r in rows
                        if r["surface"] == surface and r["controller"] == name and r["v0_kmh"] == v
                    ]
                )
                for v in speeds
            ]
            ax.bar(
                np.arange(len(speeds)) + (j - (len(controllers) - 1) / 2) * width,
                means,
                width,
                color=colours[name],
                label=LABELS[name],
            )
        ideal = [
            np.mean([r["d_ideal"] for r in rows if r["surface"] == surface and r["v0_kmh"] == v])
            for v in speeds
        ]
        ax.scatter(
            np.arange(len(speeds)), ideal, marker="_", s=900, color="k", zorder=3, label="d_ideal"
        )
        ax.set_xticks(np.arange(len(speeds)), [f"{v:g}" for v in speeds])
        ax.set_xlabel("v0 [km/h]")
        ax.set_ylabel("stopping distance [m]")
        ax.set_title(surface)
        ax.grid(axis="y", alpha=0.3)
    fig.axes[0].legend(fontsize=8)
    fig.suptitle("Mean stopping distance per surface, speed and controller (roads averaged)")
    fig.tight_layout()
    save_figure(fig, out / "stopping_distance.png")

    fig = Figure(figsize=(15, 3.4 * len(surfaces)), dpi=100)
    FigureCanvasAgg(fig)
    for i, surface in enumerate(surfaces):
        axes = [fig.add_subplot(len(surfaces), 3, 3 * i + k + 1) for k in range(3)]
        for name in controllers:
            h = histories.get((surface, name))
            if h is None:
                continue
            c = colours[name]
            axes[0].plot(
                h["time"], np.asarray(h["vehicle_speed"]) * 3.6, color=c, label=LABELS[name]
            )
            axes[0].plot(
                h["time"], np.asarray(h["wheel_speed"]) * h["radius"] * 3.6, color=c, ls=":"
            )
            axes[1].plot(h["time"], h["slip"], color=c)
            axes[2].plot(h["time"], np.abs(h["brake_torque"]), color=c)
        first = histories.get((surface, controllers[0]))
        if first is not None:
            axes[1].plot(first["time"], first["slip_target"], color="k", ls="--", label="λ*")
        axes[0].set_ylabel(f"{surface}\nspeed [km/h]")
        axes[1].set_ylabel("slip λ")
        axes[1].set_ylim(-0.02, 1.02)
        axes[2].set_ylabel("|T_B| [Nm]")
        for ax in axes:
            ax.grid(alpha=0.3)
            ax.set_xlabel("time [s]")
        if i == 0:
            axes[0].legend(fontsize=8, title="solid: vehicle, dotted: wheel")
            axes[1].legend(fontsize=8)
    fig.suptitle("One stop per surface (flat road): speeds, slip with λ*, brake torque")
    fig.tight_layout()
    save_figure(fig, out / "time_histories.png")


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        grid = validate(args)
        controllers = build_controllers(grid["controllers"], args.model)
    except (ValueError, PolicyLoadError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cells = [
        (surface, v, road, k)
        for surface in grid["surfaces"]
        for v in grid["speeds"]
        for road in grid["roads"]
        for k in range(args.episodes)
    ]
    total = len(cells) * len(controllers) + 2 * len(controllers)
    rows: list[dict[str, Any]] = []
    histories: dict[tuple[str, str], dict[str, Any]] = {}
    radius = QuarterCarBrakeEnv().config[qcar_gym.envs.kernel.K_WHEEL_RADIUS]
    history_speed = min(grid["speeds"], key=lambda v: abs(v - 110.0))
    r13h: dict[str, Any] = {}
    from tqdm import tqdm

    with tqdm(total=total, disable=args.no_progress, desc="stops", unit="stop") as bar:
        for controller in controllers:
            for surface, v, road, k in cells:
                options = {"surface": surface, "v0": v / 3.6, "road": road}
                stop = run_stop(controller, options, args.seed + k)
                rows.append(
                    {
                        "controller": controller.name,
                        "surface": surface,
                        "v0_kmh": v,
                        "road": road,
                        "episode": k,
                        "seed": args.seed + k,
                        **stop["metrics"],
                    }
                )
                if road == "flat" and v == history_speed and k == 0:
                    histories[(surface, controller.name)] = {**stop["result"], "radius": radius}
                bar.update()
            jumps = mu_jump_tests(controller, args.seed)
            bar.update(2)
            epsilon = {
                s: float(
                    np.nanmean(
                        [
                            r["adhesion_utilisation"]
                            for r in rows
                            if r["controller"] == controller.name and r["surface"] == s
                        ]
                    )
                )
                for s in grid["surfaces"]
            }
            r13h[controller.name] = {
                "epsilon": epsilon,
                "epsilon_pass": all(e >= EPSILON_REQUIRED for e in epsilon.values()),
                "mu_jump": jumps,
            }
    summary = aggregate(rows)
    print_table(summary, grid["surfaces"], grid["controllers"], r13h)
    atomic_write_bytes(out / "episodes.csv", _csv_bytes(rows))
    atomic_write_bytes(out / "summary.csv", _csv_bytes(summary))
    atomic_write_bytes(
        out / "summary.json",
        json.dumps(
            {
                "grid": grid,
                "episodes": args.episodes,
                "seed": args.seed,
                "model": args.model,
                "summary": summary,
            },
            indent=2,
        ).encode(),
    )
    atomic_write_bytes(
        out / "summary.md", markdown_table(summary, grid["surfaces"], grid["controllers"]).encode()
    )
    atomic_write_bytes(out / "r13h.json", json.dumps(r13h, indent=2).encode())
    plot(rows, histories, grid["controllers"], grid["surfaces"], grid["speeds"], out)
    print(
        f"wrote {out}/: episodes.csv, summary.csv/json/md, r13h.json, stopping_distance.png, "
        "time_histories.png"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
