"""agents.sweep.space and agents.sweep.settings: the search-space YAML, its checks against the
training's own, the default trial, and the settings of a sweep (no Ray is started here)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import yaml

import qcar_gym
from agents.sweep import SearchSpace, SweepSettings, missing_packages, parse_seeds
from agents.sweep.settings import recorded_settings
from agents.sweep.space import space_path, write_entry
from agents.training import HYPERPARAMS_DIR, PROJECT_SECTION, load_hyperparams

#: A plain PPO entry (no DAgger warm start, a lin_ learning rate): the base these tests sweep
#: around, so that they do not follow the values of the shipped agents/hyperparams/ppo.yml
#: (only the tests of the shipped files read those).
PLAIN_PPO = """\
QuarterCarBrake-v0:
  n_timesteps: !!float 10e6
  policy: MlpPolicy
  n_envs: 128
  n_steps: 128
  batch_size: 4096
  n_epochs: 10
  learning_rate: lin_2e-4
  gamma: 0.98
  gae_lambda: 0.92
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  normalize:
    norm_obs: true
    norm_reward: true
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.5
  env_kwargs:
    control_period: 0.01
"""
#: The project's DAgger warm start at a tiny budget (the ``qcar-gym`` section of the file).
TINY_DISTILL = {"rounds": 1, "steps": 64, "envs": 2}

SPACE = """\
QuarterCarBrake-v0:
  learning_rate: {loguniform: [5e-5, 1.0e-3], schedule: lin}
  gamma: {uniform: [0.95, 0.995]}
  n_epochs: {choice: [5, 10, 20]}
  ent_coef: {fixed: 0.0}
  policy_kwargs:
    net_arch: [32, 32]
  env_kwargs:
    control_period: {choice: [0.006, 0.01, 0.02]}
    reward_slip_weight: {uniform: [0.5, 4.0]}
