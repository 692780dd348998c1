"""train.py and evaluate.py end to end on tiny settings, and their error handling."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import evaluate
import train
from agents import load_policy
from agents.policy import PolicyLoadError
from agents.training import HyperparameterError, load_hyperparams

ROOT = Path(__file__).resolve().parents[1]
#: The plumbing of train.py on plain PPO: the shipped ppo.yml would first run its 12-round
#: distillation (minutes; tests/agents/test_distillation.py and the study test cover it).
PLAIN = str(ROOT / "agents" / "hyperparams" / "ppo_plain.yml")
TINY = ["--timesteps", "2048", "--n-envs", "8", "--eval-freq", "1024", "--no-progress"]
TINY += ["--hyperparams", PLAIN]
QUICK_GRID = ["--speeds", "50", "--surfaces", "dry,ice", "--roads", "flat", "--episodes", "1"]
QUICK_GRID += ["--no-robustness"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run") / "ppo"
    code = train.main([*TINY, "--checkpoint-freq", "1024", "--out", str(out)])
    assert code == 0
    return out


def test_tiny_training_saves_model_normaliser_config_and_checkpoints(tiny_run):
    for name in ("model.zip", "vecnormalize.npz", "config.json", "evaluations.npz"):
        assert (tiny_run / name).stat().st_size > 0, name
    assert (tiny_run / "best" / "model.zip").is_file()
    assert sorted(p.name for p in (tiny_run / "checkpoints").iterdir()) == [
        "model_1024_steps.zip",
        "model_2048_steps.zip",
        "model_vecnormalize_1024_steps.npz",
        "model_vecnormalize_2048_steps.npz",
    ]
    assert not list(tiny_run.rglob("*.tmp")), "a temporary file was left behind"
    config = json.loads((tiny_run / "config.json").read_text())
    assert config["algo"] == "ppo" and config["seed"] == 0
    assert config["num_timesteps"] == 2048 and config["interrupted"] is False
    assert config["env_kwargs"]["control_period"] == 0.01
    for package in ("numpy", "torch", "stable_baselines3", "gymnasium", "numba"):
        assert config["versions"][package]


def test_resume_continues_the_step_count(tiny_run, tmp_path):
    out = tmp_path / "resumed"
    total = ["--timesteps", "4096"]  # the total: 2048 before + 2048 now
    assert train.main([*TINY, *total, "--resume", str(tiny_run), "--out", str(out)]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["num_timesteps"] == 4096 and config["timesteps"] == 4096
    assert config["resumed_from"] == str(tiny_run)


def test_resume_from_a_checkpoint(tiny_run, tmp_path):
    checkpoint = tiny_run / "checkpoints" / "model_1024_steps.zip"
    out = tmp_path / "from_checkpoint"
    total = ["--timesteps", str(1024 + 2048)]
    assert train.main([*TINY, *total, "--resume", str(checkpoint), "--out", str(out)]) == 0
    assert json.loads((out / "config.json").read_text())["num_timesteps"] == 1024 + 2048


def test_load_policy_predicts_on_raw_observations(tiny_run):
    policy = load_policy(tiny_run)
    assert policy.env_kwargs == {"control_period": 0.01}
    obs = np.array([0.9, 0.9, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)
    action, state = policy.predict(obs)
    assert action.shape == (1,) and state is None and np.all(np.abs(action) <= 1.0)
    # the checkpoint's own normaliser is found next to it
    checkpoint = load_policy(tiny_run / "checkpoints" / "model_1024_steps.zip")
    assert checkpoint.normalizer is not None


def test_load_policy_from_the_best_folder_keeps_the_run_config(tiny_run):
    policy = load_policy(tiny_run / "best")
    assert policy.path == tiny_run / "best" / "model.zip"
    assert policy.env_kwargs == {"control_period": 0.01} and policy.config["algo"] == "ppo"
    assert policy.normalizer is not None


@pytest.mark.parametrize("option", ["--n-envs", "--timesteps"])
def test_train_rejects_non_positive_counts(tmp_path, option, capsys):
    out = tmp_path / "run"
    assert train.main([option, "0", "--out", str(out)]) == 2
    assert "must be at least 1" in capsys.readouterr().err
    assert not out.exists()


def test_evaluate_writes_every_output(tiny_run, tmp_path):
    out = tmp_path / "eval"
    code = evaluate.main(
        ["--model", str(tiny_run), *QUICK_GRID, "--out", str(out), "--no-progress"]
    )
    assert code == 0
    for name in (
        "episodes.csv",
        "summary.csv",
        "summary.json",
        "summary.md",
        "r13h.json",
        "stopping_distance.png",
        "time_histories.png",
    ):
        assert (out / name).stat().st_size > 0, name
    assert (out / "stopping_distance.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = (out / "episodes.csv").read_text().splitlines()
    assert len(rows) == 1 + 5 * 2  # header + 5 controllers (both policies) × 2 surfaces
    summary = json.loads((out / "summary.json").read_text())["summary"]
    by_key = {(e["surface"], e["controller"]): e for e in summary}
    for surface in ("dry", "ice"):
        locked = by_key[(surface, "locked")]["distance_ratio"]
        oracle = by_key[(surface, "oracle")]["distance_ratio"]
        assert 1.25 < locked < 1.40 and oracle < 1.06, (surface, locked, oracle)
    r13h = json.loads((out / "r13h.json").read_text())
    assert r13h["oracle"]["mu_jump"]["high_to_low"]["pass"] is True
    assert r13h["oracle"]["mu_jump"]["low_to_high"]["pass"] is True
    assert r13h["locked"]["mu_jump"]["high_to_low"]["pass"] is False


def _run_script(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=300
    )


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["--controllers", "policy,magic"], "unknown controller 'magic'"),
        (["--surfaces", "dry,lava"], "unknown surface 'lava'"),
        (["--roads", "gravel"], "unknown road 'gravel'"),
        (["--speeds", "fast"], "must be numbers"),
        (["--speeds", "-5"], "outside the allowed range"),
        (["--episodes", "0"], "at least 1"),
        (["--seed", "-1"], "non-negative"),
    ],
)
def test_evaluate_rejects_bad_arguments_and_writes_nothing(tmp_path, arguments, message, capsys):
    out = tmp_path / "eval"
    assert evaluate.main([*arguments, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_evaluate_missing_and_corrupt_model(tmp_path, tiny_run, capsys):
    out = tmp_path / "eval"
    assert evaluate.main(["--model", str(tmp_path / "nothing"), "--out", str(out)]) == 2
    assert "does not exist" in capsys.readouterr().err
    corrupt = tmp_path / "corrupt"
    corrupt.mkdir()
    (corrupt / "model.zip").write_bytes(b"not a zip file")
    assert evaluate.main(["--model", str(corrupt), "--out", str(out)]) == 2
    assert "corrupt" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(PolicyLoadError, match=r"no model\.zip"):
        load_policy(tmp_path)


LEGACY_HYPERPARAMS = {
    "n_timesteps": 128,
    "n_envs": 2,
    "n_steps": 64,
    "batch_size": 128,
    "n_epochs": 1,
    "gamma": 0.98,
    "normalize": {"norm_obs": True, "norm_reward": True},
    "policy_kwargs": {"net_arch": [16]},
    "env_kwargs": {"control_period": 0.01},
}


@pytest.fixture(scope="module")
def legacy_run(tmp_path_factory) -> Path:
    """A run folder of the old format: SB3's own model.save and a pickled VecNormalize."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    import qcar_gym
    from agents.training import model_arguments, normalize_arguments

    folder = tmp_path_factory.mktemp("legacy") / "run"
    folder.mkdir()
    env_kwargs = LEGACY_HYPERPARAMS["env_kwargs"]
    venv = VecMonitor(qcar_gym.make_batched_vec_env(2, seed=0, **env_kwargs))
    venv = VecNormalize(venv, **normalize_arguments(LEGACY_HYPERPARAMS))
    model = PPO(
        "MlpPolicy", venv, seed=0, device="cpu", **model_arguments("ppo", LEGACY_HYPERPARAMS)
    )
    model.learn(128)
    model.save(folder / "model.zip")
    venv.save(folder / "vecnormalize.pkl")
    config = {  # as train.py writes it
        "algo": "ppo",
        "env_id": qcar_gym.ENV_ID,
        "env_kwargs": env_kwargs,
        "hyperparams": LEGACY_HYPERPARAMS,
        "n_envs": 2,
        "timesteps": 128,
        "seed": 0,
        "resumed_from": None,
        "num_timesteps": 128,
        "interrupted": False,
    }
    (folder / "config.json").write_text(json.dumps(config))
    return folder


