"""agents.experiment: the run configuration, its errors, a tiny run, resume and the run files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

import qcar_gym
from agents.experiment import Experiment, ResumePoint, RunConfig, learn
from agents.serialization import load_model, load_normalizer
from agents.training import HyperparameterError, LinearSchedule, load_hyperparams, save_run_files

TINY_YAML = """\
QuarterCarBrake-v0:
  n_timesteps: 512
  n_envs: 2
  n_steps: 128
  batch_size: 256
  n_epochs: 1
  learning_rate: lin_3e-4
  gamma: 0.98
  normalize: {norm_obs: true, norm_reward: true}
  policy_kwargs: {net_arch: [16]}
  env_kwargs: {control_period: 0.01, observation: full}
"""
CONFIG_KEYS = [
    "algo",
    "env_id",
    "env_kwargs",
    "hyperparams",
    "n_envs",
    "timesteps",
    "seed",
    "resumed_from",
    "command",
    "started",
    "versions",
    "finished",
    "wall_time_s",
    "num_timesteps",
    "interrupted",
]


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    """One torch thread, as train.py's default: many times faster on this small network."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def tiny_yaml(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("hyperparams") / "tiny.yml"
    path.write_text(TINY_YAML)
    return path


@pytest.fixture(scope="module")
def tiny_run(tiny_yaml, tmp_path_factory):
    """512 steps of PPO on 2 cars, one validation at the end and checkpoints at 256 and 512."""
    out = tmp_path_factory.mktemp("run") / "ppo"
    config = RunConfig.from_options(
        hyperparams=tiny_yaml, out=out, eval_freq=512, checkpoint_freq=256
    )
    return out, Experiment.create(config).run(progress=False)


def test_run_config_takes_the_yaml_entry_and_applies_the_overrides(tiny_yaml, tmp_path):
    config = RunConfig.from_options(
        hyperparams=tiny_yaml,
        n_envs=1,
        seed=7,
        env_overrides={"surface": 0.4, "observation": "sensors"},
        out=tmp_path / "run",
    )
    assert (config.algo, config.n_envs, config.timesteps, config.seed) == ("ppo", 1, 512, 7)
    assert config.env_kwargs == {"control_period": 0.01, "observation": "sensors", "surface": 0.4}
    assert config.normalize == {"norm_obs": True, "norm_reward": True, "gamma": 0.98}
    assert config.model_kwargs["batch_size"] == 128  # capped at n_steps * n_envs = 128 * 1
    assert config.notes == ("note: batch_size 256 > n_steps * n_envs = 128; using 128",)
    assert isinstance(config.model_kwargs["learning_rate"], LinearSchedule)
    assert config.model_kwargs["policy_kwargs"] == {"net_arch": [16]}
    assert config.hyperparams["env_kwargs"] == {"control_period": 0.01, "observation": "full"}
    assert config.resume is None and config.out == tmp_path / "run"
    assert not (tmp_path / "run").exists()