"""


def _space(tmp_path: Path, text: str = SPACE) -> Path:
    path = tmp_path / "space.yml"
    path.write_text(text)
    return path


def _base(tmp_path: Path, text: str = PLAIN_PPO) -> Path:
    """The base hyperparameter file of a sweep (``--hyperparams``)."""
    path = tmp_path / "base.yml"
    path.write_text(text)
    return path


def _distilling_base(tmp_path: Path) -> Path:
    """The plain PPO file with the tiny warm start in its ``qcar-gym`` section."""
    section = f"{PROJECT_SECTION}:\n  distill: {{rounds: 1, steps: 64, envs: 2}}\n"
    return _base(tmp_path, PLAIN_PPO + section)


def test_the_space_file_reads_every_kind_of_dimension(tmp_path):
    space = SearchSpace.load(_space(tmp_path))
    kinds = {d.name: d.kind for d in space.dimensions}
    assert kinds == {
        "learning_rate": "loguniform",
        "gamma": "uniform",
        "n_epochs": "choice",
        "ent_coef": "fixed",
        "policy_kwargs.net_arch": "fixed",
        "env_kwargs.control_period": "choice",
        "env_kwargs.reward_slip_weight": "uniform",
    }
    rate = space.dimensions[0]
    assert (rate.low, rate.high, rate.schedule, rate.log_scale) == (5e-5, 1e-3, "lin", True)
    assert space.names == (
        "learning_rate",
        "gamma",
        "n_epochs",
        "env_kwargs.control_period",
        "env_kwargs.reward_slip_weight",
    )


def test_apply_writes_the_sampled_and_fixed_values_into_the_entry(tmp_path):
    space = SearchSpace.load(_space(tmp_path))
    entry = load_hyperparams("ppo", _base(tmp_path))
    config = {
        "learning_rate": 3e-4,
        "gamma": 0.97,
        "n_epochs": 5,
        "env_kwargs.control_period": 0.02,
        "env_kwargs.reward_slip_weight": 1.5,
    }
    trial = space.apply(entry, config)
    assert trial["learning_rate"] == "lin_0.0003"
    assert (trial["gamma"], trial["n_epochs"], trial["ent_coef"]) == (0.97, 5, 0.0)
    assert trial["policy_kwargs"] == {"net_arch": [32, 32], "log_std_init": -1.5}
    assert trial["env_kwargs"] == {"control_period": 0.02, "reward_slip_weight": 1.5}
    assert entry["learning_rate"] == "lin_2e-4", "the base entry is not changed"
    with pytest.raises(ValueError, match="lacks gamma"):
        space.apply(entry, {k: v for k, v in config.items() if k != "gamma"})


def test_the_trial_entry_round_trips_through_a_zoo_file(tmp_path):
    settings = SweepSettings.from_options(
        hyperparams=_base(tmp_path), space=_space(tmp_path), timesteps=4096, n_envs=4
    )
    point, reason = settings.default_point()
    assert reason == "" and point is not None
    entry = settings.trial_entry(point)
    write_entry(tmp_path / "trial.yml", entry, header="a test\nof two lines")
    text = (tmp_path / "trial.yml").read_text()
    assert text.startswith("# a test\n# of two lines\nQuarterCarBrake-v0:\n")
    assert list(yaml.safe_load(text)) == [qcar_gym.ENV_ID], "no qcar-gym section without distill"
    loaded = load_hyperparams("ppo", tmp_path / "trial.yml")
    assert loaded == entry
    assert (loaded["n_timesteps"], loaded["n_envs"]) == (4096, 4)


def test_a_trial_entry_keeps_its_distill_in_the_project_section(tmp_path):
    settings = SweepSettings.from_options(
        hyperparams=_distilling_base(tmp_path), space=_space(tmp_path), timesteps=4096, n_envs=4
    )
    assert settings.entry["distill"] == TINY_DISTILL
    point, reason = settings.default_point()
    assert reason == "" and point is not None
    entry = settings.trial_entry({**point, "gamma": 0.97})
    assert entry["distill"] == TINY_DISTILL and entry["gamma"] == 0.97
    write_entry(tmp_path / "trial.yml", entry)
    document = yaml.safe_load((tmp_path / "trial.yml").read_text())
    # the Zoo reads the env id's entry and ignores the project's section
    assert list(document) == [qcar_gym.ENV_ID, PROJECT_SECTION]
    assert document[PROJECT_SECTION] == {"distill": TINY_DISTILL}
    assert "distill" not in document[qcar_gym.ENV_ID]
    assert load_hyperparams("ppo", tmp_path / "trial.yml") == entry
    # and sweep.json carries it to a resumed sweep
    record = json.loads(json.dumps(settings.record(), default=str))
    assert SweepSettings.from_record(record).entry["distill"] == TINY_DISTILL


def test_a_trial_of_the_shipped_ppo_entry_keeps_its_warm_start_and_groups(tmp_path):
    shipped = load_hyperparams("ppo")
    settings = SweepSettings.from_options(timesteps=4096, n_envs=8)
    point, reason = settings.default_point()
    assert reason == "" and point is not None
    entry = settings.trial_entry(point)
    assert entry["distill"] == shipped["distill"]
    assert entry["randomize"] == shipped["randomize"]
    write_entry(tmp_path / "trial.yml", entry)
    document = yaml.safe_load((tmp_path / "trial.yml").read_text())
    assert document[PROJECT_SECTION] == {
        "distill": shipped["distill"],
        "randomize": shipped["randomize"],
    }
    assert load_hyperparams("ppo", tmp_path / "trial.yml") == entry


def test_the_default_point_is_the_entry_own_configuration(tmp_path):
    space = SearchSpace.load(_space(tmp_path))
    point, reason = space.default_point("ppo", load_hyperparams("ppo", _base(tmp_path)))
    assert reason == ""
    # lin_2e-4 as its number; the reward weight the env's default (the entry leaves it out)
    assert point == {
        "learning_rate": 2e-4,
        "gamma": 0.98,
        "n_epochs": 10,
        "env_kwargs.control_period": 0.01,
        "env_kwargs.reward_slip_weight": 2.0,
    }


def test_no_default_point_when_a_value_lies_outside_the_space(tmp_path):
    entry = load_hyperparams("ppo", _base(tmp_path))
    text = SPACE.replace("[0.95, 0.995]", "[0.99, 0.995]")
    point, reason = SearchSpace.load(_space(tmp_path, text)).default_point("ppo", entry)
    assert point is None and "gamma = 0.98 is outside uniform [0.99, 0.995]" in reason
    text = SPACE.replace("{loguniform: [5e-5, 1.0e-3], schedule: lin}", "{loguniform: [5e-5, 1]}")
    point, reason = SearchSpace.load(_space(tmp_path, text)).default_point("ppo", entry)
    assert point is None and "learning_rate = 'lin_2e-4'" in reason
    # a constant rate (the shipped ppo.yml's kind) is not the lin_ schedule of a space
    constant = _base(tmp_path, PLAIN_PPO.replace("lin_2e-4", "!!float 2e-4"))
    point, reason = SearchSpace.load(_space(tmp_path)).default_point(
        "ppo", load_hyperparams("ppo", constant)
    )
    assert point is None and reason == "learning_rate = 0.0002 is not a lin_ schedule"


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_the_shipped_spaces_pass_the_checks_and_hold_their_defaults(algo):
    settings = SweepSettings.from_options(algo=algo)
    assert settings.space is not None and settings.space.source == str(space_path(algo))
    point, reason = settings.default_point()
    assert reason == "" and set(point) == set(settings.names)
    searched = set(settings.names)
    assert {"env_kwargs.reward_distance_weight", "env_kwargs.reward_slip_weight"} <= searched
    assert "env_kwargs.control_period" in searched and "learning_rate" in searched
    periods = next(d for d in settings.space.dimensions if d.name.endswith("control_period"))
    assert periods.kind == "choice"
    for period in periods.choices:  # whole multiples of the 0.002 s physics step
        assert math.isclose(period / 0.002, round(period / 0.002), abs_tol=1e-9)


@pytest.mark.parametrize(
    ("leaf", "message"),
    [
        ("{loguniform: [0.0, 1.0]}", r"needs 0 < low < high"),
        ("{uniform: [2.0, 1.0]}", r"needs low < high"),
        ("{uniform: [0.1]}", r"takes \[low, high\]"),
        ("{uniform: [a, 1.0]}", r"bound 'a' must be a finite number"),
        ("{choice: []}", r"non-empty list"),
        ("{choice: [1, 1]}", r"repeats a value"),
        ("{choice: [[1, 2]]}", r"not numbers, strings, booleans or null"),
        ("{normal: [0, 1]}", r"exactly one of"),
        ("{uniform: [0.1, 0.2], choice: [1]}", r"exactly one of"),
        ("{uniform: [0.1, 0.2], schedule: cosine}", r"schedule 'cosine'"),
        ("{choice: [a, b], schedule: lin}", r"needs numeric choices"),
    ],
)
def test_bad_distributions_are_refused_with_the_file_and_the_name(tmp_path, leaf, message):
    path = _space(tmp_path, f"QuarterCarBrake-v0:\n  gamma: {leaf}\n")
    with pytest.raises(ValueError, match=message) as error:
        SearchSpace.load(path)
    assert str(path) in str(error.value) and "gamma" in str(error.value)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("QuarterCarBrake-v0:\n  n_envs: {choice: [8, 16]}\n", r"n_envs is not searched"),
        ("QuarterCarBrake-v0:\n  seed: {choice: [1, 2]}\n", r"seed is not searched"),
        ("QuarterCarBrake-v0:\n  train: {gamma: 0.9}\n", r"only \['env_kwargs'"),
        ("QuarterCarBrake-v0: {}\n", r"holds no hyperparameter"),
        ("Other-v0:\n  gamma: 0.9\n", r"needs a top-level mapping"),
        ("QuarterCarBrake-v0:\n  gamma: [0.9\n", r"not valid YAML"),
    ],
)
def test_bad_space_files_are_refused(tmp_path, text, message):
    with pytest.raises(ValueError, match=message):
        SearchSpace.load(_space(tmp_path, text))


def test_a_missing_space_file_is_named():
    with pytest.raises(ValueError, match="does not exist"):
        SearchSpace.load("no/such/space.yml")


@pytest.mark.parametrize(
    ("leaf", "message"),
    [
        ("  gamma: {uniform: [0.9, 1.5]}\n", r"gamma = 1.5 cannot be trained: gamma = 1.5 is out"),
        ("  bogus: {choice: [1, 2]}\n", r"bogus = 1 cannot be trained: unknown key"),
        (
            "  env_kwargs:\n    control_period: {choice: [0.01, 0.005]}\n",
            r"env_kwargs.control_period = 0.005 cannot be trained: .*multiple",
        ),
        ("  env_kwargs:\n    surface: {choice: [dry, tarmac]}\n", r"surface = 'tarmac'"),
    ],
)
def test_values_the_training_refuses_are_found_before_the_sweep(tmp_path, leaf, message):
    path = _space(tmp_path, "QuarterCarBrake-v0:\n" + leaf)
    with pytest.raises(ValueError, match=message) as error:
        SweepSettings.from_options(space=path)
    assert str(error.value).startswith(f"{path}: ")


def test_a_searched_key_of_a_disabled_section_is_refused(tmp_path):
    base = tmp_path / "base.yml"
    base.write_text("QuarterCarBrake-v0:\n  normalize: false\n")
    path = _space(tmp_path, "QuarterCarBrake-v0:\n  normalize:\n    clip_obs: {uniform: [5, 10]}\n")
    with pytest.raises(ValueError, match=r"normalize.clip_obs is searched, but .* normalize = F"):
        SweepSettings.from_options(hyperparams=base, space=path)


# --- settings ------------------------------------------------------------------------------
def test_parse_seeds():
    assert parse_seeds("0, 1,2") == (0, 1, 2)
    for bad in ("", "a", "-1", "1,1", str(2**32)):
        with pytest.raises(ValueError, match="--seeds"):
            parse_seeds(bad)


def test_the_defaults_of_a_search():
    settings = SweepSettings.from_options()
    assert (settings.algo, settings.trials, settings.timesteps) == ("ppo", 16, 300_000)
    assert (settings.search, settings.scheduler, settings.cpus_per_trial) == ("optuna", "fifo", 1)
    assert (settings.eval_freq, settings.n_envs, settings.max_failures) == (30_000, 128, 1)
    assert settings.seeds == (0,) and not settings.study and settings.default_trial


def test_a_study_trains_the_entry_once_per_seed(tmp_path):
    base = _base(tmp_path)
    settings = SweepSettings.from_options(hyperparams=base, seeds=(3, 1, 2))
    assert settings.study and settings.trials == 3 and settings.search == "grid"
    assert settings.names == ("seed",) and settings.space is None and not settings.default_trial
    assert settings.trial_seed({"seed": 2}) == 2
    assert settings.trial_entry({"seed": 2}) == {
        **load_hyperparams("ppo", base),
        "n_timesteps": 300_000,
        "n_envs": 128,
    }
    fixed = _space(tmp_path, "QuarterCarBrake-v0:\n  gamma: 0.97\n")
    study = SweepSettings.from_options(hyperparams=base, seeds=(0, 1), space=fixed)
    assert study.trial_entry({})["gamma"] == 0.97


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"trials": 5}, r"--trials 5: a study runs one trial per seed"),
        ({"search": "random"}, r"--search random: .* a study of one configuration"),
        ({"scheduler": "asha"}, r"--scheduler asha: a study trains every seed to the end"),
        ({"space": None}, None),
    ],
)
def test_a_study_refuses_the_options_of_a_search(options, message):
    if message is None:
        SweepSettings.from_options(seeds=(0, 1), **options)
        return
    with pytest.raises(ValueError, match=message):
        SweepSettings.from_options(seeds=(0, 1), **options)


def test_a_study_refuses_a_space_that_searches(tmp_path):
    with pytest.raises(ValueError, match=r"fixed values only, not \['learning_rate'"):
        SweepSettings.from_options(seeds=(0, 1), space=_space(tmp_path))


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"algo": "dqn"}, r"--algo 'dqn'"),
        ({"trials": 0}, r"--trials 0 must be a whole number, at least 1"),
        ({"timesteps": 1.5}, r"--timesteps 1.5 must be a whole number"),
        ({"timesteps": math.inf}, r"--timesteps inf"),
        ({"cpus_per_trial": 0}, r"--cpus-per-trial 0"),
        ({"search": "grid"}, r"--search 'grid'; allowed: \['optuna', 'random'\]"),
        ({"search": "bayes"}, r"--search 'bayes'"),
        ({"scheduler": "pbt"}, r"--scheduler 'pbt'"),
        ({"max_failures": -1}, r"--max-failures -1 must be at least 0"),
        ({"n_envs": 0}, r"--n-envs 0 must be at least 1"),
        ({"eval_freq": 0}, r"--eval-freq 0 must lie in \[1, --timesteps 300000\]"),
        ({"timesteps": 1000, "eval_freq": 2000}, r"--eval-freq 2000 must lie in \[1, "),
        ({"seeds": ()}, r"--seeds \[\]"),
        ({"hyperparams": "no/such.yml"}, r"does not exist"),
    ],
)
def test_bad_settings_are_refused_before_anything_runs(options, message):
    with pytest.raises(ValueError, match=message):
        SweepSettings.from_options(**options)


def test_the_record_gives_the_same_settings_back(tmp_path):
    base, space = _base(tmp_path), _space(tmp_path)
    settings = SweepSettings.from_options(
        hyperparams=base, space=space, trials=3, timesteps=4096, n_envs=4, scheduler="asha"
    )
    assert settings.hyperparams == str(base) and settings.entry == load_hyperparams("ppo", base)
    record = json.loads(json.dumps(settings.record(), default=str))
    assert record["versions"]["stable_baselines3"]
    if not missing_packages():  # the lowest-versions run installs no Ray
        assert record["versions"]["ray"]
    (tmp_path / "sweep.json").write_text(json.dumps(record))
    again = recorded_settings(tmp_path)
    assert again == settings and again.differences(settings) == []
    other = SweepSettings.from_options(
        hyperparams=base, space=space, trials=4, timesteps=4096, n_envs=4
    )
    assert settings.differences(other) == ["trials", "scheduler"]
    shipped = SweepSettings.from_options(space=space, trials=3, timesteps=4096, n_envs=8)
    assert "entry" in shipped.differences(settings), "another base file is another sweep"


def test_a_bad_record_is_named(tmp_path):
    (tmp_path / "sweep.json").write_text('{"algo": "ppo"}')
    with pytest.raises(ValueError, match=r"sweep.json.*not the record of a sweep"):
        recorded_settings(tmp_path)
    (tmp_path / "sweep.json").write_text("[1")
    with pytest.raises(ValueError, match="cannot be read"):
        recorded_settings(tmp_path)


def test_the_space_files_sit_next_to_the_hyperparameters():
    for algo in ("ppo", "sac", "td3"):
        content = yaml.safe_load((HYPERPARAMS_DIR / f"{algo}_space.yml").read_text())
        assert list(content) == [qcar_gym.ENV_ID]


def test_cars_that_do_not_divide_into_the_shipped_groups_are_refused_before_a_trial():
    with pytest.raises(ValueError, match="do not divide into the 8 groups"):
        SweepSettings.from_options(timesteps=4096, n_envs=4)
