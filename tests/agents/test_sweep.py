"""sweep.py end to end on an embedded local Ray with tiny budgets: every output of a 2-trial
sweep (best.yml trains with train.py, best/ evaluates with evaluate.py), a resume, a crashing
trial, a trial that distils first, and Ctrl-C with a resume that does not repeat the finished
trial.

Every sweep here starts from the tiny plain PPO entry :data:`BASE` (``--hyperparams``), never
from the shipped agents/hyperparams/ppo.yml, whose trials would run its 12-round DAgger warm
start (minutes) before PPO; the warm start is tried at 64 steps (:data:`TINY_DISTILL`)."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import yaml

import evaluate
import sweep
import train
from agents.sweep import SweepSettings
from agents.sweep.results import columns
from agents.training import PROJECT_SECTION, load_hyperparams

pytestmark = pytest.mark.slow
ray = pytest.importorskip("ray")

ROOT = Path(__file__).resolve().parents[2]
BASE = """\
QuarterCarBrake-v0:
  policy: MlpPolicy
  n_envs: 4
  n_steps: 128
  batch_size: 256
  n_epochs: 2
  learning_rate: lin_3e-4
  gamma: 0.98
  normalize: {norm_obs: true, norm_reward: true}
  policy_kwargs: {net_arch: [16], log_std_init: -1.5}
  env_kwargs: {control_period: 0.01}
"""
#: The project's DAgger warm start at a tiny budget (the ``qcar-gym`` section of the file).
TINY_DISTILL = {"rounds": 1, "steps": 64, "envs": 2}
DISTILL_SECTION = f"{PROJECT_SECTION}:\n  distill: {{rounds: 1, steps: 64, envs: 2}}\n"
SPACE = """\
QuarterCarBrake-v0:
  learning_rate: {loguniform: [1.0e-4, 1.0e-3], schedule: lin}
  n_epochs: {choice: [1, 2]}
  env_kwargs:
    reward_slip_weight: {uniform: [0.5, 4.0]}
    control_period: {choice: [0.01, 0.02]}
