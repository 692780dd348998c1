"""The pieces of agents.sweep.runner and agents.sweep.trainable that need no running Ray: the
validation reports, the scheduler's rungs, the searchers, the statuses and errors of trials,
the address check and SIGTERM."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
from contextlib import contextmanager
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml

pytest.importorskip("ray")

import qcar_gym
from agents.sweep import SweepSettings, runner, trainable
from agents.sweep.runner import (
    _error_text,
    _order,
    _probe,
    _ray,
    _scheduler,
    _searcher,
    _sigterm_as_sigint,
    _status,
    trial_dirname,
)
from agents.sweep.trainable import (
    FINAL_REPORT,
    TRIAL_HYPERPARAMS,
    TuneReportWriter,
    run_config,
    set_threads,
    train_trial,
)
from agents.training import PROJECT_SECTION, load_hyperparams

#: A tiny plain PPO entry (no DAgger warm start): the base of these sweeps, so that they do
#: not follow the shipped agents/hyperparams/ppo.yml (whose trials distil for minutes first).
PLAIN_PPO = """\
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
SPACE = """\
QuarterCarBrake-v0:
  learning_rate: {loguniform: [1.0e-4, 1.0e-3], schedule: lin}
  n_epochs: {choice: [1, 2]}
  env_kwargs:
    reward_slip_weight: {uniform: [0.5, 4.0]}
"""


def _files(folder: Path, base: str = PLAIN_PPO) -> dict[str, Path]:
    """The ``hyperparams`` and ``space`` options of a sweep, written into ``folder``."""
    hyperparams, space = folder / "base.yml", folder / "space.yml"
    hyperparams.write_text(base)
    space.write_text(SPACE)
    return {"hyperparams": hyperparams, "space": space}


def test_a_validation_dump_becomes_one_report():
    reports = []
    writer = TuneReportWriter(report=reports.append)
    writer.write({"rollout/distance_ratio": 1.2, "train/loss": 0.1}, {}, step=512)
    assert reports == [], "the training's own figures are not reported"
    values = {"eval/distance_ratio": 1.05, "eval/slip_error": 0.02, "eval/mean_reward": -0.3}
    writer.write(values, {}, step=1024)
    writer.write({"eval/distance_ratio": 1.04, "eval/mean_reward": -0.2}, {}, step=2048)
    assert [r["timesteps"] for r in reports] == [1024, 2048]
    first, second = reports
    assert (first["distance_ratio"], first["slip_error"], first["mean_reward"]) == (
        1.05,
        0.02,
        -0.3,
    )
    assert first["validations"] == 1 and second["validations"] == 2
    assert math.isnan(second["slip_error"]) and writer.last == second
    assert first["host"] == socket.gethostname()


def test_set_threads_sets_torch_and_numba():
    import numba
    import torch

    threads, pool = torch.get_num_threads(), numba.get_num_threads()
    try:
        set_threads(1)
        assert torch.get_num_threads() == 1 and numba.get_num_threads() == 1
        set_threads(10_000)  # numba's pool is the node's size: capped there
        assert numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS
    finally:
        torch.set_num_threads(threads)
        numba.set_num_threads(pool)


def test_asha_rungs_lie_inside_the_budget_and_start_at_a_validation(tmp_path):
    files = _files(tmp_path)
    settings = SweepSettings.from_options(**files, timesteps=300_000, scheduler="asha")
    scheduler = _scheduler(settings)
    scheduler.set_search_properties("distance_ratio", "min")
    (bracket,) = scheduler._brackets
    assert sorted(milestone for milestone, _ in bracket._rungs) == [30_000, 90_000, 270_000]
    assert _scheduler(SweepSettings.from_options(**files, timesteps=300_000)) is None


def test_both_searchers_try_the_default_configuration_first(tmp_path):
    for search in ("optuna", "random"):
        settings = SweepSettings.from_options(**_files(tmp_path), search=search)
        point, reason = settings.default_point()
        assert reason == "" and point is not None
        assert point["learning_rate"] == 3e-4 and point["n_epochs"] == 2
        searcher = _searcher(settings, point)
        assert searcher._points_to_evaluate == [point]


