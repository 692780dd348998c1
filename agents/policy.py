"""Load a trained policy (a run folder of ``train.py``) as a controller for single envs.

Nothing is unpickled: the model and its normaliser come through :mod:`agents.serialization`,
which refuses files that would run code (:class:`~agents.serialization.UnsafeModelError`)
unless ``trust=True``.
"""

from __future__ import annotations

import copy
import functools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv

from agents.actuator_input import appended, scaled
from agents.baselines import FULL_BRAKE, resolution_fail_safe_reason, start_fail_safe_reason
from agents.estimation import SpeedEstimates
from agents.serialization import ModelMismatchError, load_model, load_normalizer
from qcar_gym.envs.setup import ACTION_MAPPINGS, EnvSetup, action_of, actions_to_commands
from qcar_gym.envs.spec import ACTUATOR_CHANNEL, ObservationLayout

PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
#: The shipped policies by name: ``load_policy("sensors")``; ``load_policy()`` is ``"full"``.
PRETRAINED: dict[str, Path] = {
    "full": PRETRAINED_DIR,  # the full observation
    "sensors": PRETRAINED_DIR / "sensors",  # wheel speed and accelerometer only
}

#: Names inside a run folder of ``train.py`` (see :mod:`agents.experiment`).
MODEL_FILE = "model.zip"
NORMALIZER_SUFFIX = ".npz"
NORMALIZER_FILE = f"vecnormalize{NORMALIZER_SUFFIX}"
LEGACY_NORMALIZER_SUFFIX = ".pkl"  # a pickled VecNormalize: loaded only with trust=True
CONFIG_FILE = "config.json"
BEST_DIR = "best"
CHECKPOINTS_DIR = "checkpoints"


class PolicyLoadError(ValueError):
    """A model path that does not hold a usable trained policy."""


