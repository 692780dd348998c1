"""agents.serialization: run files are read without running code from them.

A malicious model zip (a cloudpickle payload in its ``data`` JSON) and a malicious normaliser
(a pickle) are refused by ``load_policy``, ``evaluate.py --model`` and the loaders used for
resuming, and the marker file their payload would write never appears. Also: the normaliser
round trip, every refusal of ``load_policy``, plain SB3 loading our zips without this project,
and YAML tags refused by ``load_hyperparams``.
"""

from __future__ import annotations

import base64
import io
import json
import pickle
import re
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from collections.abc import Callable
from pathlib import Path

import cloudpickle
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import qcar_gym
from agents.policy import (
    PRETRAINED_DIR,
    PolicyLoadError,
    SpacesOnlyEnv,
    checkpoint_normalizer,
    load_policy,
)
from agents.serialization import (
    ModelFileError,
    ModelMismatchError,
    UnsafeModelError,
    load_model,
    load_normalizer,
    read_model_data,
    save_normalizer,
    serialized_entries,
)
from agents.training import (
    HyperparameterError,
    load_hyperparams,
    model_arguments,
    save_json,
    save_run_files,
)
from qcar_gym.envs import QuarterCarBrakeEnv
from qcar_gym.envs.setup import EnvSetup

ROOT = Path(__file__).resolve().parents[2]
ENV_KWARGS = {"control_period": 0.01}
HYPERPARAMS = {
    "policy": "MlpPolicy",
    "n_steps": 8,
    "batch_size": 16,
    "learning_rate": "lin_3e-4",
    "clip_range": 0.2,
    "normalize": {"norm_obs": True, "norm_reward": True},
    "policy_kwargs": {"net_arch": [8], "activation_fn": "tanh"},
    "env_kwargs": ENV_KWARGS,
}
OBS_MEAN = np.linspace(-0.5, 0.5, 6)  # statistics that must survive the round trip
OBS_VAR = np.linspace(0.1, 2.0, 6)