"""
NAMES = [
    "learning_rate",
    "n_epochs",
    "env_kwargs.reward_slip_weight",
    "env_kwargs.control_period",
]
TINY = ["--timesteps", "2048", "--eval-freq", "1024", "--no-progress"]
QUICK_GRID = ["--speeds", "50", "--surfaces", "dry", "--roads", "flat", "--episodes", "1"]


def _files(folder: Path) -> tuple[Path, Path]:
    base, space = folder / "base.yml", folder / "space.yml"
    base.write_text(BASE)
    space.write_text(SPACE)
    return base, space


def _results(out: Path) -> list[dict[str, str]]:
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory) -> tuple[Path, int]:
    folder = tmp_path_factory.mktemp("sweep")
    base, space = _files(folder)
    out = folder / "out"
    options = ["--trials", "2", "--hyperparams", str(base), "--space", str(space)]
    code = sweep.main([*options, *TINY, "--out", str(out)])
    return out, code


def test_the_sweep_writes_its_settings_and_a_row_per_trial(tiny_sweep):
    out, code = tiny_sweep
    assert code == 0
    settings = SweepSettings.from_record(json.loads((out / "sweep.json").read_text()))
    assert (settings.trials, settings.timesteps, settings.search) == (2, 2048, "optuna")
    rows = _results(out)
    assert list(rows[0]) == columns(NAMES)
    assert [row["status"] for row in rows] == ["finished", "finished"]
    assert sorted(row["default"] for row in rows) == ["0", "1"]
    default = next(row for row in rows if row["default"] == "1")
    assert default["learning_rate"] == "0.0003" and default["n_epochs"] == "2"
    assert float(default["env_kwargs.reward_slip_weight"]) == 2.0  # the env's default
    for row in rows:
        assert int(row["timesteps"]) >= 2048 and row["validations"] == "2"
        final, best = float(row["final_distance_ratio"]), float(row["best_distance_ratio"])
        assert 0.9 < best <= final < 2.0
        assert float(row["wall_time_s"]) > 0 and len(row["node"]) == 56 and not row["error"]
    assert (out / "objective.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_best_yml_is_the_best_trial_and_trains_with_train_py(tiny_sweep, tmp_path):
    out, _ = tiny_sweep
    rows = _results(out)
    best = min(rows, key=lambda row: float(row["final_distance_ratio"]))
    entry = load_hyperparams("ppo", out / "best.yml")
    assert entry["learning_rate"] == f"lin_{float(best['learning_rate'])!r}"
    assert entry["n_epochs"] == int(best["n_epochs"])
    assert entry["env_kwargs"]["control_period"] == float(best["env_kwargs.control_period"])
    assert (entry["n_timesteps"], entry["n_envs"]) == (2048, 4)
    # best/ is that trial's run folder: its config.json holds the same entry
    config = json.loads((out / "best" / "config.json").read_text())
    assert config["hyperparams"] == entry and config["num_timesteps"] == int(best["timesteps"])
    final = json.loads((out / "best" / "tune_report.json").read_text())
    assert final["distance_ratio"] == float(best["final_distance_ratio"])
    retrain = tmp_path / "retrain"
    options = ["--hyperparams", str(out / "best.yml"), "--timesteps", "512", "--eval-freq", "512"]
    assert train.main([*options, "--out", str(retrain), "--no-progress", "--no-tb"]) == 0
    retrained = json.loads((retrain / "config.json").read_text())
    assert retrained["env_kwargs"] == entry["env_kwargs"] and retrained["n_envs"] == 4


def test_best_run_folder_evaluates_with_evaluate_py(tiny_sweep, tmp_path):
    out, _ = tiny_sweep
    assert (out / "best" / "best" / "model.zip").is_file()
    assert not (out / "best" / ".lock").exists()
    options = ["--model", str(out / "best"), "--controllers", "policy", *QUICK_GRID]
    assert evaluate.main([*options, "--out", str(tmp_path / "eval"), "--no-progress"]) == 0
    with open(tmp_path / "eval" / "episodes.csv", newline="") as f:
        episodes = list(csv.DictReader(f))
    assert len(episodes) == 1 and math.isfinite(float(episodes[0]["distance_ratio"]))


def test_resuming_a_finished_sweep_trains_nothing_again(tiny_sweep):
    out, _ = tiny_sweep
    before = _results(out)
    checkpoints = {p: p.stat().st_mtime_ns for p in out.glob("tune/trial_*/checkpoint_*")}
    assert len(checkpoints) == 2
    assert sweep.main(["--resume", "--out", str(out), "--no-progress"]) == 0
    assert _results(out) == before
    assert {p: p.stat().st_mtime_ns for p in out.glob("tune/trial_*/checkpoint_*")} == checkpoints


def test_a_trial_of_an_entry_with_a_warm_start_distils_first_and_best_yml_keeps_it(tmp_path):
    base, space = _files(tmp_path)
    base.write_text(BASE + DISTILL_SECTION)
    out = tmp_path / "out"
    options = ["--trials", "1", "--hyperparams", str(base), "--space", str(space)]
    assert sweep.main([*options, *TINY, "--out", str(out)]) == 0
    (row,) = _results(out)
    assert row["status"] == "finished" and row["default"] == "1"
    document = yaml.safe_load((out / "best.yml").read_text())
    assert document[PROJECT_SECTION] == {"distill": TINY_DISTILL}, "the Zoo ignores it"
    assert "distill" not in document["QuarterCarBrake-v0"]
    entry = load_hyperparams("ppo", out / "best.yml")
    assert entry["distill"] == TINY_DISTILL
    config = json.loads((out / "best" / "config.json").read_text())
    assert config["hyperparams"] == entry
    with open(out / "best" / "runs.jsonl") as f:
        events = [json.loads(line) for line in f]
    # one attempt: its start, the one round of the warm start, then PPO to its end
    assert [event["event"] for event in events] == ["start", "distillation", "end"]
    assert (events[1]["round"], events[1]["samples"]) == (0, 64)


def test_a_crashing_trial_is_recorded_failed_and_the_others_finish(tmp_path):
    from agents.sweep.runner import run_sweep
    from agents.sweep.trainable import train_trial

    base, _ = _files(tmp_path)
    attempts = tmp_path / "attempts"
    attempts.mkdir()

    def diverging_for_seed_1(config, settings):  # pickled by value: a local function
        seed = settings.trial_seed(config)
        with open(attempts / f"seed_{seed}", "a") as f:
            f.write("attempt\n")
        if seed == 1:
            raise FloatingPointError("the policy diverged (injected for seed 1)")
        train_trial(config, settings)

    settings = SweepSettings.from_options(
        hyperparams=base, seeds=(0, 1), timesteps=1024, eval_freq=1024, max_failures=1
    )
    outcome = run_sweep(
        settings, tmp_path / "study", show_progress=False, trainable=diverging_for_seed_1
    )
    by_seed = {row.seed: row for row in outcome.rows}
    assert by_seed[0].status == "finished" and math.isfinite(by_seed[0].final_distance_ratio)
    assert by_seed[1].status == "failed"
    assert by_seed[1].error == "FloatingPointError: the policy diverged (injected for seed 1)"
    # max_failures=1: one retry of the failed trial, none of the finished one
    assert (attempts / "seed_1").read_text().count("attempt") == 2
    assert (attempts / "seed_0").read_text().count("attempt") == 1
    rows = {int(r["seed"]): r for r in _results(tmp_path / "study")}
    assert rows[1]["status"] == "failed" and "diverged" in rows[1]["error"]
    study = json.loads((tmp_path / "study" / "study.json").read_text())
    assert study["finished_seeds"] == [0]
    assert study["per_seed"]["1"]["status"] == "failed"
    assert outcome.best is not None and outcome.best.seed == 0 and not outcome.interrupted


def test_ctrl_c_keeps_the_finished_trial_and_resume_does_not_repeat_it(tmp_path):
    base, space = _files(tmp_path)
    out = tmp_path / "out"
    cpus = str(os.cpu_count())  # one trial at a time, so that one ends before the other
    command = [sys.executable, "sweep.py", "--trials", "2", "--cpus-per-trial", cpus, *TINY]
    command += ["--hyperparams", str(base), "--space", str(space), "--out", str(out)]
    process = subprocess.Popen(
        command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        deadline = time.monotonic() + 240
        while not list(out.glob("tune/trial_*/checkpoint_*")) and time.monotonic() < deadline:
            assert process.poll() is None, process.communicate()[1].decode()[-3000:]
            time.sleep(0.2)
        time.sleep(3.0)  # the driver takes the first trial's final report (it persists first)
        os.killpg(process.pid, signal.SIGINT)  # Ctrl-C: the terminal signals the whole group
        _, stderr = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 130, stderr.decode()[-3000:]
    assert "continue with python sweep.py --resume" in stderr.decode()
    rows = _results(out)
    assert [row["status"] for row in rows].count("finished") == 1
    assert {row["status"] for row in rows} <= {"finished", "interrupted", "pending"}
    finished = next(row["trial"] for row in rows if row["status"] == "finished")
    (checkpoint,) = out.glob(f"tune/trial_{finished}/checkpoint_*")
    run_record = (checkpoint / "config.json").read_text()  # its start time, its steps
    assert (out / "best.yml").is_file() and (out / "best" / "model.zip").is_file()

    assert sweep.main(["--resume", "--out", str(out), "--no-progress"]) == 0
    rows = _results(out)
    assert [row["status"] for row in rows] == ["finished", "finished"]
    # (Tune may restore a trial whose end it had not recorded: it reports its run again)
    for again in out.glob(f"tune/trial_{finished}/checkpoint_*"):
        assert (again / "config.json").read_text() == run_record, "not trained again"
    assert yaml.safe_load((out / "best.yml").read_text())


def test_a_stale_record_of_a_dead_ray_does_not_hold_up_the_sweep():
    """A Ray started with ``ray start`` (or Ray's test ``Cluster``) and killed with SIGKILL
    leaves ``<ray temp>/ray_current_cluster`` naming its dead head; a plain ``ray.init()``
    joins that and retries for minutes (the subprocess's timeout fails the test then). The
    sweep's Ray starts anew: its own head, not the dead one."""
    with socket.socket() as probe:  # a port where nothing listens
        probe.bind(("127.0.0.1", 0))
        dead = f"127.0.0.1:{probe.getsockname()[1]}"
    temp = Path(tempfile.mkdtemp(prefix="qr", dir="/tmp"))  # short: Ray's socket paths
    try:
        (temp / "ray").mkdir()
        (temp / "ray" / "ray_current_cluster").write_text(dead)
        environment = {**os.environ, "RAY_TMPDIR": str(temp)}
        environment.pop("RAY_ADDRESS", None)
        script = (
            "import functools\n"
            "import ray\n"
            "from agents.sweep.runner import _ray\n"
            "ray.shutdown = functools.partial(ray.shutdown, wait_for_processes=True)\n"
            "with _ray(None):\n"
            "    print('GCS', ray.get_runtime_context().gcs_address)\n"
        )
        try:
            done = subprocess.run(
                [sys.executable, "-c", script],
                cwd=ROOT,
                env=environment,
                capture_output=True,
                text=True,
                timeout=180,
            )
        except subprocess.TimeoutExpired:
            pytest.fail(f"Ray did not start within 180 s: it waits on the dead head {dead}")
    finally:
        shutil.rmtree(temp, ignore_errors=True)
    assert done.returncode == 0, done.stderr[-3000:]
    (gcs,) = [line.split()[1] for line in done.stdout.splitlines() if line.startswith("GCS ")]
    assert gcs != dead