class TrainedPolicy:
    """A trained SB3 model with its observation normaliser, for raw single-env observations.

    ``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)``
    follows SB3's convention. ``env_kwargs`` are the env arguments the policy was trained with
    (control period, observation kind, ...): build the evaluation env with them. A policy
    trained with ``speed_estimate`` computes the estimates from the observations it is given
    (:mod:`agents.estimation`); its ``state`` is then an :class:`EstimatorState`. A policy
    trained with ``actuator_input`` appends the actuator time constant it was told
    (:attr:`told_time_constant`, :meth:`told`; :mod:`agents.actuator_input`).
    """

    def __init__(
        self,
        model,
        normalizer,
        env_kwargs: dict[str, Any],
        path: Path,
        config: dict,
        frame_stack: int = 1,
        speed_estimate: bool = False,
        actuator_input: bool = False,
    ):
        from agents.experiment.randomization import Randomization

        self.model = model
        self.normalizer = normalizer
        self.env_kwargs = env_kwargs
        self.path = path
        self.config = config
        self.frame_stack = frame_stack
        #: Whether the policy reads the speed estimates (:mod:`agents.estimation`) too.
        self.speed_estimate = speed_estimate
        #: Whether the policy reads the actuator's time constant (:mod:`agents.actuator_input`).
        self.actuator_input = actuator_input
        #: The actuator time constant τ_a [s] the policy is told (with ``actuator_input``; else
        #: None): its nominal one (:attr:`nominal_actuator_time_constant`) until :meth:`told`.
        self.told_time_constant: float | None = (
            self.nominal_actuator_time_constant if actuator_input else None
        )
        #: The training's car groups of sensor noise, lag and road (its hyperparams'
        #: ``randomize``; None: one configuration). ``ValueError`` for a malformed entry.
        self.randomization = Randomization.from_entry(
            (config.get("hyperparams") or {}).get("randomize")
        )

    @functools.cached_property
    def setup(self) -> EnvSetup:
        """The env arguments the policy was trained with, validated (its ``env_kwargs``)."""
        return EnvSetup.from_kwargs(**self.env_kwargs)

    @property
    def layout(self) -> ObservationLayout:
        """The observation the policy was trained on (channels and scales)."""
        return self.setup.layout

    @property
    def nominal_actuator_time_constant(self) -> float:
        """τ_n [s]: the actuator time constant of the policy's env arguments (0: ideal), the
        one :class:`CommandLag` matches on a faster actuator. A policy trained with lag groups
        (``randomize``) has seen others too; τ_n is the one it is evaluated at."""
        return float(self.setup.arguments["actuator_time_constant"])

    @functools.cached_property
    def trained_noise(self) -> float:
        """The largest ``sensor_noise`` [-] (in observation units) the policy was trained
        with: of its env or of its ``randomize`` groups."""
        noises = [float(self.env_kwargs.get("sensor_noise", 0.0))]
        if self.randomization is not None:
            noises += [float(v) for v in self.randomization.values.get("sensor_noise", ())]
        return max(noises)

    @property
    def trained_speed_noise(self) -> float:
        """The largest per-sample wheel-speed noise σ_v [m/s] the policy was trained with:
        :attr:`trained_noise` times its wheel-speed channel's scale (its v0 range top)."""
        return self.trained_noise * self.layout.scale("wheel_speed")

    def told(self, time_constant: float) -> TrainedPolicy:
        """This policy (the same model and normaliser) told that the actuator's time constant
        is ``time_constant`` [s] (≥ 0, finite): a copy; the policy itself is unchanged.
        ``ValueError`` for a bad value, or for a policy trained without ``actuator_input``."""
        if not self.actuator_input:
            raise ValueError(
                f"{self!r} was trained without actuator_input: it reads no actuator time constant"
            )
        scaled(time_constant)  # ValueError for a bad one
        twin = copy.copy(self)
        twin.told_time_constant = float(time_constant)
        return twin

    def for_env(self, env: Any, fail_safe: bool = True, match_actuator: bool = True) -> Any:
        """A predictor of this policy for ``env``.

        Built in three layers, each only where it is needed:

        1. a :class:`ChannelAdapter` when ``env``'s observation is not the training one: it
           picks the training channels by name (and rescales them), e.g. for an env with an
           actuator lag the policy was not trained with;
        2. with ``match_actuator`` (the default), a :class:`CommandLag` when ``env``'s actuator
           is faster than the policy's nominal one (:attr:`nominal_actuator_time_constant` τ_n
           > the env's τ_a, beyond a relative 1e-9): its commands pass a first-order lag of
           τ_n − τ_a, so that the lag and the env's actuator in series respond about as the
           nominal actuator (see :class:`CommandLag`; a rate limit is not modelled);
        3. with ``fail_safe`` (the default), a :class:`FailSafe` in front, which brakes fully
           through the stops that a production ABS would not cycle or that lie outside the
           policy's training (its docstring).

        A policy with ``actuator_input`` is told the time constant of what reaches the brake:
        the env's τ_a, or τ_n where a :class:`CommandLag` matches a faster actuator to it.
        Without any of these it is the policy itself. Pass the ``state`` the predictor returns
        back to it, as SB3's convention has it: a None ``state`` starts a stop. ``ValueError``
        naming a channel the policy needs and ``env`` lacks."""
        base = getattr(env, "unwrapped", env)  # gym.make's wrappers do not forward these
        given = base.observation_layout
        nominal, actual = self.nominal_actuator_time_constant, float(base.actuator_time_constant)
        matched = match_actuator and nominal > actual * (1.0 + 1e-9)  # not for a last bit
        policy = self.told(nominal if matched else actual) if self.actuator_input else self
        predictor: Any = policy
        if not self._is_training_layout(given):
            predictor = ChannelAdapter(policy, self.layout, given)
        if matched:
            predictor = CommandLag(
                predictor, nominal - actual, float(base.control_period), base.setup.action_mapping
            )
        if not fail_safe:
            return predictor
        noise = float(base.sensor_noise)
        return FailSafe(
            predictor,
            given,
            noise,
            self.trained_noise,
            self.trained_speed_noise,
            float(base.control_period),
        )

    def _is_training_layout(self, given: ObservationLayout) -> bool:
        """Whether ``given`` has the training channels, bounds and scales."""
        trained = self.layout
        if given.names != trained.names or not np.array_equal(given.high, trained.high):
            return False
        return [given.scale(n) for n in given.names] == [trained.scale(n) for n in given.names]

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """SB3's ``predict`` on a raw observation (or a batch). A policy trained on stacked
        observations (``frame_stack`` n > 1) keeps the last n normalised ones in ``state``, as
        SB3's ``VecFrameStack`` does: zeros before the first, which an ``episode_start`` (or a
        None ``state``) brings back."""
        obs = np.asarray(obs, dtype=np.float32)
        channels = len(self.layout.names)
        if obs.ndim == 0 or obs.shape[-1] != channels:
            raise ValueError(
                f"the policy reads {channels} channels {list(self.layout.names)}, the "
                f"observation has shape {obs.shape}: for an env with other channels (e.g. no "
                "actuator lag) predict through policy.for_env(env)"
            )
        estimator = None
        if self.speed_estimate:
            obs, estimator = self._with_estimates(obs, state, episode_start)
            state = estimator.stack
        if self.told_time_constant is not None:
            obs = appended(obs, scaled(self.told_time_constant))
        if self.normalizer is not None and self.normalizer.norm_obs:
            obs = self.normalizer.normalize_obs(obs).astype(np.float32)
        if self.frame_stack > 1:
            state = self._stacked(obs, state, episode_start)
            obs = state
        action, _ = self.model.predict(obs, deterministic=deterministic)
        if estimator is not None:
            return action, EstimatorState(estimator.estimates, state)
        return action, state

    def _with_estimates(
        self, obs: np.ndarray, state: Any, episode_start: Any
    ) -> tuple[np.ndarray, EstimatorState]:
        """``obs`` with the speed estimates appended, and the state that carries them on."""
        rows = obs.reshape(-1, obs.shape[-1])
        if not isinstance(state, EstimatorState) or len(state.estimates) != len(rows):
            estimates = SpeedEstimates.for_env_kwargs(self.env_kwargs, len(rows))
            state, starts = EstimatorState(estimates), np.ones(len(rows), dtype=bool)
        else:
            state = EstimatorState(state.estimates.copy(), state.stack)  # the caller's is kept
            starts = _start_flags(episode_start, len(rows))
        wide = state.estimates.append(rows, starts)
        return wide.reshape(*obs.shape[:-1], wide.shape[-1]), state

    def _stacked(self, obs: np.ndarray, state: Any, episode_start: Any) -> np.ndarray:
        width = obs.shape[-1]
        if state is None:
            state = np.zeros((*obs.shape[:-1], width * self.frame_stack), dtype=np.float32)
        else:
            state = np.roll(state, -width, axis=-1)
        starts = _start_flags(episode_start, 1 if obs.ndim == 1 else obs.shape[0])
        if obs.ndim == 1:
            if starts[0]:
                state[:] = 0.0
        else:
            state[starts] = 0.0
        state[..., -width:] = obs
        return state

    def __repr__(self) -> str:
        return f"TrainedPolicy({str(self.path)!r}, algo={self.config.get('algo')!r})"


