"""The envs and the model of a training run (:class:`~agents.experiment.config.RunConfig`)."""

from __future__ import annotations

import importlib.util

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import (
    DummyVecEnv,
    VecEnv,
    VecFrameStack,
    VecMonitor,
    VecNormalize,
)

import qcar_gym
from agents.actuator_input import VecActuatorInput, wants_actuator_input
from agents.estimation import VecSpeedEstimate, wants_estimates
from agents.experiment.config import RunConfig
from agents.experiment.randomization import Randomization, randomized_batched_env
from agents.serialization import load_model, load_normalizer
from agents.training import (
    ALGORITHMS,
    VALIDATION_SCENARIOS,
    ScenarioCycle,
    frame_stack,
    model_arguments,
)
from qcar_gym.envs import QuarterCarBrakeEnv

HAVE_TENSORBOARD = importlib.util.find_spec("tensorboard") is not None


def build_envs(config: RunConfig) -> tuple[VecEnv, VecEnv]:
    """(training VecEnv, validation VecEnv), normalised when configured.

    Training: the batched env of ``n_envs`` cars (car i seeded ``seed + i``), or with a
    ``randomize`` entry one batched env per group of randomised arguments
    (:mod:`agents.experiment.randomization`). Validation: one
    env cycling through VALIDATION_SCENARIOS. With ``speed_estimate`` both get the speed
    estimates appended (:mod:`agents.estimation`), with ``actuator_input`` then each car's
    actuator time constant (:mod:`agents.actuator_input`). A resumed normaliser (read as data,
    :func:`agents.serialization.load_normalizer`) continues its statistics; the validation
    normaliser is frozen (the EvalCallback syncs it with the training one). Raises
    ``ValueError`` for bad env arguments or a normaliser that does not fit.
    """
    randomization = Randomization.from_entry(config.hyperparams.get("randomize"))
    if randomization is not None:
        cars: VecEnv = randomized_batched_env(
            config.n_envs, config.seed, config.env_kwargs, randomization
        )
    else:
        cars = qcar_gym.make_batched_vec_env(config.n_envs, seed=config.seed, **config.env_kwargs)
    validation: VecEnv = DummyVecEnv(
        [lambda: ScenarioCycle(QuarterCarBrakeEnv(**config.env_kwargs), VALIDATION_SCENARIOS)]
    )
    if wants_estimates(config.hyperparams):  # both alike: SB3 syncs their wrappers in step
        cars = VecSpeedEstimate(cars, config.env_kwargs)
        validation = VecSpeedEstimate(validation, config.env_kwargs)
    if wants_actuator_input(config.hyperparams):
        cars, validation = VecActuatorInput(cars), VecActuatorInput(validation)
    venv: VecEnv = VecMonitor(cars)
    eval_env = VecMonitor(validation)
    if config.normalize is not None:
        resumed = config.resume.normalizer if config.resume else None
        if resumed is not None:
            venv = load_normalizer(resumed, venv, trust=config.trust)
        else:
            venv = VecNormalize(venv, **config.normalize)
        eval_env = VecNormalize(eval_env, training=False, **config.normalize)
        if resumed is not None and config.hyperparams.get("distill") not in (None, False):
            venv.training = False  # frozen after the warm start (experiment.run.freeze_normalizer)
    frames = frame_stack(config.hyperparams)
    if frames > 1:  # as the Zoo does: normalise each observation, then stack them
        venv, eval_env = VecFrameStack(venv, frames), VecFrameStack(eval_env, frames)
    return venv, eval_env


def build_model(config: RunConfig, venv: VecEnv) -> BaseAlgorithm:
    """The resumed model on ``venv`` (read without unpickling,
    :func:`agents.serialization.load_model`; pickles only with ``config.trust``), or a new
    one seeded with ``config.seed`` (CPU)."""
    algorithm = ALGORITHMS[config.algo]
    use_tensorboard = config.tensorboard and HAVE_TENSORBOARD
    tensorboard = str(config.folder.tensorboard) if use_tensorboard else None
    if config.resume:
        hyperparams = config.resume.config.get("hyperparams") or config.hyperparams
        return load_model(
            algorithm,
            config.resume.model,
            env=venv,
            device="cpu",
            trust=config.trust,
            arguments=model_arguments(config.algo, dict(hyperparams)),
            tensorboard_log=tensorboard,
        )
    return algorithm(
        config.hyperparams.get("policy", "MlpPolicy"),
        venv,
        seed=config.seed,
        device="cpu",
        tensorboard_log=tensorboard,
        verbose=0,
        **config.model_kwargs,
    )
