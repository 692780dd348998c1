"""Packaging: the light core, the built distributions and the env's registration.

* The env, its vector env, the renderer and the baselines of ``agents`` import none of the
  training stack (what the core install, without the ``train`` extra, relies on).
* The sdist carries the tests, docs and project files; the wheel built from it declares the
  core and the extras of pyproject.toml and ships the model files, the YAMLs and py.typed.
* ``QuarterCarBrake-v0`` is registered without ``max_episode_steps``: the env truncates itself
  at ``max_episode_time`` for any control period, which a fixed registered step count could not
  follow. Wrappers that need a step count (``TimeAwareObservation``) get it from
  ``gym.make(..., max_episode_steps=round(max_episode_time / control_period))``, whose
  ``TimeLimit`` then ends an episode on the same step as the env.
"""

from __future__ import annotations

import email.parser
import subprocess
import sys
import tarfile
import tomllib
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from packaging.requirements import Requirement

import qcar_gym

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
CORE = {"numpy", "numba", "scipy", "gymnasium", "pillow"}
TRAIN = {"stable-baselines3", "torch", "rich", "tqdm", "tensorboard", "matplotlib", "pyyaml"}
#: Modules of the train extra, none of which the env-only uses may import (not yaml: numba's
#: config imports it whenever it is installed).
TRAIN_MODULES = ("torch", "stable_baselines3", "matplotlib", "rich", "tqdm", "tensorboard")

ENV_ONLY_USE = f"""
import sys
import gymnasium as gym
import numpy as np
import qcar_gym
from agents import LockedWheel, OracleSlipController, RuleBasedABS, run_episode

env = gym.make(qcar_gym.ENV_ID, control_period=0.01, v0=20.0, surface="dry", road="flat")
for controller in (LockedWheel, RuleBasedABS, OracleSlipController):
    assert run_episode(env, controller(env), seed=0)["terminated"]
env = gym.make(qcar_gym.ENV_ID, control_period=0.01, render_mode="rgb_array")
env.reset(seed=0)
assert env.render().ndim == 3
venv = gym.make_vec(qcar_gym.ENV_ID, 2, vectorization_mode="vector_entry_point")
venv.reset(seed=0)
venv.step(np.zeros((2, 1), dtype=np.float32))
print(sorted(name for name in {TRAIN_MODULES!r} if name in sys.modules))
"""


def test_the_env_the_vector_env_and_the_baselines_import_no_training_module():
    result = subprocess.run(
        [sys.executable, "-c", ENV_ONLY_USE], capture_output=True, text=True, cwd=ROOT
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.strip().splitlines()[-1] == "[]"


def _requirements(names: list[str]) -> dict[str, Requirement]:
    requirements = (Requirement(text) for text in names)
    return {r.name: r for r in requirements if r.name != "qcar-gym"}


def test_pyproject_core_is_the_env_and_train_the_training_stack():
    assert set(_requirements(PYPROJECT["project"]["dependencies"])) == CORE
    extras = PYPROJECT["project"]["optional-dependencies"]
    assert set(_requirements(extras["train"])) == TRAIN
    dev = [Requirement(text) for text in extras["dev"]]
    assert any(r.name == "qcar-gym" and r.extras == {"train", "test", "tune"} for r in dev)


@pytest.fixture(scope="module")
def distributions(tmp_path_factory) -> tuple[Path, Path]:
    """(sdist, wheel): the sdist built from the tree, the wheel built from the unpacked sdist."""
    out = tmp_path_factory.mktemp("dist")
    build_sdist = (
        "import sys; from setuptools import build_meta; build_meta.build_sdist(sys.argv[1])"
    )
    subprocess.run([sys.executable, "-c", build_sdist, str(out)], cwd=ROOT, check=True)
    (sdist,) = out.glob("qcar_gym-*.tar.gz")
    with tarfile.open(sdist) as archive:
        archive.extractall(out / "unpacked", filter="data")
    (source,) = (out / "unpacked").iterdir()
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "--wheel-dir",
            str(out),
            str(source),
        ],
        check=True,
    )
    (wheel,) = out.glob("qcar_gym-*.whl")
    return sdist, wheel


def _tree_files(folder: str, pattern: str = "*") -> set[str]:
    files = (ROOT / folder).rglob(pattern)
    return {
        p.relative_to(ROOT).as_posix()
        for p in files
        if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"
    }


@pytest.mark.slow
def test_the_sdist_carries_the_tests_docs_and_project_files(distributions):
    sdist, _ = distributions
    with tarfile.open(sdist) as archive:
        prefix = f"{sdist.name.removesuffix('.tar.gz')}/"
        members = {name.removeprefix(prefix) for name in archive.getnames()}
    expected = {
        "README.md",
        "LICENSE",
        "CHANGELOG.md",
        "CITATION.cff",
        "pyproject.toml",
        "train.py",
        "evaluate.py",
        "tests/conftest.py",
        "qcar_gym/py.typed",
    }
    expected |= (
        _tree_files("tests", "*.py") | _tree_files("docs") | _tree_files("agents/pretrained")
    )
    assert expected - members == set()