def _start_flags(episode_start: Any, rows: int) -> np.ndarray:
    """SB3's ``episode_start`` as one bool per observation row: None is no start, one flag
    (a bool or an array of one) holds for every row; ``ValueError`` for another count."""
    if episode_start is None:
        return np.zeros(rows, dtype=bool)
    flags = np.asarray(episode_start, dtype=bool).reshape(-1)
    if flags.size == 1:
        return np.full(rows, bool(flags[0]))
    if flags.size != rows:
        raise ValueError(
            f"episode_start of shape {np.shape(episode_start)} for {rows} observation row(s): "
            "give one flag, or one per row"
        )
    return flags


def _observation_rows(obs: Any, state: Any, state_type: type) -> np.ndarray:
    """``obs`` (one env's or a batch) as float32 rows, after checking that ``state`` is None or a
    ``state_type``: ``TypeError`` naming what to pass back (the predictors of
    :meth:`TrainedPolicy.for_env` keep their own state types)."""
    if state is not None and not isinstance(state, state_type):
        raise TypeError(
            f"state of type {type(state).__name__}: pass back the {state_type.__name__} that "
            "this predictor returned (or None at the start of a stop)"
        )
    rows = np.atleast_1d(np.asarray(obs, dtype=np.float32))
    return rows.reshape(-1, rows.shape[-1])


@dataclass
class EstimatorState:
    """The ``state`` of a policy with speed estimates: each env's filter and, with
    ``frame_stack`` > 1, the stacked observations."""

    estimates: SpeedEstimates
    stack: np.ndarray | None = None


#: Fail-safe reason of a stop whose sensor noise the policy was not trained with.
UNTRAINED_NOISE_REASON = "sensor noise beyond the policy's training"
#: The fail-safe's resolution check runs on each of a stop's first START_SAMPLES observations
#: (0 to 12 ms at the shipped policies' 4 ms control period), on the filtered speed estimate: one
#: wheel-speed reading 2.6 σ_v high had let the full policy brake a stop from 30 km/h whose noise
#: it cannot resolve there (μ_n 1.5, flat road, noise 0.03, no lag: 1.017 × the locked wheel's
#: distance; 1.003 braked fully from the second observation).
START_SAMPLES = 4


