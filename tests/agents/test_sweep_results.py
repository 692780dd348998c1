"""agents.sweep.results and agents.sweep.plots: the outputs of a sweep from its trial rows
(made up here; no Ray, no training)."""

from __future__ import annotations

import csv
import json
import math
from contextlib import contextmanager
from pathlib import Path

import pytest
import yaml

import qcar_gym
from agents.sweep import SweepSettings
from agents.sweep.plots import plot_objective
from agents.sweep.results import (
    TrialRow,
    best_row,
    columns,
    copy_run_folder,
    print_best,
    print_study,
    print_trials,
    study_summary,
    write_best_hyperparams,
    write_results,
    write_study,
)
from agents.training import PROJECT_SECTION, load_hyperparams
from qcar_gym.files import locked_folder

#: A plain PPO entry (no DAgger warm start): the base of these sweeps, apart from the shipped
#: agents/hyperparams/ppo.yml and its values.
PLAIN_PPO = """\
QuarterCarBrake-v0:
  policy: MlpPolicy
  n_envs: 128
  n_steps: 128
  batch_size: 4096
  n_epochs: 10
  learning_rate: lin_2e-4
  gamma: 0.98
  normalize: {norm_obs: true, norm_reward: true}
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.5}
  env_kwargs: {control_period: 0.01}
"""
#: The project's section with a tiny DAgger warm start (agents.distillation).
DISTILL_SECTION = f"{PROJECT_SECTION}:\n  distill: {{rounds: 1, steps: 64, envs: 2}}\n"
SPACE = """\
QuarterCarBrake-v0:
  learning_rate: {loguniform: [5.0e-5, 1.0e-3], schedule: lin}
  batch_size: {choice: [1024, 4096]}
  env_kwargs:
    reward_slip_weight: {uniform: [0.5, 4.0]}
"""
NAMES = ("learning_rate", "batch_size", "env_kwargs.reward_slip_weight")


class FolderCheckpoint:
    """A stand-in for a Tune checkpoint: a local folder."""

    def __init__(self, path: Path):
        self.path = path

    @contextmanager
    def as_directory(self):
        yield str(self.path)


def _settings(tmp_path: Path, base: str = PLAIN_PPO) -> SweepSettings:
    hyperparams, space = tmp_path / "base.yml", tmp_path / "space.yml"
    hyperparams.write_text(base)
    space.write_text(SPACE)
    return SweepSettings.from_options(
        hyperparams=hyperparams, space=space, trials=5, timesteps=4096, n_envs=4
    )


@pytest.fixture
def settings(tmp_path) -> SweepSettings:
    return _settings(tmp_path)


def _run_folder(path: Path, marker: str) -> Path:
    (path / "best").mkdir(parents=True)
    (path / "model.zip").write_text(marker)
    (path / "best" / "model.zip").write_text(marker)
    (path / ".lock").write_text("123\n")
    return path


def _rows(tmp_path: Path) -> list[TrialRow]:
    def config(rate, batch, slip):
        return dict(zip(NAMES, (rate, batch, slip), strict=True))

    return [
        TrialRow(
            "t0",
            "finished",
            0,
            config(2e-4, 4096, 2.0),
            default=True,
            best_distance_ratio=1.08,
            final_distance_ratio=1.10,
            timesteps=4096,
            validations=4,
            wall_time_s=12.34,
            node="a" * 56,
            host="vm",
            checkpoint=FolderCheckpoint(_run_folder(tmp_path / "run0", "default")),
        ),
        TrialRow(
            "t1",
            "finished",
            0,
            config(5e-4, 1024, 1.0),
            best_distance_ratio=1.03,
            final_distance_ratio=1.05,
            timesteps=4096,
            validations=4,
            wall_time_s=11.0,
            node="b" * 56,
            host="vm",
            checkpoint=FolderCheckpoint(_run_folder(tmp_path / "run1", "best")),
        ),
        TrialRow(
            "t2",
            "stopped",
            0,
            config(1e-4, 1024, 3.0),
            best_distance_ratio=1.01,  # lower, but stopped early: never the best
            final_distance_ratio=1.01,
            timesteps=1024,
            validations=1,
            wall_time_s=3.0,
            node="a" * 56,
            host="vm",
        ),
        TrialRow(
            "t3",
            "failed",
            0,
            config(9e-4, 4096, 0.7),
            error="ValueError: diverged",
        ),
        TrialRow("t4", "pending", 0, config(6e-5, 1024, 0.9)),
    ]