def test_run_config_defaults(tiny_yaml, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # runs/ppo is relative: an empty folder here
    config = RunConfig.from_options(hyperparams=tiny_yaml, timesteps=1e3)
    assert config.timesteps == 1000 and config.n_envs == 2 and config.notes == ()
    assert config.out == Path("runs/ppo")
    assert (config.eval_freq, config.checkpoint_freq) == (500_000, 1_000_000)
    shipped = RunConfig.from_options(algo="sac")  # agents/hyperparams/sac.yml
    assert shipped.algo == "sac" and shipped.hyperparams == load_hyperparams("sac")
    assert shipped.n_envs == shipped.hyperparams["n_envs"]


@pytest.mark.parametrize(
    "options, error, message",
    [
        ({"n_envs": 0}, ValueError, "--n-envs 0 must be at least 1"),
        ({"timesteps": 0.5}, ValueError, "--timesteps 0.5 must be at least 1"),
        ({"algo": "dqn"}, HyperparameterError, "unknown algorithm 'dqn'"),
        ({"resume": "nowhere"}, FileNotFoundError, "--resume 'nowhere': model path"),
    ],
)
def test_run_config_rejects_bad_options(options, error, message, tiny_yaml):
    with pytest.raises(error, match=message):
        RunConfig.from_options(hyperparams=tiny_yaml, **options)


def test_unknown_yaml_key_and_bad_env_argument_fail_before_any_file(tmp_path):
    bad = tmp_path / "bad.yml"
    bad.write_text("QuarterCarBrake-v0:\n  n_envs: 2\n  bogus: 1\n")
    out = tmp_path / "run"
    with pytest.raises(HyperparameterError, match=r"unknown key\(s\) \['bogus'\]"):
        RunConfig.from_options(hyperparams=bad, out=out)
    bad.write_text("QuarterCarBrake-v0:\n  n_envs: 2\n  n_steps: 8\n")
    config = RunConfig.from_options(hyperparams=bad, out=out)
    assert config.notes == ("note: batch_size 64 > n_steps * n_envs = 16; using 16",)  # SB3's 64
    with pytest.raises(ValueError, match="unknown surface 'lava'"):  # checked with the options
        RunConfig.from_options(hyperparams=bad, out=out, env_overrides={"surface": "lava"})
    assert not out.exists()


def test_a_tiny_run_writes_every_run_file(tiny_run):
    out, result = tiny_run
    for name in ("config.json", "model.zip", "vecnormalize.npz", "evaluations.npz", "runs.jsonl"):
        assert (out / name).stat().st_size > 0, name
    best = ["config.json", "model.zip", "vecnormalize.npz"]
    assert sorted(p.name for p in (out / "best").iterdir()) == best
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == [
        "model_256_steps.zip",
        "model_512_steps.zip",
        "model_vecnormalize_256_steps.npz",
        "model_vecnormalize_512_steps.npz",
    ]
    assert not list(out.rglob("*.tmp")), "a temporary file was left behind"
    assert (result.num_timesteps, result.interrupted, result.exit_code) == (512, False, 0)
    assert result.summary().startswith("done: 512 steps in ")
    config = json.loads((out / "config.json").read_text())
    assert list(config) == CONFIG_KEYS
    assert config["env_id"] == qcar_gym.ENV_ID and config["resumed_from"] is None
    assert config["num_timesteps"] == 512 and config["n_envs"] == 2
    assert config["hyperparams"]["learning_rate"] == "lin_3e-4"  # the YAML as written


def test_resume_point_of_a_folder_is_its_final_model_and_of_a_checkpoint_its_own(tiny_run):
    out, _ = tiny_run
    point = ResumePoint.find(str(out))
    assert point.model == out / "model.zip" and point.normalizer == out / "vecnormalize.npz"
    assert point.config["algo"] == "ppo" and point.num_timesteps == 512 and point.folder == out
    checkpoint = ResumePoint.find(str(out / "checkpoints" / "model_256_steps.zip"))
    assert checkpoint.normalizer == out / "checkpoints" / "model_vecnormalize_256_steps.npz"
    assert checkpoint.config["n_envs"] == 2  # the run folder's config
    assert checkpoint.num_timesteps == 256 and checkpoint.folder == out


def test_resume_from_a_folder_continues_the_step_count(tiny_run, tmp_path):
    out, _ = tiny_run
    resumed = tmp_path / "resumed"
    config = RunConfig.from_options(
        resume=str(out), n_envs=2, timesteps=768, out=resumed, eval_freq=10**9
    )
    assert (config.start_timesteps, config.timesteps, config.in_place) == (512, 768, False)
    assert config.env_kwargs == {"control_period": 0.01, "observation": "full"}  # the run's
    result = Experiment.create(config).run(progress=False)
    assert result.num_timesteps == 512 + 256 and result.start_timesteps == 512
    assert result.summary().startswith("done: 768 steps (256 new) in ")
    record = json.loads((resumed / "config.json").read_text())
    assert record["resumed_from"] == str(out) and record["num_timesteps"] == 768


def test_resume_without_a_hyperparameter_file_keeps_the_resumed_runs(tmp_path):
    """Not the shipped ppo.yml (its normalize, n_envs 128): the hyperparameters the resumed
    model was made with, unless --hyperparams names a file."""
    custom = tmp_path / "custom.yml"
    custom.write_text(TINY_YAML.replace("  normalize: {norm_obs: true, norm_reward: true}\n", ""))
    run = tmp_path / "run"
    first = RunConfig.from_options(hyperparams=custom, timesteps=256, out=run, eval_freq=10**9)
    Experiment.create(first).run(progress=False)
    recorded = json.loads((run / "config.json").read_text())["hyperparams"]
    config = RunConfig.from_options(resume=str(run), timesteps=512, eval_freq=10**9)
    assert config.hyperparams == recorded and "normalize" not in recorded
    assert (config.normalize, config.n_envs, config.model_kwargs["n_steps"]) == (None, 2, 128)
    Experiment.create(config).run(progress=False)
    record = json.loads((run / "config.json").read_text())
    assert record["hyperparams"] == recorded and record["num_timesteps"] == 512
    assert not (run / "vecnormalize.npz").exists()
    other = tmp_path / "other.yml"
    other.write_text(TINY_YAML)
    given = RunConfig.from_options(resume=str(run), hyperparams=other, timesteps=1024)
    assert given.normalize is not None  # a file given: its entry


def test_ctrl_c_saves_the_model_and_records_the_interruption(tiny_yaml, tmp_path, monkeypatch):
    config = RunConfig.from_options(hyperparams=tiny_yaml, out=tmp_path / "run")
    experiment = Experiment.create(config)

    def interrupted_learn(**_):
        raise KeyboardInterrupt

    monkeypatch.setattr(experiment.model, "learn", interrupted_learn)
    result = experiment.run(progress=False)
    assert result.interrupted and result.exit_code == 130
    assert result.summary().startswith("interrupted: 0 steps")
    assert (tmp_path / "run" / "model.zip").is_file()
    assert (tmp_path / "run" / "vecnormalize.npz").is_file()
    assert json.loads((tmp_path / "run" / "config.json").read_text())["interrupted"] is True


def test_learn_reports_whether_ctrl_c_stopped_it():
    class Model:
        def __init__(self, stop: bool):
            self.stop, self.calls = stop, []

        def learn(self, **kwargs):
            self.calls.append(kwargs)
            if self.stop:
                raise KeyboardInterrupt

    finished, stopped = Model(False), Model(True)
    assert learn(finished, 10, None, progress=False, resumed=True) is False
    assert finished.calls[0]["reset_num_timesteps"] is False
    assert learn(stopped, 10, None, progress=True, resumed=False) is True
    assert stopped.calls[0]["reset_num_timesteps"] is True


OBS_MEAN = np.arange(6.0)  # the full observation has 6 entries


def _tiny_model(normalize: bool) -> PPO:
    venv = qcar_gym.make_batched_vec_env(2, seed=0)
    if normalize:
        venv = VecNormalize(venv)
        venv.obs_rms.mean[:] = OBS_MEAN  # statistics that must survive the round trip
        venv.obs_rms.var[:] = 2.0
    return PPO("MlpPolicy", venv, n_steps=8, batch_size=16, seed=3, device="cpu")


def test_save_run_files_round_trips_the_model_and_the_normaliser(tmp_path):
    model = _tiny_model(normalize=True)
    save_run_files(model, tmp_path / "run", model_name="m.zip", normalizer_name="n.npz")
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["m.zip", "n.npz"]
    loaded = load_model(PPO, tmp_path / "run" / "m.zip", env=model.get_env())
    for name, tensor in model.policy.state_dict().items():
        assert torch.equal(tensor, loaded.policy.state_dict()[name]), name
    normalizer = load_normalizer(
        tmp_path / "run" / "n.npz", qcar_gym.make_batched_vec_env(2, seed=0)
    )
    np.testing.assert_array_equal(normalizer.obs_rms.mean, OBS_MEAN)
    np.testing.assert_array_equal(normalizer.obs_rms.var, np.full(OBS_MEAN.shape, 2.0))


def test_save_run_files_skips_a_missing_or_unwanted_normaliser(tmp_path):
    save_run_files(_tiny_model(normalize=False), tmp_path / "plain")
    assert [p.name for p in (tmp_path / "plain").iterdir()] == ["model.zip"]
    save_run_files(_tiny_model(normalize=True), tmp_path / "no_normalizer", normalizer_name=None)
    assert [p.name for p in (tmp_path / "no_normalizer").iterdir()] == ["model.zip"]


def test_the_tiny_run_logs_each_validation_in_validations_csv(tiny_run):
    out, _ = tiny_run
    lines = (out / "validations.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[:5] == ["timesteps", "wall_time_s", "mean_return", "distance_ratio", "slip_error"]
    assert header[5:] == [f"distance_ratio_{s}" for s in ("dry", "wet", "snow", "ice")]
    assert len(lines) == 2  # one validation, at step 512
    values = dict(zip(header, map(float, lines[1].split(",")), strict=True))
    assert values["timesteps"] == 512 and values["wall_time_s"] > 0.0
    log = np.load(out / "evaluations.npz")
    assert values["mean_return"] == pytest.approx(float(log["results"][-1].mean()), rel=1e-6)
    surfaces = [values[f"distance_ratio_{s}"] for s in ("dry", "wet", "snow", "ice")]
    assert values["distance_ratio"] == pytest.approx(np.mean(surfaces))  # 2 stops per surface
    assert all(ratio > 0.9 for ratio in surfaces)  # a real stop never beats d_ideal by 10 %


def test_a_frame_stacked_run_trains_and_its_policy_stacks_like_vecframestack(tmp_path):
    from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack

    from agents.policy import load_policy
    from qcar_gym.envs import QuarterCarBrakeEnv

    hyperparams = tmp_path / "stacked.yml"
    hyperparams.write_text(
        TINY_YAML.replace("  n_envs: 2\n", "  n_envs: 2\n  frame_stack: 3\n").replace(
            "observation: full", "observation: sensors"
        )
    )
    out = tmp_path / "run"
    config = RunConfig.from_options(hyperparams=hyperparams, out=out, eval_freq=512)
    Experiment.create(config).run(progress=False)
    policy = load_policy(out)
    assert policy.frame_stack == 3
    assert policy.model.observation_space.shape == (3 * 4,)
    # the policy's own stack against SB3's VecFrameStack over the normalised observations
    env = QuarterCarBrakeEnv(**policy.env_kwargs)
    stacked = VecFrameStack(DummyVecEnv([lambda: QuarterCarBrakeEnv(**policy.env_kwargs)]), 3)
    stacked.seed(5)
    reference = stacked.reset()
    obs, _ = env.reset(seed=5)
    state, start = None, True
    for k in range(6):
        action, state = policy.predict(obs, state, np.array([start]))
        raw_frames, own_frames = reference[0].reshape(3, 4), state.reshape(3, 4)
        for j in range(3):
            if j < 2 - k:  # before the first observation: zeros, as in VecFrameStack
                assert not own_frames[j].any() and not raw_frames[j].any()
            else:
                normalised = policy.normalizer.normalize_obs(raw_frames[j])
                np.testing.assert_allclose(own_frames[j], normalised, atol=1e-6)
        obs, *_ = env.step(action)
        reference, *_ = stacked.step(action[None])
        start = False


def test_a_policy_runs_on_an_env_with_a_lag_it_was_not_trained_with(tiny_run):
    """The adapter reads the training channels by name; the actuator channel is left out."""
    from agents.policy import ChannelAdapter, FailSafe, load_policy
    from qcar_gym.envs import QuarterCarBrakeEnv

    out, _ = tiny_run
    policy = load_policy(out)
    plain = QuarterCarBrakeEnv(**policy.env_kwargs)
    assert policy.for_env(plain, fail_safe=False) is policy
    lagged = QuarterCarBrakeEnv(**policy.env_kwargs, actuator_time_constant=0.02)
    adapter = policy.for_env(lagged, fail_safe=False)
    assert isinstance(adapter, ChannelAdapter)
    guarded = policy.for_env(lagged)  # the adapter behind the fail-safe
    assert isinstance(guarded, FailSafe) and isinstance(guarded.predictor, ChannelAdapter)
    assert policy.for_env(plain).predictor is policy
    obs, _ = lagged.reset(seed=2)
    assert obs.shape == (7,)
    for _ in range(5):
        ours, _ = adapter.predict(obs)
        np.testing.assert_array_equal(ours, policy.predict(obs[:6])[0])
        obs, *_ = lagged.step(ours)
    sensors = QuarterCarBrakeEnv(observation="sensors", control_period=0.01)
    with pytest.raises(ValueError, match="reads the observation channel 'vehicle_speed'"):
        policy.for_env(sensors)