class FailSafe:
    """A trained policy's predictor behind the fail-safe of a production ABS.

    From the vehicle-speed estimate v̂ and the env's per-sample wheel-speed noise σ_v =
    ``sensor_noise`` × its wheel-speed scale [m/s] it checks whether the policy brakes this
    stop. v̂ is that of the rule-based ABS's Kalman filter (:class:`agents.baselines.
    SpeedObserver`, through :class:`agents.estimation.SpeedEstimates`, designed for the env's
    noise): it starts at the stop's first wheel-speed reading (the wheel still rolls freely)
    and is refined by the next ones and the accelerometer. Full braking (a = +1, as
    :class:`agents.LockedWheel`) from the first check that fails to the end of the stop, with
    the reason in :attr:`fail_safe`, when

    * the rule-based ABS's start checks fail, the second repeated on the refined v̂: at the
      first observation v̂ (there the reading) below START_SPEED
      (:func:`agents.baselines.start_fail_safe_reason`), or at any of the first
      :data:`START_SAMPLES` σ_v > START_RESOLUTION v̂ (the slip cannot be resolved at this
      speed; :func:`agents.baselines.resolution_fail_safe_reason`). The rule-based ABS makes
      both at its first observation only; repeating the second keeps one reading far off from
      deciding it, and so this fail-safe brakes fully some stops that the rule-based ABS
      cycles;
    * the env's noise exceeds the largest the policy was trained with, in m/s on the wheel
      speed (:attr:`TrainedPolicy.trained_speed_noise`) or in observation units on any channel
      (:attr:`TrainedPolicy.trained_noise`): a learned controller is not trusted outside its
      training (``UNTRAINED_NOISE_REASON``).

    So only the resolution check may fail after a stop's first observation. Until a check
    fails, and in the stops where none fails, the actions are the predictor's, bit for bit: it
    runs on every observation (so that its state is the one it has without the fail-safe) and
    its action is returned as it is.
    Takes one env's observations or a batch (one decision per row). Its ``state`` is a
    :class:`FailSafeState`, the policy's own, the decisions, the counts of checked
    observations and the speed filters; pass it back at every step: a
    None ``state`` (or one of another batch size) starts a stop in every row, an
    ``episode_start`` in its rows.

    Args:
        predictor: the policy for this env (or the layers :meth:`TrainedPolicy.for_env` puts
            in front of it: :class:`ChannelAdapter`, :class:`CommandLag`).
        layout: the env's observation layout.
        sensor_noise: the env's ``sensor_noise`` [-].
        trained_noise, trained_speed_noise: the largest the policy was trained with [-], [m/s].
        control_period: the env's control period h_c [s] (the filter's step), > 0.
    """

    def __init__(
        self,
        predictor: Any,
        layout: ObservationLayout,
        sensor_noise: float,
        trained_noise: float,
        trained_speed_noise: float,
        control_period: float,
    ) -> None:
        if not 0.0 < control_period < math.inf:
            raise ValueError(f"control_period = {control_period!r} s must be finite and > 0")
        self.predictor = predictor
        self._layout = layout
        self._sensor_noise = float(sensor_noise)
        self._control_period = float(control_period)
        #: σ_v of the env's wheel-speed channel, per sample [m/s].
        self.speed_noise = float(sensor_noise) * layout.scale("wheel_speed")
        # the same noise computed from two layouts may differ in the last bit
        tolerance = 1.0 + 1e-9
        #: Whether the env's noise is beyond the policy's training.
        self.untrained = (
            float(sensor_noise) > trained_noise * tolerance
            or self.speed_noise > trained_speed_noise * tolerance
        )
        #: Why the (first) env's present stop is braked fully ("" while the policy brakes it).
        self.fail_safe = ""

    def reason(self, speed: float, first: bool = True) -> str:
        """The fail-safe reason of a stop whose speed estimate is ``speed`` [m/s] at its first
        observation (``first``) or at a later one of the first :data:`START_SAMPLES`, where
        only the resolution is checked ("" if the policy brakes it)."""
        if self.untrained:
            return UNTRAINED_NOISE_REASON
        if first:
            return start_fail_safe_reason(speed, self.speed_noise)
        return resolution_fail_safe_reason(speed, self.speed_noise)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """SB3's ``predict``: the policy's action, or full braking in the rows whose stop the
        fail-safe brakes, and the :class:`FailSafeState`."""
        rows = _observation_rows(obs, state, FailSafeState)
        if state is None or len(state.reasons) != len(rows):
            inner, reasons, checked = None, [""] * len(rows), [0] * len(rows)
            starts = np.ones(len(rows), dtype=bool)
            estimates = SpeedEstimates(
                self._layout, self._control_period, self._sensor_noise, len(rows)
            )
            going_on: list[int] = []
        else:
            inner, reasons, checked = state.inner, list(state.reasons), list(state.checked)
            starts = _start_flags(episode_start, len(rows))
            going_on = [  # stops still in their check; a start gets a new filter
                i
                for i in range(len(rows))
                if not starts[i] and checked[i] < START_SAMPLES and not reasons[i]
            ]
            estimates = state.estimates
            if going_on or starts.any():  # the caller's filters are kept: copy those moved on
                estimates = estimates.copy(going_on)
        for i in [*np.flatnonzero(starts).tolist(), *going_on]:
            start = bool(starts[i])
            estimates.update(i, rows[i], start)
            checked[i] = 1 if start else checked[i] + 1
            reasons[i] = self.reason(estimates.observers[i].vehicle, first=start)
        action, inner = self.predictor.predict(obs, inner, episode_start, deterministic)
        braked = np.array([bool(r) for r in reasons], dtype=bool)
        if braked.any():
            action = np.array(action, copy=True)
            action.reshape(len(rows), -1)[braked] = FULL_BRAKE
        self.fail_safe = reasons[0] if reasons else ""
        return action, FailSafeState(inner, tuple(reasons), tuple(checked), estimates)