def test_old_format_files_need_trust_model(legacy_run, tmp_path, capsys):
    out = tmp_path / "eval"
    grid = ["--controllers", "policy", *QUICK_GRID, "--no-progress", "--out", str(out)]
    assert evaluate.main(["--model", str(legacy_run), *grid]) == 2
    assert "is a pickle" in capsys.readouterr().err and not out.exists()
    assert evaluate.main(["--model", str(legacy_run), "--trust-model", *grid]) == 0
    assert len((out / "episodes.csv").read_text().splitlines()) == 1 + 2  # 2 surfaces
    resumed = tmp_path / "resumed"
    options = ["--resume", str(legacy_run), "--out", str(resumed), "--timesteps", "256"]
    options += ["--eval-freq", "1000000", "--no-progress", "--no-tb"]
    assert train.main(options) == 2
    assert "is a pickle" in capsys.readouterr().err and not resumed.exists()
    assert train.main([*options, "--trust-model"]) == 0
    record = json.loads((resumed / "config.json").read_text())
    assert record["num_timesteps"] == 256 and record["resumed_from"] == str(legacy_run)
    assert (resumed / "vecnormalize.npz").is_file()  # saved as data from now on


def test_bad_hyperparameter_files(tmp_path):
    unknown = tmp_path / "unknown.yml"
    unknown.write_text("QuarterCarBrake-v0:\n  n_envs: 4\n  learning_rat: 0.1\n")
    with pytest.raises(HyperparameterError, match=r"unknown key\(s\) \['learning_rat'\]"):
        load_hyperparams("ppo", unknown)
    snippet = tmp_path / "snippet.yml"
    snippet.write_text('QuarterCarBrake-v0:\n  policy_kwargs: "dict(net_arch=[64])"\n')
    with pytest.raises(HyperparameterError, match="must be a mapping"):
        load_hyperparams("ppo", snippet)
    activation = tmp_path / "activation.yml"
    activation.write_text("QuarterCarBrake-v0:\n  policy_kwargs: {activation_fn: sigmoid}\n")
    with pytest.raises(HyperparameterError, match="activation_fn = 'sigmoid'"):
        load_hyperparams("ppo", activation)
    with pytest.raises(HyperparameterError, match="unknown algorithm 'dqn'"):
        load_hyperparams("dqn")


