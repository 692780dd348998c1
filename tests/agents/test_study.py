"""agents.study: a multi-seed study trains each seed once, evaluates it and reports them."""

from __future__ import annotations

import json

import pytest
import torch

from agents.study import QUALITY_BAR, run_study
from qcar_gym.evaluation import EvaluationGrid

TINY_YAML = """\
QuarterCarBrake-v0:
  n_timesteps: 512
  n_envs: 2
  n_steps: 128
  batch_size: 256
  n_epochs: 1
  learning_rate: !!float 3e-4
  normalize: {norm_obs: true, norm_reward: true}
  policy_kwargs: {net_arch: [16]}
  env_kwargs: {control_period: 0.01}
"""
GRID = EvaluationGrid(surfaces=("dry", "snow"), speeds_kmh=(60.0,), roads=("flat",), episodes=2)


@pytest.mark.slow
def test_a_two_seed_study_writes_its_report_and_keeps_finished_seeds(tmp_path, capsys):
    torch.set_num_threads(1)
    hyperparams = tmp_path / "tiny.yml"
    hyperparams.write_text(TINY_YAML)
    out = tmp_path / "study"
    document = run_study([3, 4], out, hyperparams=hyperparams, grid=GRID, shipped=4,
                         progress=False)  # fmt: skip
    for name in ("study.json", "study.md", "learning_curves.png"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "learning_curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((out / "study.json").read_text()) == document
    seeds = document["seeds"]
    assert [s["seed"] for s in seeds] == [3, 4] and document["shipped_seed"] == 4
    for entry in seeds:
        assert entry["num_timesteps"] == 512 and entry["wall_time_s"] > 0.0
        assert entry["distance_ratio"] == pytest.approx(
            (entry["distance_ratio_dry"] + entry["distance_ratio_snow"]) / 2
        )
        reached = entry["quality_timesteps"] is not None
        assert reached == (entry["quality_wall_time_s"] is not None)
    statistics = document["statistics"]
    assert set(statistics) == {"all", "dry", "snow"}
    iqm = statistics["all"]["iqm"]
    assert iqm["ci_low"] <= iqm["value"] <= iqm["ci_high"]
    assert document["quality_bar"] == QUALITY_BAR
    assert "4 (shipped)" in (out / "study.md").read_text()
    # a second call trains nothing again: the finished seeds are kept
    capsys.readouterr()
    again = run_study([3, 4], out, hyperparams=hyperparams, grid=GRID, progress=False)
    assert "finished before" in capsys.readouterr().out
    assert again["seeds"][0]["distance_ratio"] == seeds[0]["distance_ratio"]


def test_seeds_must_be_distinct(tmp_path):
    with pytest.raises(ValueError, match="distinct"):
        run_study([1, 1], tmp_path, grid=GRID, progress=False)