@dataclass(frozen=True)
class FailSafeState:
    """The ``state`` of a :class:`FailSafe`: the policy's own ``state`` and, per env, why its
    present stop is braked fully ("" where the policy brakes it), how many of the stop's
    observations its check has read (it stops counting, and its filter stops moving, at
    :data:`START_SAMPLES` or when the check fails) and its speed filters
    (:class:`agents.estimation.SpeedEstimates`)."""

    inner: Any
    reasons: tuple[str, ...]
    checked: tuple[int, ...]
    estimates: SpeedEstimates


class CommandLag:
    """A policy's predictor in front of an actuator faster than its nominal one.

    Each brake command c = T_B^mx / T_max of the predictor's action (by the env's rule,
    :func:`~qcar_gym.envs.setup.actions_to_commands`) passes a first-order lag of time constant
    τ [s] at the control period h [s],

        c_f,k = c_f,k-1 + (c_k − c_f,k-1) (1 − exp(−h/τ)),   c_f = 0 at the start of a stop,

    and the action of c_f is returned (:func:`~qcar_gym.envs.setup.action_of`).
    :meth:`TrainedPolicy.for_env` sets τ = τ_n − τ_a, the policy's nominal actuator time
    constant minus the env's: first-order lags in series add their time constants (to first
    order in s), so what reaches the brake responds about as the nominal actuator would
    (on an ideal actuator: the torque the nominal one reaches at the end of each control period,
    held through the period, where the env's lag moves at every 2 ms physics step; an
    ``actuator_rate_limit`` is not modelled). A
    policy trained on a hydraulic actuator otherwise meets an ideal one with commands tuned
    for a lag: the shipped sensors policy (τ_n 10 ms) then changes its torque by 680 Nm per
    4 ms period on average (dry, 100 km/h, no noise; 182 Nm through this lag). The actuator
    channel the policy reads stays the env's (with an ideal actuator, the last command: c_f).
    Takes one env's observations or a batch; its ``state`` is a :class:`CommandLagState`.

    Args:
        predictor: the policy (or its :class:`ChannelAdapter`) for this env.
        time_constant: τ [s], > 0 (finite).
        control_period: h [s], the env's, > 0.
        mapping: the env's action mapping, one of ``ACTION_MAPPINGS``.
    """

    def __init__(
        self, predictor: Any, time_constant: float, control_period: float, mapping: str
    ) -> None:
        if not (0.0 < time_constant < math.inf and 0.0 < control_period < math.inf):
            raise ValueError(
                f"time_constant = {time_constant!r} s and control_period = {control_period!r} s "
                "must both be finite and > 0"
            )
        if mapping not in ACTION_MAPPINGS:
            raise ValueError(f"mapping = {mapping!r}; allowed: {list(ACTION_MAPPINGS)}")
        self.predictor = predictor
        self.time_constant = float(time_constant)
        self.mapping = mapping
        #: 1 − exp(−h/τ): the share of the command's change that passes in one period.
        self.gain = -math.expm1(-float(control_period) / self.time_constant)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """SB3's ``predict``: the predictor's action through the lag, and the
        :class:`CommandLagState`."""
        rows = _observation_rows(obs, state, CommandLagState)
        if state is None or len(state.command) != len(rows):
            inner, lagged = None, np.zeros(len(rows))
        else:
            inner, lagged = state.inner, state.command.copy()  # the caller's is kept
            lagged[_start_flags(episode_start, len(rows))] = 0.0
        action, inner = self.predictor.predict(obs, inner, episode_start, deterministic)
        action = np.asarray(action, dtype=np.float32)
        commands = np.empty(len(rows))
        actions_to_commands(action.reshape(len(rows)), len(rows), commands, self.mapping)
        lagged += (commands - lagged) * self.gain
        lagged_action = action_of(lagged, self.mapping).astype(np.float32)
        return lagged_action.reshape(action.shape), CommandLagState(inner, lagged)


