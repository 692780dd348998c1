"""sweep.py: its options, its errors before any trial runs, and that nothing imports Ray unless
a sweep runs (no Ray is started here)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import sweep
from agents.sweep import SweepSettings, missing_packages
from qcar_gym.files import locked_folder

ROOT = Path(__file__).resolve().parents[1]
#: The tests past the check for the tune extra (the lowest-versions run installs no Ray).
needs_tune = pytest.mark.skipif(
    bool(missing_packages()), reason="needs the tune extra (ray, optuna)"
)
TINY = ["--trials", "2", "--timesteps", "2048", "--n-envs", "4", "--no-progress"]
#: A tiny plain PPO entry (no DAgger warm start): the base of these sweeps (``--hyperparams``),
#: so that nothing here follows the shipped agents/hyperparams/ppo.yml, whose trials distil for
#: minutes first, should a check ever let a sweep start.
PLAIN_PPO = """\
QuarterCarBrake-v0:
  policy: MlpPolicy
  n_envs: 4
  n_steps: 128
  batch_size: 256
  n_epochs: 2
  learning_rate: !!float 3e-4
  gamma: 0.98
  normalize: {norm_obs: true, norm_reward: true}
  policy_kwargs: {net_arch: [16], log_std_init: -1.5}
  env_kwargs: {control_period: 0.01}
"""


@pytest.fixture
def base(tmp_path) -> Path:
    """The ``--hyperparams`` file of the tiny sweeps."""
    path = tmp_path / "base.yml"
    path.write_text(PLAIN_PPO)
    return path


@pytest.fixture
def tiny(base) -> list[str]:
    """The options of a tiny sweep around :data:`PLAIN_PPO`."""
    return [*TINY, "--hyperparams", str(base)]


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)


def test_help_lists_the_files_of_a_sweep_folder(capsys):
    with pytest.raises(SystemExit) as exit_:
        sweep.main(["--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    for name in ("sweep.json", "results.csv", "best.yml", "best/", "objective.png", "study.json"):
        assert name in text
    options = (
        "--address",
        "--resume",
        "--seeds",
        "--cpus-per-trial",
        "--scheduler",
        "--hyperparams",
    )
    for option in options:
        assert option in text


def test_importing_the_package_and_the_cli_imports_no_ray():
    result = _run(
        "import sys, agents, agents.sweep, agents.cli.sweep, sweep\n"
        "print(sorted(m for m in ('ray', 'optuna') if m in sys.modules))"
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.strip().splitlines()[-1] == "[]"


def test_without_ray_the_error_names_the_tune_extra(tmp_path):
    result = _run(
        "import sys; sys.modules['ray'] = None\n"
        "import sweep\n"
        f"sys.exit(sweep.main(['--out', {str(tmp_path / 'sweep')!r}]))"
    )
    assert result.returncode == 2
    assert "needs ray" in result.stderr and "pip install 'qcar-gym[tune]'" in result.stderr
    assert not (tmp_path / "sweep").exists()


@needs_tune
@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--trials", "0"], "--trials 0 must be a whole number"),
        (["--eval-freq", "4096"], "--eval-freq 4096 must lie in [1, --timesteps 2048]"),
        (["--seeds", "0,1", "--scheduler", "asha"], "a study trains every seed to the end"),
        (["--space", "no/such.yml"], "search space 'no/such.yml' does not exist"),
        (["--max-failures", "-1"], "--max-failures -1 must be at least 0"),
        (["--hyperparams", "no/such.yml"], "hyperparameter file 'no/such.yml' does not exist"),
    ],
)
def test_bad_options_exit_2_before_anything_runs(tmp_path, capsys, tiny, options, message):
    out = tmp_path / "sweep"
    assert sweep.main([*tiny, "--out", str(out), *options]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()
    assert "ray" not in sys.modules or not sys.modules["ray"].is_initialized()


@needs_tune
def test_a_folder_that_holds_a_sweep_needs_resume(tmp_path, capsys, base, tiny):
    out = tmp_path / "sweep"
    out.mkdir()
    settings = SweepSettings.from_options(hyperparams=base, trials=2, timesteps=2048, n_envs=4)
    (out / "sweep.json").write_text(json.dumps(settings.record(), default=str))
    assert sweep.main([*tiny, "--out", str(out)]) == 2
    assert "already holds a sweep: continue it with --resume" in capsys.readouterr().err
    assert sweep.main(["--resume", "--out", str(out), "--timesteps", "4096"]) == 2
    error = capsys.readouterr().err
    assert "--timesteps differ from its sweep.json" in error
    other = tmp_path / "other.yml"
    other.write_text(PLAIN_PPO.replace("gamma: 0.98", "gamma: 0.97"))
    assert sweep.main(["--resume", "--out", str(out), "--hyperparams", str(other)]) == 2
    assert "--hyperparams differ from its sweep.json" in capsys.readouterr().err


@needs_tune
def test_resume_needs_a_sweep(tmp_path, capsys):
    assert sweep.main(["--resume", "--out", str(tmp_path)]) == 2
    assert "holds no sweep (sweep.json is missing)" in capsys.readouterr().err


@needs_tune
def test_a_folder_in_use_is_refused(tmp_path, capsys, tiny):
    out = tmp_path / "sweep"
    with locked_folder(out):
        assert sweep.main([*tiny, "--out", str(out)]) == 2
    assert "is in use by process" in capsys.readouterr().err
    assert not (out / "sweep.json").exists()


@needs_tune
@pytest.mark.parametrize(
    ("address", "message"),
    [
        ("127.0.0.1:1", "cannot reach the Ray cluster: nothing answers at --address 127.0.0.1:1"),
        ("headnode", "--address 'headnode': allowed auto, local, HOST:PORT or ray://HOST:PORT"),
        ("http://127.0.0.1:8265", "--address 'http://127.0.0.1:8265': allowed auto, local,"),
    ],
)
def test_an_address_where_no_cluster_answers_is_refused_at_once(
    tmp_path, capsys, tiny, address, message
):
    out = tmp_path / "sweep"
    assert sweep.main([*tiny, "--out", str(out), "--address", address]) == 2
    assert message in capsys.readouterr().err
    assert not (out / "sweep.json").exists(), "no sweep is left behind"