@pytest.mark.slow
def test_the_wheel_declares_core_and_extras_and_ships_the_data_files(distributions):
    _, wheel = distributions
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        (metadata_name,) = (n for n in names if n.endswith(".dist-info/METADATA"))
        metadata = email.parser.Parser().parsestr(archive.read(metadata_name).decode())

    assert metadata["License-Expression"] == "MIT"
    assert set(metadata.get_all("Provides-Extra")) == {"train", "test", "dev", "tune"}
    declared = [Requirement(text) for text in metadata.get_all("Requires-Dist")]
    core = {r.name: r for r in declared if r.marker is None}
    train = {r.name: r for r in declared if r.marker and r.marker.evaluate({"extra": "train"})}
    assert set(core) == CORE
    assert set(train) == TRAIN
    extras = PYPROJECT["project"]["optional-dependencies"]
    for built, declared_here in (
        (core, PYPROJECT["project"]["dependencies"]),
        (train, extras["train"]),
    ):
        for name, requirement in _requirements(declared_here).items():
            assert built[name].specifier == requirement.specifier, name

    dist_info = metadata_name.removesuffix("METADATA")
    shipped = {
        f"{dist_info}licenses/LICENSE",
        "qcar_gym/py.typed",
        *(f"agents/hyperparams/{algo}.yml" for algo in ("ppo", "sac", "td3", "ppo_sensors")),
        *(f"agents/hyperparams/{algo}_space.yml" for algo in ("ppo", "sac", "td3")),
        *_tree_files("agents/pretrained"),
    }
    assert shipped - names == set()
    scripts = ("train.py", "evaluate.py", "sweep.py")
    assert not any(n.startswith("tests/") or n in scripts for n in names)


def test_the_registration_has_no_step_limit_so_make_adds_no_time_limit():
    assert gym.spec(qcar_gym.ENV_ID).max_episode_steps is None
    env = gym.make(qcar_gym.ENV_ID, control_period=0.01)
    wrapped = env
    while isinstance(wrapped, gym.Wrapper):
        assert not isinstance(wrapped, gym.wrappers.TimeLimit)
        wrapped = wrapped.env


def _episode_length(env: gym.Env) -> tuple[int, bool, np.ndarray]:
    """Steps with no braking until the episode ends: (steps, truncated, last observation)."""
    env.reset(seed=0)
    steps = 0
    while True:
        obs, _, terminated, truncated, _ = env.step(env.action_space.low)
        steps += 1
        if terminated or truncated:
            return steps, truncated, obs


@pytest.mark.parametrize("control_period", [0.002, 0.01])
def test_time_aware_observation_with_the_envs_own_step_count(control_period):
    kwargs = {"control_period": control_period, "max_episode_time": 0.5, "v0": 30.0}
    kwargs |= {"surface": "dry", "road": "flat"}
    steps = round(kwargs["max_episode_time"] / control_period)
    own_steps, own_truncated, _ = _episode_length(gym.make(qcar_gym.ENV_ID, **kwargs))
    assert (own_steps, own_truncated) == (steps, True)  # the env truncates itself there

    limited = gym.make(qcar_gym.ENV_ID, max_episode_steps=steps, **kwargs)
    assert limited.spec.max_episode_steps == steps
    env = gym.wrappers.TimeAwareObservation(limited, normalize_time=True)
    length, truncated, obs = _episode_length(env)
    assert (length, truncated) == (steps, True)
    assert obs[-1] == 1.0  # the time channel: elapsed steps / steps


def test_batched_env_without_sb3_names_the_train_extra():
    code = (
        "import sys; sys.modules['stable_baselines3'] = None\n"
        "import gymnasium as gym, qcar_gym\n"
        "gym.make('QuarterCarBrake-v0').reset(seed=0)\n"
        "try:\n"
        "    qcar_gym.make_batched_vec_env(2)\n"
        "except ImportError as error:\n"
        "    print('ERROR', error)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert "ERROR make_batched_vec_env needs stable-baselines3" in out
    assert "qcar-gym[train]" in out


def test_console_scripts_are_the_top_level_programs():
    import importlib

    import train  # the top-level script, as users run it

    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert set(scripts) == {"qcar-train", "qcar-evaluate", "qcar-sweep"}
    for target in scripts.values():
        module, _, name = target.partition(":")
        assert callable(getattr(importlib.import_module(module), name))
    assert train.main is importlib.import_module("agents.cli.train").main
    import sweep

    assert sweep.main is importlib.import_module("agents.cli.sweep").main