@dataclass(frozen=True)
class CommandLagState:
    """The ``state`` of a :class:`CommandLag`: the predictor's own ``state`` and, per env, the
    lagged command c_f [-] last returned."""

    inner: Any
    command: np.ndarray


class ChannelAdapter:
    """A policy run on an env whose observation differs from its training one.

    Each training channel is read by name from the env's observation and rescaled to the
    training scale. The one channel that may be missing is the actuator's current torque limit
    (``brake_torque_limit``) of a policy trained with an actuator lag, run on an ideal actuator:
    there it equals the last brake command, which is read instead. Channels the policy was not
    trained on (the actuator's, on an env with a lag) are left out.
    """

    def __init__(self, policy: TrainedPolicy, trained: ObservationLayout, given: ObservationLayout):
        indices, factors = [], []
        for name in trained.names:
            source = name
            if not given.has(name):
                if name != ACTUATOR_CHANNEL or not given.has("brake_command"):
                    raise ValueError(
                        f"the policy {str(policy.path)!r} reads the observation channel {name!r}, "
                        f"which this env's observation {list(given.names)} does not have"
                    )
                source = "brake_command"
            indices.append(given.index(source))
            factors.append(given.scale(source) / trained.scale(name))
        self.policy = policy
        self.indices = np.array(indices)
        self.factors = np.array(factors, dtype=np.float32)
        self.low, self.high = trained.low, trained.high

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(obs, dtype=np.float32)[..., self.indices] * self.factors
        obs = np.clip(obs, self.low, self.high).astype(np.float32)
        return self.policy.predict(obs, state, episode_start, deterministic)


def _run_folder(model_file: Path) -> Path:
    """The run folder of a model file (``best/`` and ``checkpoints/`` sit inside it)."""
    parent = model_file.parent
    return parent.parent if parent.name in (BEST_DIR, CHECKPOINTS_DIR) else parent


def resolve_model_path(path: str | Path | None, *, final_first: bool = False) -> tuple[Path, Path]:
    """(model zip, run folder) for a run folder, its ``best/`` folder or a model file.

    A folder gives its ``best/model.zip`` (best on the validation scenarios) if there is one,
    else its final ``model.zip``; ``final_first`` swaps the two (resuming continues the final
    model). ``None`` is the shipped full-observation policy, and a name of :data:`PRETRAINED`
    (a ``str``, ``"full"`` or ``"sensors"``) a shipped policy: a folder of that name is given as
    ``"./sensors"`` or a ``Path``. Raises :class:`PolicyLoadError` for a path that does not
    exist or a folder without a model.
    """
    if path is None or (isinstance(path, str) and path in PRETRAINED):
        path = PRETRAINED[path or "full"]
    path = Path(path).expanduser()
    if path.is_dir():
        candidates = (path / BEST_DIR / MODEL_FILE, path / MODEL_FILE)
        for candidate in reversed(candidates) if final_first else candidates:
            if candidate.is_file():
                return candidate, _run_folder(candidate)
        raise PolicyLoadError(f"no model.zip in the run folder {str(path)!r}")
    if path.is_file():
        return path, _run_folder(path)
    raise PolicyLoadError(f"model path {str(path)!r} does not exist")