def test_train_with_a_bad_yaml_exits_nonzero_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad.yml"
    bad.write_text("QuarterCarBrake-v0:\n  n_envs: 4\n  bogus: 1\n")
    out = tmp_path / "run"
    result = _run_script("train.py", "--hyperparams", str(bad), "--out", str(out))
    assert result.returncode == 2 and "unknown key(s) ['bogus']" in result.stderr
    assert not out.exists()


def test_train_and_evaluate_help_document_every_option():
    help_text = _run_script("train.py", "--help").stdout
    for option in (
        "--algo",
        "--timesteps",
        "--n-envs",
        "--seed",
        "--surface",
        "--road",
        "--control-period",
        "--observation",
        "--hyperparams",
        "--out",
        "--resume",
        "--trust-model",
    ):
        assert option in help_text, option
    assert "EXECUTES CODE" in " ".join(help_text.split())  # argparse wraps the lines
    help_text = _run_script("evaluate.py", "--help").stdout
    for option in (
        "--model",
        "--controllers",
        "--surfaces",
        "--speeds",
        "--roads",
        "--episodes",
        "--seed",
        "--out",
        "--trust-model",
    ):
        assert option in help_text, option
    assert "EXECUTES CODE" in " ".join(help_text.split())  # argparse wraps the lines


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_off_policy_algorithms_train(tmp_path, algo):
    out = tmp_path / algo
    code = train.main(
        [
            "--algo",
            algo,
            "--timesteps",
            "600",
            "--n-envs",
            "2",
            "--eval-freq",
            "100000",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    assert code == 0 and (out / "model.zip").is_file()
    policy = load_policy(out)
    assert policy.config["algo"] == algo


def _slice(tmp_path, controllers: str, *conditions: str) -> tuple[dict, list, dict]:
    """The controllers on a slice of evaluate's grid (80 and 130 km/h, both roads, one seed):
    (stopping distance per cell and controller, the rows, r13h.json)."""
    out = tmp_path / "slice"
    grid = ["--speeds", "80,130", "--roads", "flat,iso_b", "--episodes", "1", "--no-robustness"]
    options = [*grid, *conditions, "--controllers", controllers, "--out", str(out)]
    assert evaluate.main([*options, "--no-progress"]) == 0
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    cells: dict = {}
    for row in rows:
        key = (row["surface"], row["v0_kmh"], row["road"])
        cells.setdefault(key, {})[row["controller"]] = float(row["stopping_distance"])
    assert len(cells) == 16
    return cells, rows, json.loads((out / "r13h.json").read_text())


@pytest.mark.slow
def test_shipped_policy_meets_its_bars_on_a_slice_of_the_grid(tmp_path):
    """The full-observation policy (README: the full grid and the bars of issue 10): against
    the rule-based ABS no worse on any surface and shorter in ≥ 85 % of the cells (README: 94 %
    of the grid's, 15 of these 16)."""
    cells, rows, r13h = _slice(tmp_path, "policy,locked,rule_based")
    for key, distances in cells.items():
        assert distances["policy"] < distances["locked"], key
    ratios = [float(r["distance_ratio"]) for r in rows if r["controller"] == "policy"]
    assert np.mean(ratios) <= 1.04, ratios
    policy, abs_ = _surface_means(rows, "policy"), _surface_means(rows, "rule_based")
    for surface, mean in policy.items():
        assert mean <= (1.05 if surface == "ice" else 1.08), (surface, mean)
        assert mean <= abs_[surface], (surface, policy, abs_)
    won = [key for key, distances in cells.items() if distances["policy"] < distances["rule_based"]]
    assert len(won) >= 0.85 * len(cells), sorted(set(cells) - set(won))
    assert all(e >= 0.93 for e in r13h["policy"]["epsilon"].values()), r13h["policy"]
    assert r13h["policy"]["mu_jump"]["high_to_low"]["pass"] is True
    assert r13h["policy"]["mu_jump"]["low_to_high"]["pass"] is True


@pytest.mark.slow
@pytest.mark.parametrize("lag", ["0", "0.01", "0.03"])
def test_shipped_policy_beats_the_locked_wheel_with_sensor_noise_0_03(tmp_path, lag):
    """Issue 10: never worse than the locked wheel with noise up to 0.03 (README: the robustness
    table; the policy trained without noise was longer than the locked wheel in some stops)."""
    conditions = ("--sensor-noise", "0.03", "--actuator-time-constant", lag)
    cells, rows, _ = _slice(tmp_path, "policy,locked", *conditions)
    for key, distances in cells.items():
        assert distances["policy"] < distances["locked"], key
    ratios = [float(r["distance_ratio"]) for r in rows if r["controller"] == "policy"]
    assert np.mean(ratios) <= 1.15, ratios


SENSOR_CONDITIONS = ("--sensor-noise", "0.01", "--actuator-time-constant", "0.01")


def _surface_means(rows: list, controller: str) -> dict[str, float]:
    """Mean d/d_ideal of ``controller`` per surface over the slice's rows (episodes.csv)."""
    return {
        surface: float(np.mean([float(r["distance_ratio"]) for r in rows
                                if r["controller"] == controller and r["surface"] == surface]))
        for surface in ("dry", "wet", "snow", "ice")
    }  # fmt: skip


@pytest.fixture(scope="module")
def sensors_slice(tmp_path_factory):
    """Both policies, the locked wheel and the rule-based ABS with sensor noise 0.01 and a 10 ms
    actuator lag on the slice."""
    folder = tmp_path_factory.mktemp("sensors")
    return _slice(folder, "policy,policy_sensors,locked,rule_based", *SENSOR_CONDITIONS)


@pytest.mark.slow
def test_shipped_sensors_policy_beats_the_locked_wheel_under_noise_and_lag(sensors_slice):
    """What the shipped sensors policy does hold (README: its figures)."""
    cells, _, r13h = sensors_slice
    for key, distances in cells.items():
        assert distances["policy_sensors"] < distances["locked"], key
    assert r13h["policy_sensors"]["mu_jump"]["high_to_low"]["pass"] is True


@pytest.mark.slow
def test_shipped_sensors_policy_meets_the_issue_bar_under_noise_and_lag(sensors_slice):
    """Issue 10: mean ≤ 1.07 with noise 0.01 and a 10 ms lag (README: 1.037 on the grid)."""
    _, rows, _ = sensors_slice
    ratios = [float(r["distance_ratio"]) for r in rows if r["controller"] == "policy_sensors"]
    assert np.mean(ratios) <= 1.07, ratios


@pytest.mark.slow
def test_shipped_sensors_policy_is_no_worse_than_the_rule_based_abs_per_surface(sensors_slice):
    """Issue 10: per surface no worse than the rule-based ABS, both with noise 0.01 and a 10 ms
    lag (README: on the grid dry 1.053 against 1.057, ice 1.052 against 1.091)."""
    _, rows, _ = sensors_slice
    policy, abs_ = _surface_means(rows, "policy_sensors"), _surface_means(rows, "rule_based")
    for surface in policy:
        assert policy[surface] <= abs_[surface], (surface, policy, abs_)


@pytest.mark.slow
def test_shipped_policy_is_no_worse_than_the_rule_based_abs_under_the_same_noise_and_lag(
    sensors_slice,
):
    """The full-observation policy against the rule-based ABS, both with noise 0.01 and a 10 ms
    lag: no worse on any surface (README: under the same conditions, every cell)."""
    _, rows, _ = sensors_slice
    policy, abs_ = _surface_means(rows, "policy"), _surface_means(rows, "rule_based")
    for surface in policy:
        assert policy[surface] <= abs_[surface], (surface, policy, abs_)