def test_a_trial_writes_its_entry_with_the_warm_start_in_the_project_section(tmp_path):
    distill = {"rounds": 1, "steps": 64, "envs": 2}
    base = PLAIN_PPO + f"{PROJECT_SECTION}:\n  distill: {{rounds: 1, steps: 64, envs: 2}}\n"
    settings = SweepSettings.from_options(**_files(tmp_path, base), timesteps=2048, n_envs=2)
    point, _ = settings.default_point()
    config = {**point, "n_epochs": 1}
    folder = tmp_path / "run"
    folder.mkdir()
    run = run_config(settings, config, folder)
    document = yaml.safe_load((folder / TRIAL_HYPERPARAMS).read_text())
    assert list(document) == [qcar_gym.ENV_ID, PROJECT_SECTION]
    assert document[PROJECT_SECTION] == {"distill": distill}
    assert "distill" not in document[qcar_gym.ENV_ID] and document[qcar_gym.ENV_ID]["n_epochs"] == 1
    entry = settings.trial_entry(config)
    assert load_hyperparams("ppo", folder / TRIAL_HYPERPARAMS) == entry
    assert run.hyperparams["distill"] == distill, "the trial's run distils first"
    assert (run.timesteps, run.n_envs, run.seed) == (2048, 2, 0)


@pytest.mark.parametrize(
    ("trial_status", "metrics", "checkpoint", "expected"),
    [
        ("TERMINATED", {"distance_ratio": 1.0}, object(), "finished"),
        ("TERMINATED", {"distance_ratio": 1.0}, None, "stopped"),
        ("ERROR", {}, None, "failed"),
        ("PENDING", {"distance_ratio": 1.0}, object(), "finished"),  # its end not yet seen
        ("ERROR", {"distance_ratio": 1.0}, object(), "failed"),
        ("PENDING", {"distance_ratio": 1.0}, None, "interrupted"),
        ("RUNNING", {"distance_ratio": 1.0}, None, "interrupted"),
        ("PENDING", {}, None, "pending"),
    ],
)
def test_the_status_of_a_trial(trial_status, metrics, checkpoint, expected):
    assert _status(trial_status, metrics, checkpoint) == expected


def test_the_error_of_a_failed_trial_is_its_cause_on_one_line():
    wrapped = RuntimeError("ray::ImplicitFunc.train() (pid=1)\n  traceback ...\nValueError: x")
    wrapped.cause = ValueError("the policy\ndiverged")
    assert _error_text(wrapped) == "ValueError: the policy diverged"
    assert _error_text(RuntimeError("Traceback\n  File x\nKeyError: 'a'\n")) == "KeyError: 'a'"
    assert _error_text(None) == ""
    assert len(_error_text(ValueError("x" * 2000))) == 500


def test_trials_keep_the_order_tune_created_them_in():
    trials = [
        SimpleNamespace(trial_id="b", experiment_tag="10_gamma=0.9"),
        SimpleNamespace(trial_id="a", experiment_tag="2_gamma=0.95"),
        SimpleNamespace(trial_id="c", experiment_tag="1"),
    ]
    assert [t.trial_id for t in sorted(trials, key=_order)] == ["c", "a", "b"]
    assert trial_dirname(trials[0]) == "trial_b"


def test_an_address_is_probed_before_ray_is_asked():
    with pytest.raises(ConnectionError, match=r"nothing answers at --address 127\.0\.0\.1:1"):
        _probe("127.0.0.1:1")
    for bad in ("head", "head:", ":6379", "head:port", "http://127.0.0.1:8265"):
        with pytest.raises(ValueError, match="allowed auto, local, HOST:PORT"):
            _probe(bad)
    with pytest.raises(ValueError, match=r"^RAY_ADDRESS 'head': allowed"):
        _probe("head", "RAY_ADDRESS")
    for left_to_ray in ("auto", "local", "ray://head:10001"):
        _probe(left_to_ray)
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        _probe(f"127.0.0.1:{server.getsockname()[1]}")


def test_a_bracketed_ipv6_address_is_probed_at_its_host():
    try:
        server = socket.socket(socket.AF_INET6)
        server.bind(("::1", 0))
    except OSError:
        pytest.skip("no IPv6 loopback here")
    with server:
        server.listen()
        _probe(f"[::1]:{server.getsockname()[1]}")