def checkpoint_normalizer(model_file: Path) -> Path:
    """The normaliser saved with ``model_file`` by ``train.py``.

    ``vecnormalize.npz`` next to a final or best model, ``<prefix>_vecnormalize_<n>_steps.npz``
    next to a checkpoint ``<prefix>_<n>_steps.zip``. When only the old-format ``.pkl`` of that
    name exists, that file (:func:`agents.serialization.load_normalizer` refuses it unless
    trusted); when neither exists, the ``.npz`` name.
    """
    name = model_file.name
    normalizer = model_file.with_name(NORMALIZER_FILE)
    if name.endswith("_steps.zip"):  # a checkpoint: <prefix>_<n>_steps.zip
        parts = name[: -len("_steps.zip")].rsplit("_", 1)
        if len(parts) == 2 and parts[1].isdigit():
            stem = f"{parts[0]}_vecnormalize_{parts[1]}_steps"
            normalizer = model_file.with_name(stem + NORMALIZER_SUFFIX)
    legacy = normalizer.with_suffix(LEGACY_NORMALIZER_SUFFIX)
    return legacy if legacy.is_file() and not normalizer.is_file() else normalizer


class SpacesOnlyEnv(gym.Env):
    """An env that only has spaces: what a normaliser of single observations wraps.

    Resetting or stepping it raises ``RuntimeError``.
    """

    def __init__(self, observation_space: gym.Space, action_space: gym.Space):
        self.metadata = {"render_modes": []}
        self.observation_space = observation_space
        self.action_space = action_space

    def reset(self, *, seed=None, options=None):
        raise RuntimeError("SpacesOnlyEnv holds spaces only: it cannot be reset")

    def step(self, action):
        raise RuntimeError("SpacesOnlyEnv holds spaces only: it cannot be stepped")