class _RunsCode:
    """Unpickles into code that writes ``marker``: a harmless stand-in for an attack."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return exec, (f"open({self.marker!r}, 'w').write('code from the file ran')",)


def _payload(marker: Path) -> str:
    """A ``:serialized:`` value as SB3 writes it (base64 of a pickle) that writes ``marker``."""
    return base64.b64encode(pickle.dumps(_RunsCode(marker))).decode()


def _normalized_venv(n_envs: int = 2) -> VecNormalize:
    venv = VecNormalize(qcar_gym.make_batched_vec_env(n_envs, seed=0, **ENV_KWARGS), gamma=0.98)
    venv.obs_rms.mean[:] = OBS_MEAN
    venv.obs_rms.var[:] = OBS_VAR
    venv.obs_rms.count = 1234.5
    venv.ret_rms.mean, venv.ret_rms.var, venv.ret_rms.count = np.float64(-0.25), 4.0, 99.0
    return venv


def _write_run(folder: Path) -> Path:
    """A run folder as train.py writes it: model.zip, vecnormalize.npz and config.json."""
    arguments = model_arguments("ppo", HYPERPARAMS)
    model = PPO("MlpPolicy", _normalized_venv(), seed=3, device="cpu", **arguments)
    save_run_files(model, folder)
    config = {"algo": "ppo", "env_kwargs": ENV_KWARGS, "hyperparams": HYPERPARAMS}
    save_json(folder / "config.json", config)
    return folder


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory) -> Path:
    return _write_run(tmp_path_factory.mktemp("run") / "ppo")


@pytest.fixture
def run_copy(run_folder, tmp_path) -> Path:
    """A copy of the run folder to tamper with."""
    return Path(shutil.copytree(run_folder, tmp_path / "run"))


def _rewrite_zip(path: Path, member: str, change: Callable[[bytes], bytes]) -> None:
    """Replace ``member`` of the zip at ``path`` by ``change(its bytes)``."""
    with zipfile.ZipFile(path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    members[member] = change(members[member])
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)


def _change_data(path: Path, change: Callable[[dict], None]) -> None:
    def rewrite(content: bytes) -> bytes:
        data = json.loads(content)
        change(data)
        return json.dumps(data).encode()

    _rewrite_zip(path, "data", rewrite)


def _plant_model_payload(folder: Path, marker: Path) -> None:
    """A ``:serialized:`` entry nothing can rebuild, whose payload writes ``marker``."""

    def plant(data: dict) -> None:
        data["reward_hook"] = {":type:": "<class 'function'>", ":serialized:": _payload(marker)}

    _change_data(folder / "model.zip", plant)


def _plant_normalizer_payload(folder: Path, marker: Path) -> None:
    """An old-format ``vecnormalize.pkl`` whose unpickling writes ``marker``."""
    (folder / "vecnormalize.npz").unlink()
    (folder / "vecnormalize.pkl").write_bytes(pickle.dumps(_RunsCode(marker)))


def _venv() -> DummyVecEnv:
    return DummyVecEnv([lambda: QuarterCarBrakeEnv(**ENV_KWARGS)])


# --- the attack files are live --------------------------------------------------------------
def test_the_payloads_run_code_when_unpickled(tmp_path):
    """Guards the tests below: unpickled as SB3 or pickle would, the payloads do run."""
    marker = tmp_path / "marker"
    cloudpickle.loads(base64.b64decode(_payload(marker)))
    assert marker.read_text() == "code from the file ran"
    marker.unlink()
    pickle.loads(pickle.dumps(_RunsCode(marker)))
    assert marker.is_file()


# --- malicious files -----------------------------------------------------------------------
#: How each attack is planted in a run folder, and what the refusal says.
ATTACKS = {
    "model": (_plant_model_payload, r"cannot be rebuilt from data: \['reward_hook'\]"),
    "normaliser": (_plant_normalizer_payload, r"vecnormalize\.pkl' is a pickle"),
}


@pytest.mark.parametrize("attack", sorted(ATTACKS))
def test_a_malicious_file_is_refused_by_load_policy(attack, run_copy, tmp_path):
    plant, message = ATTACKS[attack]
    marker = tmp_path / "marker"
    plant(run_copy, marker)
    with pytest.raises(PolicyLoadError, match=message):
        load_policy(run_copy)
    assert not marker.exists()


@pytest.mark.parametrize("attack", sorted(ATTACKS))
def test_a_malicious_file_is_refused_by_evaluate(attack, run_copy, tmp_path):
    plant, message = ATTACKS[attack]
    marker, out = tmp_path / "marker", tmp_path / "eval"
    plant(run_copy, marker)
    command = [sys.executable, "evaluate.py", "--model", str(run_copy), "--out", str(out)]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 2, result.stderr
    assert "error:" in result.stderr and re.search(message, result.stderr)
    assert not marker.exists() and not out.exists()


def test_malicious_files_are_refused_by_the_loaders_used_for_resuming(run_copy, tmp_path):
    marker = tmp_path / "marker"
    for plant, _ in ATTACKS.values():
        plant(run_copy, marker)
    venv = _normalized_venv()
    arguments = model_arguments("ppo", HYPERPARAMS)
    with pytest.raises(UnsafeModelError, match="reward_hook"):
        load_model(PPO, run_copy / "model.zip", env=venv, arguments=arguments)
    with pytest.raises(UnsafeModelError, match="would run code"):
        load_normalizer(run_copy / "vecnormalize.pkl", venv)
    assert not marker.exists()


def test_a_payload_in_an_entry_that_is_rebuilt_is_never_unpickled(run_copy, tmp_path):
    """Entries rebuilt from data (here every one SB3 writes) replace the payloads unread."""
    marker = tmp_path / "marker"

    def plant_everywhere(data: dict) -> None:
        for name in serialized_entries(data):
            data[name][":serialized:"] = _payload(marker)

    _change_data(run_copy / "model.zip", plant_everywhere)
    policy = load_policy(run_copy)
    assert policy.model.learning_rate.start == 3e-4
    assert not marker.exists()


def test_sb3_never_unpickles_a_model_of_ours(run_folder, monkeypatch):
    def refuse(*_):
        raise AssertionError("cloudpickle.loads was called")

    monkeypatch.setattr(cloudpickle, "loads", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    monkeypatch.setattr(pickle, "load", refuse)
    for folder in (run_folder, PRETRAINED_DIR):
        assert load_policy(folder).model.policy is not None


def test_a_pickled_object_in_the_weights_is_refused(run_copy, tmp_path):
    """SB3 reads the weights with torch.load(weights_only=True), which refuses objects."""
    marker = tmp_path / "marker"

    def poison(content: bytes) -> bytes:
        buffer = io.BytesIO()
        torch.save({"weight": _RunsCode(marker)}, buffer)
        return buffer.getvalue()

    _rewrite_zip(run_copy / "model.zip", "policy.pth", poison)
    with pytest.raises(PolicyLoadError, match="corrupt"):
        load_policy(run_copy)
    assert not marker.exists()


# --- old formats load with trust=True -------------------------------------------------------
def test_an_old_format_run_loads_with_trust_only(tmp_path):
    """SB3's own save (a lambda schedule: pickled by value) and a pickled VecNormalize."""
    folder = tmp_path / "old"
    folder.mkdir()
    venv = _normalized_venv()
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=16, learning_rate=lambda p: 1e-4 * p)
    model.save(folder / "model.zip")
    venv.save(str(folder / "vecnormalize.pkl"))
    save_json(folder / "config.json", {"algo": "ppo", "env_kwargs": ENV_KWARGS})
    assert "learning_rate" in serialized_entries(read_model_data(folder / "model.zip"))
    with pytest.raises(UnsafeModelError, match=r"\['learning_rate', 'lr_schedule'\]"):
        load_model(PPO, folder / "model.zip", env=venv)
    with pytest.raises(PolicyLoadError, match=r"\['learning_rate', 'lr_schedule'\]"):
        load_policy(folder)  # not replaced by SB3's default learning rate (a float)
    with pytest.raises(UnsafeModelError, match="is a pickle"):
        load_normalizer(folder / "vecnormalize.pkl", _venv())
    policy = load_policy(folder, trust=True)
    assert policy.model.learning_rate(0.5) == 1e-4 * 0.5  # the pickled lambda itself
    obs = np.linspace(0.0, 1.0, 6, dtype=np.float32)
    np.testing.assert_array_equal(policy.normalizer.normalize_obs(obs), venv.normalize_obs(obs))