def test_results_csv_has_one_row_per_trial_with_its_configuration(tmp_path):
    rows = _rows(tmp_path)
    write_results(rows, NAMES, tmp_path / "results.csv")
    with open(tmp_path / "results.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert list(table[0]) == columns(NAMES)
    assert [r["trial"] for r in table] == ["t0", "t1", "t2", "t3", "t4"]
    assert [r["status"] for r in table] == ["finished", "finished", "stopped", "failed", "pending"]
    first = table[0]
    assert first["default"] == "1" and first["batch_size"] == "4096"
    assert float(first["learning_rate"]) == 2e-4
    assert float(first["final_distance_ratio"]) == 1.10 and first["wall_time_s"] == "12.3"
    assert first["node"] == "a" * 56 and first["error"] == ""
    assert table[3]["error"] == "ValueError: diverged" and table[3]["final_distance_ratio"] == ""
    assert table[4]["timesteps"] == "0"


def test_the_best_trial_is_the_finished_one_with_the_lowest_final_ratio(tmp_path):
    rows = _rows(tmp_path)
    assert best_row(rows).trial == "t1"
    assert best_row([r for r in rows if r.status != "finished"]) is None


def test_best_yml_trains_the_best_trial_again(settings, tmp_path, capsys):
    rows = _rows(tmp_path)
    entry = write_best_hyperparams(settings, rows[1], rows[0], tmp_path / "best.yml")
    loaded = load_hyperparams("ppo", tmp_path / "best.yml")
    assert loaded == entry
    assert loaded["learning_rate"] == "lin_0.0005" and loaded["batch_size"] == 1024
    assert loaded["env_kwargs"]["reward_slip_weight"] == 1.0
    assert (loaded["n_timesteps"], loaded["n_envs"]) == (4096, 4)
    assert loaded["gamma"] == 0.98 and "distill" not in loaded, "the base entry's other values"
    header = (tmp_path / "best.yml").read_text().split("\nQuarterCarBrake-v0:")[0]
    assert (
        "(t1, seed 0)" in header
        and "1.0500" in header
        and "(trial t0, finished at 4096 steps): 1.1000" in header
    )
    print_best(settings, rows[1], rows[0])
    printed = capsys.readouterr().out
    assert "best (t1)" in printed and "default (t0)" in printed and "1.0500" in printed


def test_best_yml_keeps_the_warm_start_in_the_project_section(tmp_path):
    settings = _settings(tmp_path, PLAIN_PPO + DISTILL_SECTION)
    rows = _rows(tmp_path)
    entry = write_best_hyperparams(settings, rows[1], rows[0], tmp_path / "best.yml")
    assert entry["distill"] == {"rounds": 1, "steps": 64, "envs": 2}
    document = yaml.safe_load((tmp_path / "best.yml").read_text())
    assert list(document) == [qcar_gym.ENV_ID, PROJECT_SECTION], "the Zoo's layout"
    assert document[PROJECT_SECTION] == {"distill": entry["distill"]}
    assert "distill" not in document[qcar_gym.ENV_ID]
    assert load_hyperparams("ppo", tmp_path / "best.yml") == entry


def test_the_best_run_folder_is_copied_as_one_set_without_its_lock(tmp_path):
    rows = _rows(tmp_path)
    out = tmp_path / "sweep" / "best"
    copy_run_folder(rows[0].checkpoint, out)
    assert (out / "model.zip").read_text() == "default" and not (out / ".lock").exists()
    (out / "stale.txt").write_text("from an older sweep")
    copy_run_folder(rows[1].checkpoint, out)
    assert (out / "model.zip").read_text() == "best"
    assert (out / "best" / "model.zip").read_text() == "best"
    assert not (out / "stale.txt").exists(), "the old copy is replaced as a whole"
    assert not list(out.parent.glob(".*.tmp")), "no temporary left"


def test_a_best_folder_in_use_is_not_replaced(tmp_path):
    rows = _rows(tmp_path)
    out = tmp_path / "sweep" / "best"
    copy_run_folder(rows[0].checkpoint, out)
    # the lock is this process's own: check_unlocked sees it through a second descriptor
    with locked_folder(out), pytest.raises(RuntimeError, match="in use"):
        copy_run_folder(rows[1].checkpoint, out)
    assert (out / "model.zip").read_text() == "default"


def test_the_objective_plot_has_a_panel_per_hyperparameter(settings, tmp_path):
    rows = _rows(tmp_path)
    path = tmp_path / "objective.png"
    assert plot_objective(settings, rows, rows[1], path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not plot_objective(settings, [rows[3], rows[4]], None, tmp_path / "none.png")
    assert not (tmp_path / "none.png").exists()


def test_the_trials_table_lists_the_best_first(tmp_path, capsys):
    print_trials(_rows(tmp_path), plain=True)
    lines = [
        line
        for line in capsys.readouterr().out.splitlines()
        if line[:2] in ("t0", "t1", "t2", "t3", "t4")
    ]
    assert [line.split()[0] for line in lines] == ["t1", "t0", "t2", "t3", "t4"]
    assert "(default)" in lines[1]


def test_a_study_reports_the_iqm_over_its_finished_seeds(tmp_path, capsys):
    base = tmp_path / "base.yml"
    base.write_text(PLAIN_PPO)
    settings = SweepSettings.from_options(hyperparams=base, seeds=(0, 1, 2, 3, 4), timesteps=4096)
    finals = [1.10, 1.02, 1.04, 1.30, 1.06]
    rows = [
        TrialRow(
            f"s{seed}",
            "finished",
            seed,
            {"seed": seed},
            best_distance_ratio=value - 0.01,
            final_distance_ratio=value,
        )
        for seed, value in enumerate(finals)
    ] + [TrialRow("s5", "failed", 5, {"seed": 5}, error="RuntimeError: x")]
    summary = study_summary(settings, rows)
    assert summary.finished == (0, 1, 2, 3, 4)
    # the IQM of 5 values cuts the lowest and the highest: mean of 1.04, 1.06, 1.10
    assert math.isclose(summary.final.value, (1.04 + 1.06 + 1.10) / 3)
    assert summary.final.low <= summary.final.value <= summary.final.high
    assert summary.final.low >= 1.02 and summary.final.high <= 1.30
    write_study(summary, rows, tmp_path / "study.json")
    data = json.loads((tmp_path / "study.json").read_text())
    assert data["finished_seeds"] == [0, 1, 2, 3, 4]
    assert data["final_distance_ratio_iqm"]["value"] == pytest.approx(summary.final.value)
    assert data["per_seed"]["5"] == {
        "status": "failed",
        "final_distance_ratio": None,
        "best_distance_ratio": None,
    }
    print_study(summary, plain=True)
    assert "IQM [95 % CI] over 5 seeds" in capsys.readouterr().out
    assert study_summary(settings, rows[5:]) is None