def read_run_config(model_file: Path, folder: Path) -> dict[str, Any]:
    """The ``config.json`` of the run of ``model_file``; :class:`PolicyLoadError` without one."""
    config_file = folder / CONFIG_FILE
    if not config_file.is_file():
        raise PolicyLoadError(
            f"run config {str(config_file)!r} is missing: {str(model_file)!r} needs the "
            "config.json of its run (algorithm, env arguments, normalisation) to be loaded"
        )
    try:
        config = json.loads(config_file.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise PolicyLoadError(f"run config {str(config_file)!r} is corrupt: {error}") from None
    if not isinstance(config, dict):
        raise PolicyLoadError(f"run config {str(config_file)!r} is corrupt: not a JSON object")
    return config


@dataclass(frozen=True)
class RunSettings:
    """What a run's ``config.json`` says about its model, validated (:meth:`from_config`)."""

    algo: str  # a key of agents.training.ALGORITHMS
    algorithm: type[BaseAlgorithm]
    env_kwargs: dict[str, Any]  # QuarterCarBrake-v0 arguments of training
    observation_space: gym.Space  # of an env made with env_kwargs
    action_space: gym.Space
    arguments: dict[str, Any]  # the algorithm's constructor arguments (model_arguments)
    normalized: bool  # whether training wrapped the env in a VecNormalize
    frame_stack: int = 1  # observations stacked for the model (the Zoo's frame_stack)
    speed_estimate: bool = False  # the speed estimates appended (agents.estimation)
    actuator_input: bool = False  # the actuator time constant appended (agents.actuator_input)

    @classmethod
    def from_config(cls, config: dict[str, Any], config_file: Path) -> RunSettings:
        """:class:`PolicyLoadError` naming ``config_file`` for an unknown algo or bad entry."""
        from agents import actuator_input
        from agents.estimation import wants_estimates, widened_space
        from agents.experiment.randomization import Randomization
        from agents.training import (
            ALGORITHMS,
            frame_stack,
            model_arguments,
            normalize_arguments,
        )

        algo = config.get("algo", "ppo")
        if algo not in ALGORITHMS:
            raise PolicyLoadError(
                f"{config_file}: unknown algo {algo!r}; known: {list(ALGORITHMS)}"
            )
        env_kwargs = dict(config.get("env_kwargs") or {})
        hyperparams = dict(config.get("hyperparams") or {})
        try:
            setup = EnvSetup.from_kwargs(**env_kwargs)
            arguments = model_arguments(algo, hyperparams)
            normalized = normalize_arguments(hyperparams) is not None
            estimates = wants_estimates(hyperparams)
            actuator = actuator_input.wants_actuator_input(hyperparams)
            Randomization.from_entry(hyperparams.get("randomize"))  # the noise the policy knows
        except (TypeError, ValueError, KeyError) as error:
            raise PolicyLoadError(f"run config {str(config_file)!r} is invalid: {error}") from None
        frames = frame_stack(hyperparams)
        space = setup.observation_space()
        if estimates:
            space = widened_space(space)
        if actuator:
            space = actuator_input.widened_space(space)
        return cls(
            algo,
            ALGORITHMS[algo],
            env_kwargs,
            space,
            setup.action_space(),
            arguments,
            normalized,
            frames,
            estimates,
            actuator,
        )


def load_policy(path: str | Path | None = None, *, trust: bool = False) -> TrainedPolicy:
    """Load a run folder or model file of ``train.py``, or a shipped policy by name.

    ``load_policy()`` (or ``"full"``) is the shipped full-observation policy (a nominal 2 ms
    actuator lag, so its observation has the actuator's torque limit too),
    ``load_policy("sensors")`` the shipped policy for the production sensors (wheel speed and
    accelerometer); both were trained with sensor noise and actuator lag, and their
    ``env_kwargs`` say how. ``policy.for_env(env)`` runs one on an env (also one with other
    channels) behind its fail-safe (:class:`FailSafe`).

    A run folder gives its ``best/model.zip`` (best on the validation scenarios) if there is
    one, else its final ``model.zip``. The run's ``config.json`` (next to the model or in its
    run folder) gives the algorithm, the env arguments and whether a normaliser belongs to it.
    Nothing from the files is executed: ``trust=True`` allows old-format files (a pickled
    normaliser, model entries that cannot be rebuilt from data) and so **executes code from
    them**; use it only for files whose origin you trust.

    Raises :class:`PolicyLoadError` (a ``ValueError``) for a missing model or ``config.json``,
    a truncated or corrupt model, a model whose algorithm or observation space is not the one
    of its ``config.json``, a missing normaliser of a model trained with one, and (without
    ``trust``) a file that would run code when loaded.
    """
    from agents.training import stacked_space

    model_file, folder = resolve_model_path(path)
    # a best/ model carries the config it was trained with (best/config.json), which may differ
    # from the run's after a resume with other env arguments
    folder = model_file.parent if (model_file.parent / CONFIG_FILE).is_file() else folder
    config = read_run_config(model_file, folder)
    settings = RunSettings.from_config(config, folder / CONFIG_FILE)
    try:
        model = load_model(
            settings.algorithm,
            model_file,
            trust=trust,
            observation_space=stacked_space(settings.observation_space, settings.frame_stack),
            action_space=settings.action_space,
            arguments=settings.arguments,
        )
    except ModelMismatchError as error:
        raise PolicyLoadError(
            f"{error}: its run config {str(folder / CONFIG_FILE)!r} says algo "
            f"{settings.algo!r} with env_kwargs {settings.env_kwargs}"
        ) from None
    except ValueError as error:
        raise PolicyLoadError(str(error)) from None
    normalizer = _normalizer_for(model_file, settings, trust)
    return TrainedPolicy(
        model,
        normalizer,
        settings.env_kwargs,
        model_file,
        config,
        settings.frame_stack,
        settings.speed_estimate,
        settings.actuator_input,
    )


def _normalizer_for(model_file: Path, settings: RunSettings, trust: bool):
    """The VecNormalize saved next to ``model_file``; None for a run without normalisation."""
    file = checkpoint_normalizer(model_file)
    if not file.is_file():
        if settings.normalized:
            raise PolicyLoadError(
                f"normaliser {str(file)!r} is missing: {str(model_file)!r} was trained with "
                "normalisation (its config.json hyperparams 'normalize'), and it is not usable "
                "without its normaliser"
            )
        return None
    spaces = (settings.observation_space, settings.action_space)
    venv = DummyVecEnv([lambda: SpacesOnlyEnv(*spaces)])
    try:
        return load_normalizer(file, venv, trust=trust)
    except ValueError as error:
        raise PolicyLoadError(str(error)) from None