def test_the_schedule_of_our_old_zips_is_rebuilt_as_sb3s(run_copy, tmp_path):
    """Zips before this change pickled agents.training.LinearSchedule(initial)."""
    marker = tmp_path / "marker"

    def old_schedule(data: dict) -> None:
        data["learning_rate"] = {
            ":type:": "<class 'agents.training.LinearSchedule'>",
            ":serialized:": _payload(marker),
            "initial": 2e-4,
        }

    _change_data(run_copy / "model.zip", old_schedule)
    rate = load_policy(run_copy).model.learning_rate
    assert isinstance(rate, LinearSchedule)
    assert (rate.start, rate.end, rate.end_fraction) == (2e-4, 0.0, 1.0)
    assert not marker.exists()


# --- the normaliser file --------------------------------------------------------------------
def test_normaliser_round_trip(tmp_path):
    original = _normalized_venv()
    original.training, original.clip_obs = False, 5.0
    save_normalizer(original, tmp_path / "n.npz")
    with np.load(tmp_path / "n.npz", allow_pickle=False) as arrays:
        assert sorted(arrays.files) == [
            "clip_obs",
            "clip_reward",
            "epsilon",
            "gamma",
            "norm_obs",
            "norm_reward",
            "obs_rms_count",
            "obs_rms_mean",
            "obs_rms_var",
            "ret_rms_count",
            "ret_rms_mean",
            "ret_rms_var",
            "training",
        ]
    loaded = load_normalizer(tmp_path / "n.npz", qcar_gym.make_batched_vec_env(3, seed=1))
    obs = np.random.default_rng(0).uniform(-1.0, 2.0, size=(50, 6)).astype(np.float32)
    np.testing.assert_array_equal(loaded.normalize_obs(obs), original.normalize_obs(obs))
    rewards = np.linspace(-1.0, 1.0, 7)
    np.testing.assert_array_equal(
        loaded.normalize_reward(rewards), original.normalize_reward(rewards)
    )
    for name in ("training", "clip_obs", "clip_reward", "epsilon", "gamma", "norm_reward"):
        assert getattr(loaded, name) == getattr(original, name), name
    assert (loaded.obs_rms.count, loaded.ret_rms.count) == (1234.5, 99.0)
    assert loaded.num_envs == 3