@pytest.fixture
def ray_calls(monkeypatch) -> list[dict]:
    """Every ``ray.init`` call of :func:`_ray` as its keyword arguments; no Ray starts."""
    calls: list[dict] = []
    monkeypatch.setattr(runner.ray, "is_initialized", lambda: False)
    monkeypatch.setattr(runner.ray, "init", lambda **kwargs: calls.append(kwargs))
    monkeypatch.setattr(runner.ray, "shutdown", lambda: None)
    monkeypatch.delenv(runner.RAY_ADDRESS_VARIABLE, raising=False)
    return calls


@pytest.mark.parametrize("environment", [None, "", "local"])
def test_without_an_address_a_new_local_ray_starts_not_the_last_one_of_the_machine(
    ray_calls, monkeypatch, environment
):
    if environment is not None:
        monkeypatch.setenv(runner.RAY_ADDRESS_VARIABLE, environment)
    with _ray(None):
        pass
    with _ray("local"):
        pass
    assert [call["address"] for call in ray_calls] == ["local", "local"]


def test_ray_address_in_the_environment_is_the_cluster_without_an_address_or_for_auto(
    ray_calls, monkeypatch
):
    monkeypatch.setenv(runner.RAY_ADDRESS_VARIABLE, "127.0.0.1:1")
    for address in (None, "auto"):
        with (
            pytest.raises(ConnectionError, match=r"nothing answers at RAY_ADDRESS 127\.0\.0\.1:1"),
            _ray(address),
        ):
            pass
    assert ray_calls == []  # probed before Ray is asked
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        address = f"127.0.0.1:{server.getsockname()[1]}"
        monkeypatch.setenv(runner.RAY_ADDRESS_VARIABLE, address)
        with _ray(None):
            pass
        with _ray("ray://head:10001"):  # a concrete address given wins over the environment's
            pass
    assert [call["address"] for call in ray_calls] == [address, "ray://head:10001"]


def test_a_connection_error_of_ray_names_the_address_and_its_source(monkeypatch):
    def refuse(**kwargs):
        raise ConnectionError("ray client connection timeout")

    monkeypatch.setattr(runner.ray, "is_initialized", lambda: False)
    monkeypatch.setattr(runner.ray, "init", refuse)
    monkeypatch.delenv(runner.RAY_ADDRESS_VARIABLE, raising=False)
    message = r"^--address ray://head:10001: ray client connection timeout$"
    with pytest.raises(ConnectionError, match=message), _ray("ray://head:10001"):
        pass


def test_sigterm_stops_the_sweep_as_ctrl_c_does():
    received_sigint = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: received_sigint.append(signum))
    before = signal.getsignal(signal.SIGTERM)
    try:
        received: list[int] = []
        with _sigterm_as_sigint(received):
            os.kill(os.getpid(), signal.SIGTERM)
        assert received == [signal.SIGTERM] and received_sigint == [signal.SIGINT]
        assert signal.getsignal(signal.SIGTERM) == before, "the handler is put back"
    finally:
        signal.signal(signal.SIGINT, previous)


def test_a_trial_restored_from_its_checkpoint_reports_its_run_again(tmp_path, monkeypatch):
    folder = tmp_path / "run"
    folder.mkdir()
    final = {"distance_ratio": 1.1, "timesteps": 2048, "validations": 2}
    (folder / FINAL_REPORT).write_text(json.dumps(final))

    class Checkpoint:
        @contextmanager
        def as_directory(self):
            yield str(folder)

    checkpoint, reports = Checkpoint(), []
    monkeypatch.setattr(trainable.tune, "get_checkpoint", lambda: checkpoint)
    monkeypatch.setattr(
        trainable.tune,
        "report",
        lambda metrics, checkpoint=None: reports.append((metrics, checkpoint)),
    )
    monkeypatch.chdir(tmp_path)
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    base = _files(inputs)["hyperparams"]
    train_trial({}, SweepSettings.from_options(hyperparams=base, seeds=(0, 1), timesteps=2048))
    assert reports == [(final, checkpoint)]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["inputs", "run"], "nothing was trained"