def test_a_normaliser_without_observation_statistics_round_trips(tmp_path):
    """SAC's and TD3's (norm_obs false): SB3 keeps no obs_rms then."""
    original = VecNormalize(qcar_gym.make_batched_vec_env(2, seed=0), norm_obs=False)
    original.ret_rms.var = np.float64(3.0)
    save_normalizer(original, tmp_path / "n.npz")
    loaded = load_normalizer(tmp_path / "n.npz", qcar_gym.make_batched_vec_env(2, seed=0))
    assert loaded.norm_obs is False and not hasattr(loaded, "obs_rms")
    assert loaded.ret_rms.var == 3.0


def test_a_normaliser_of_other_observations_is_refused(tmp_path):
    save_normalizer(_normalized_venv(), tmp_path / "n.npz")
    box = EnvSetup.from_kwargs(observation="sensors").observation_space()
    venv = DummyVecEnv([lambda: SpacesOnlyEnv(box, box)])
    with pytest.raises(ValueError, match=r"shape \(6,\).*shape \(4,\)"):
        load_normalizer(tmp_path / "n.npz", venv)


def test_a_corrupt_normaliser_is_refused(tmp_path):
    save_normalizer(_normalized_venv(), tmp_path / "n.npz")
    content = (tmp_path / "n.npz").read_bytes()
    (tmp_path / "n.npz").write_bytes(content[: len(content) // 2])
    with pytest.raises(ModelFileError, match="is corrupt"):
        load_normalizer(tmp_path / "n.npz", _venv())
    np.savez(tmp_path / "partial.npz", clip_obs=10.0)
    with pytest.raises(ModelFileError, match="it has no 'clip_reward'"):
        load_normalizer(tmp_path / "partial.npz", _venv())


# --- every refusal of load_policy -----------------------------------------------------------
def test_a_missing_normaliser_of_a_normalised_model_is_refused(run_copy):
    (run_copy / "vecnormalize.npz").unlink()
    with pytest.raises(PolicyLoadError, match=r"normaliser '.*vecnormalize\.npz' is missing"):
        load_policy(run_copy)


def test_a_model_without_its_config_is_refused(run_copy):
    (run_copy / "config.json").unlink()
    with pytest.raises(PolicyLoadError, match=r"run config '.*config\.json' is missing"):
        load_policy(run_copy / "model.zip")


def test_a_truncated_model_is_refused(run_copy):
    content = (run_copy / "model.zip").read_bytes()
    (run_copy / "model.zip").write_bytes(content[: len(content) - 200])
    with pytest.raises(PolicyLoadError, match=r"model\.zip' is corrupt"):
        load_policy(run_copy)


def test_corrupt_weights_are_refused(run_copy):
    _rewrite_zip(run_copy / "model.zip", "policy.pth", lambda content: b"not torch" * 10)
    with pytest.raises(PolicyLoadError, match=r"model\.zip' is corrupt"):
        load_policy(run_copy)


def test_a_model_of_another_algorithm_is_refused(run_copy):
    config = json.loads((run_copy / "config.json").read_text())
    save_json(run_copy / "config.json", {**config, "algo": "sac", "hyperparams": {}})
    with pytest.raises(PolicyLoadError, match=r"ActorCriticPolicy policy, not one of SAC's"):
        load_policy(run_copy)
    with pytest.raises(ModelMismatchError, match="not one of SAC's"):
        load_model(SAC, run_copy / "model.zip", env=_venv())


def test_a_model_of_other_observations_is_refused(run_copy):
    config = json.loads((run_copy / "config.json").read_text())
    env_kwargs = {**ENV_KWARGS, "observation": "sensors"}
    save_json(run_copy / "config.json", {**config, "env_kwargs": env_kwargs})
    with pytest.raises(PolicyLoadError, match=r"observation_space Box\(shape \[6\]"):
        load_policy(run_copy)


def test_a_model_needs_spaces_to_be_loaded_without_trust(run_folder):
    with pytest.raises(
        UnsafeModelError, match="observation_space: pass env= or observation_space="
    ):
        load_model(PPO, run_folder / "model.zip")


# --- what training writes -------------------------------------------------------------------
def test_training_writes_data_only_files(run_folder):
    assert sorted(p.name for p in run_folder.iterdir()) == [
        "config.json",
        "model.zip",
        "vecnormalize.npz",
    ]
    data = (zipfile.ZipFile(run_folder / "model.zip").read("data")).decode()
    assert "agents." not in data  # nothing of this project is pickled into the zip
    policy = load_policy(run_folder)
    np.testing.assert_array_equal(policy.normalizer.obs_rms.mean, OBS_MEAN)
    assert policy.model.learning_rate.start == 3e-4


def test_the_normaliser_next_to_a_model_file(tmp_path):
    """The .npz; an old-format .pkl only when there is no .npz (load_normalizer refuses it)."""
    final, checkpoint = tmp_path / "model.zip", tmp_path / "model_256_steps.zip"
    assert checkpoint_normalizer(final) == tmp_path / "vecnormalize.npz"
    assert checkpoint_normalizer(checkpoint) == tmp_path / "model_vecnormalize_256_steps.npz"
    (tmp_path / "model_vecnormalize_256_steps.pkl").touch()
    assert checkpoint_normalizer(checkpoint) == tmp_path / "model_vecnormalize_256_steps.pkl"
    (tmp_path / "model_vecnormalize_256_steps.npz").touch()
    assert checkpoint_normalizer(checkpoint) == tmp_path / "model_vecnormalize_256_steps.npz"


def test_plain_sb3_loads_our_zips_without_this_project(run_folder, tmp_path):
    """In a process where neither agents nor qcar_gym can be imported (-I -S, site-packages
    added without its .pth files, which install the editable finder)."""
    paths = sorted({sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]})
    script = f"""
import importlib.util, sys
sys.path.extend({paths!r})
assert importlib.util.find_spec("agents") is None and importlib.util.find_spec("qcar_gym") is None
from stable_baselines3 import PPO
for path in sys.argv[1:]:
    print(PPO.load(path, device="cpu").learning_rate)
"""
    zips = [str(run_folder / "model.zip"), str(PRETRAINED_DIR / "model.zip")]
    result = subprocess.run(
        [sys.executable, "-I", "-S", "-c", script, *zips],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == [
        "LinearSchedule(start=0.0003, end=0.0, end_fraction=1.0)",
        "1e-05",  # the shipped policy's constant fine-tuning rate (agents/hyperparams/ppo.yml)
    ]


def test_the_shipped_policy_is_data_only():
    assert sorted(p.name for p in PRETRAINED_DIR.iterdir() if p.is_file()) == [
        "config.json",
        "model.zip",
        "vecnormalize.npz",
    ]
    policy = load_policy()
    assert policy.normalizer is not None and policy.normalizer.norm_obs


def test_yaml_python_tags_are_refused(tmp_path):
    marker = tmp_path / "marker"
    tagged = tmp_path / "tagged.yml"
    tagged.write_text(
        "QuarterCarBrake-v0:\n"
        f"  n_envs: !!python/object/apply:os.system ['touch {marker}']\n"
        "  policy_kwargs: !!python/object:collections.OrderedDict {}\n"
    )
    with pytest.raises(HyperparameterError, match="not valid YAML"):
        load_hyperparams("ppo", tagged)
    assert not marker.exists()
