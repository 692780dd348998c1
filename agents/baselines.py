"""Hand-written brake controllers for ``QuarterCarBrake-v0``: the yardsticks of a learned ABS.

Three controllers bracket what a learned policy achieves on the braking env
(:class:`~qcar_gym.envs.quarter_car_brake.QuarterCarBrakeEnv`):

=================================  ==============================================================
controller                         what it is
=================================  ==============================================================
:class:`LockedWheel`               full brake all the time (the design card's baseline): the
                                   wheel locks and the car stops in about v0²/(2 μ_slide g).
:class:`RuleBasedABS`              a production-style ABS: the Bosch build / hold / release
                                   cycle (wheel-deceleration and slip thresholds), a Kalman
                                   reference speed and a fail-safe to full braking, from the
                                   wheel-speed sensor and accelerometer channels only.
:class:`OracleSlipController`      a PI controller on the *true* slip λ towards the simulator's
                                   λ* (the friction peak), read from ``env.snapshot()``: the
                                   practical upper bound, close to d_ideal = v0²/(2 μ_peak g).
=================================  ==============================================================

Each is built from the env it drives (``LockedWheel(env)``) and follows the Stable-Baselines3
calling convention ``predict(obs, state=None, episode_start=None, deterministic=True) ->
(action, state)``, so evaluation code treats it like a trained model. The action is the env's
``Box(-1, 1, (1,))`` brake command: a ↦ T_B^mx = (a + 1)/2 · T_max.

Controllers with internal state (the ABS phase machine, the PI integrator) keep it in the object:
**one instance drives one env**, and ``predict`` must be called exactly once per env step. They
reset when ``episode_start`` is true (a bool or an array, as SB3's ``evaluate_policy`` passes it),
when :meth:`~BaseController.reset` is called, and on their own when the env was reset (its clock,
the time since brake onset in ``env.snapshot()``, went back). The returned ``state`` is always
None. Controllers read the observation through the env's ``observation_layout`` (channel by
name) and, the oracle only, the env's read-only ``snapshot()``; never the kernel's packed rows.

:func:`run_episode` (:func:`qcar_gym.evaluation.run_episode`, re-exported here) runs one
episode and returns the final info, the return and the per-step traces.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from qcar_gym.envs.setup import action_of
from qcar_gym.evaluation.episode import run_episode
from qcar_gym.model.parameters import GRAVITY

__all__ = ["LockedWheel", "OracleSlipController", "RuleBasedABS", "run_episode"]

#: Action of a fully applied brake (T_B^mx = T_max).
FULL_BRAKE = 1.0
#: Speed floor of the slip estimates, so that λ stays finite near standstill [m/s].
SLIP_SPEED_FLOOR = 0.1


def _unwrap(env: Any) -> Any:
    """The raw braking env under gymnasium wrappers (or a one-env SB3 ``DummyVecEnv``)."""
    envs = getattr(env, "envs", None)
    if envs is not None:  # an SB3 DummyVecEnv: a controller drives exactly one env
        if len(envs) != 1:
            raise ValueError(
                f"a controller drives one env; got a vectorized env with {len(envs)} envs"
            )
        env = envs[0]
    base = getattr(env, "unwrapped", env)
    for name in ("snapshot", "observation_layout", "control_period", "torque_max"):
        if not hasattr(base, name):
            raise ValueError(
                f"{env!r} is not a QuarterCarBrake env (its unwrapped env has no {name!r})"
            )
    return base


def _is_true(flag: Any) -> bool:
    """``episode_start`` as one bool: None is False, an array is true if any entry is."""
    if flag is None:
        return False
    if isinstance(flag, (bool, np.bool_)):
        return bool(flag)
    return bool(np.any(np.asarray(flag)))


def _command_to_action(command: float, mapping: str = "linear") -> np.ndarray:
    """Brake command ∈ [0, 1] of T_max → action ∈ [-1, 1] under the env's action mapping,
    shape (1,) float32."""
    return np.array([action_of(command, mapping)], dtype=np.float32)


class BaseController:
    """Common part: the env it drives, its constants, the SB3 ``predict`` and episode resets.

    Args:
        env: a ``QuarterCarBrake-v0`` env (wrapped or not, or a one-env ``DummyVecEnv``).
    """

    #: Whether ``predict`` keeps state between calls (then it takes one observation at a time).
    stateful = False

    def __init__(self, env: gym.Env) -> None:
        self.env = env
        self._base = _unwrap(env)
        #: The observation's channels and scales.
        self.layout = self._base.observation_layout
        #: Control period [s], a whole multiple of the physics step.
        self.control_period = float(self._base.control_period)
        #: T_max, the torque of action +1 [Nm].
        self.torque_max = float(self._base.torque_max)
        #: How the env maps an action to the brake command ("linear" or "log").
        self.action_mapping = str(self._base.setup.action_mapping)
        self.observation_mode: str = self.layout.mode
        self.observation_size = self.layout.size
        self._last_time: float | None = None

    # -- SB3 calling convention ---------------------------------------------------------------
    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """The action for ``observation``: shape (1,) for one, (n, 1) for a batch of n.

        Args:
            observation: one observation (obs_dim,) or, for stateless controllers, a batch
                (n, obs_dim); a stateful controller accepts a batch of one.
            state: ignored (SB3 recurrent state); None is returned.
            episode_start: true (bool or array) on the first step of an episode: resets the
                controller's internal state.
            deterministic: ignored; every controller here is deterministic.

        Returns:
            ``(action, None)``, action float32 in [-1, 1].
        """
        del state, deterministic
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim not in (1, 2) or obs.shape[-1] != self.observation_size:
            raise ValueError(
                f"observation of shape {obs.shape}; expected ({self.observation_size},) or "
                f"(n, {self.observation_size}) for this env ({self.observation_mode!r})"
            )
        batch = obs.ndim == 2
        if batch and self.stateful and obs.shape[0] != 1:
            raise ValueError(
                f"{type(self).__name__} keeps state for one env; got a batch of {obs.shape[0]}"
            )
        time = self._base.snapshot().time
        if _is_true(episode_start) or self._last_time is None or time < self._last_time:
            self.reset()
        self._last_time = time
        if batch:
            actions = np.stack([self._act(row) for row in obs])
            return actions.astype(np.float32), None
        return self._act(obs), None

    def reset(self) -> None:
        """Forget the internal state (a new episode starts)."""
        self._last_time = None

    def _act(self, obs: np.ndarray) -> np.ndarray:
        """The action (1,) float32 for one observation (float64)."""
        raise NotImplementedError


class LockedWheel(BaseController):
    """Full brake all the time, a = +1 (T_B^mx = T_max): the design card's baseline.

    T_max = 2000 Nm locks the wheel on every surface within a few tenths of a second; the car
    then slides to a stop in about v0²/(2 μ_slide g) (docs/model.md §8). Stateless; takes batches.
    """

    def _act(self, obs: np.ndarray) -> np.ndarray:
        return np.array([FULL_BRAKE], dtype=np.float32)


# --- rule-based ABS ----------------------------------------------------------------------------
#: Phases of :class:`RuleBasedABS`: brake-torque build, hold and release, and the fail-safe's full
#: brake (for the rest of the stop).
PHASE_BUILD, PHASE_HOLD, PHASE_RELEASE, PHASE_FULL_BRAKE = 0, 1, 2, 3

# The RuleBasedABS docstring documents every constant below (a test keeps its table in sync).
# Cycle.
FIRST_BUILD_GAIN = 1600000.0
FIRST_BUILD_RATE_MAX = 200000.0
FIRST_DECEL_THRESHOLD = 88.0
WHEEL_DECEL_THRESHOLD = 49.0
WHEEL_ACCEL_THRESHOLD = 0.33
SLIP_THRESHOLD_GAIN = 0.09
SLIP_THRESHOLD_MIN = 0.004
SLIP_THRESHOLD_MAX = 0.15
FIRST_SLIP_THRESHOLD = 0.3
SLIP_RECOVERED_FRACTION = 0.72
FAST_BUILD_TIME = 0.02
REBUILD_FRACTION = 0.75
BUILD_TIME = 0.19
BUILD_DEFICIT_GAIN = 44.0
BUILD_RATE_MIN = 1000.0
RELEASE_TIME = 0.012
LAG_PREDICTION = 1.0
# Estimator.
REFERENCE_DECEL_MAX = 2.5
DECEL_NOISE = 0.1
DECEL_DECAY_TIME = 0.18
DECEL_NOW_TIME = 0.02
NOISE_SIGMAS = 1.6
RELATIVE_ACCEL_NOISE = 0.95
WHEEL_ACCEL_OVERRANGE = 300.0
SPIN_UP_ACCEL = 3.9
RESYNC_TIME = 0.04
RESYNC_TORQUE = 0.5
RESYNC_SLIP = 0.005
CONSISTENCY_SLIP = 0.7
CONSISTENCY_MAX_SLIP = 0.3
CONSISTENCY_DECEL = 0.55
CONSISTENCY_TIME = 0.02
SETTLED_TIME = 0.1
# Low speed and fail-safe.
START_SPEED = 3.0
START_RESOLUTION = 0.1
PLAUSIBLE_SPEED_ERROR = 0.05
PLAUSIBLE_SPEED_ERROR_MIN = 0.5
MAX_RESYNCS = 4.0
RESYNC_WINDOW = 2.0
MAX_RELEASE_TIME = 0.15

#: The fail-safe reason of a stop that starts too slowly for the ABS to pay (not a fault).
LOW_SPEED_REASON = "low speed at the start"
#: Fail-safe reason of a stop whose slip the wheel-speed noise hides (σ_v > r_s v̂).
NOISE_REASON = "wheel-speed noise too large for this speed"


def start_fail_safe_reason(reference_speed: float, speed_noise: float) -> str:
    """Why a stop should be braked fully from its start ("" if it should not): it starts below
    START_SPEED [m/s] (too short for a cycle to pay), or the per-sample wheel-speed noise σ_v
    (``speed_noise`` [m/s]) exceeds START_RESOLUTION × the speed estimate ``reference_speed``
    [m/s] (the slip cannot be resolved at this speed: :func:`resolution_fail_safe_reason`).
    The start check of :class:`RuleBasedABS` and, at a stop's first observation, of a trained
    policy's fail-safe (:class:`agents.policy.FailSafe`, which repeats the resolution check on
    the next ones)."""
    if reference_speed < START_SPEED:
        return LOW_SPEED_REASON
    return resolution_fail_safe_reason(reference_speed, speed_noise)


def resolution_fail_safe_reason(reference_speed: float, speed_noise: float) -> str:
    """:data:`NOISE_REASON` if the per-sample wheel-speed noise σ_v (``speed_noise`` [m/s])
    exceeds START_RESOLUTION × the speed estimate ``reference_speed`` [m/s], else ""."""
    if speed_noise > START_RESOLUTION * reference_speed:
        return NOISE_REASON
    return ""


def _smoothing(step: float, time_constant: float) -> float:
    """Gain 1 − exp(−h/τ) of a discrete first-order low pass; 1 (no filter) for τ = 0 [-]."""
    return 1.0 if time_constant <= 0.0 else 1.0 - math.exp(-step / time_constant)


def _matched_time(step: float, noise: float, target: float) -> float:
    """τ of the first-order low pass that brings white noise of std ``noise`` per sample down to
    ``target`` (τ = h σ²/(2 σ_t²) for τ ≫ h); 0 when the noise is below the target [s]."""
    return 0.0 if noise <= target else step * noise**2 / (2.0 * target**2)


class SpeedObserver:
    """Kalman filter on the vehicle speed v and the wheel speed v_W = r_ref Ω of one stop [m/s].

    Predicted every control period h_c with the measured accelerometer a_x (v += a_x h_c) and
    wheel acceleration a_W (v_W += a_W h_c), corrected by the measured wheel speed. Both start at
    the first wheel-speed sample with one covariance (the wheel rolls freely at the start, v =
    v_W), so each later wheel-speed sample also refines v until an over-range sample of a_W
    decorrelates them; :meth:`resync` correlates them again. Noise-free sensors (σ = 0) give
    v_W = the measurement and v = its start plus ∫a_x.

    Args:
        step: h_c [s]. speed_noise, wheel_accel_noise, accel_noise: sensor noise std [m/s],
            [m/s²], [m/s²]. wheel_accel_limit, accel_limit: the magnitudes above which a sample
            may be clipped by the observation bounds (bound − NOISE_SIGMAS σ) [m/s²].
    """

    def __init__(
        self,
        step: float,
        speed_noise: float,
        wheel_accel_noise: float,
        accel_noise: float,
        wheel_accel_limit: float,
        accel_limit: float,
    ) -> None:
        self.step = step
        self.speed_variance = speed_noise**2  # r [m²/s²]
        self.wheel_process = (wheel_accel_noise * step) ** 2  # [m²/s²] per period
        self.vehicle_process = (accel_noise * step) ** 2
        self.wheel_accel_limit = wheel_accel_limit
        self.accel_limit = accel_limit
        self.vehicle = self.wheel = self.integrated = math.nan  # v, v_W, v_0 + ∫a_x [m/s]
        self.p_vv = self.p_vw = self.p_ww = 0.0  # covariance [m²/s²]
        self.hidden = 0.0  # speed change the accelerometer's range may have hidden [m/s]

    @classmethod
    def for_layout(cls, layout: Any, step: float, sensor_noise: float) -> SpeedObserver:
        """The observer of an observation ``layout`` (an :class:`~qcar_gym.envs.spec.
        ObservationLayout` with the wheel speed and both accelerations) whose channels carry
        noise of std ``sensor_noise`` × their scale, read every ``step`` [s]."""

        def noise(name: str) -> float:
            return sensor_noise * layout.scale(name)

        def limit(name: str) -> float:
            high = float(layout.high[layout.index(name)])
            return high * layout.scale(name) - NOISE_SIGMAS * noise(name)

        return cls(
            step,
            noise("wheel_speed"),
            noise("wheel_acceleration"),
            noise("longitudinal_acceleration"),
            limit("wheel_acceleration"),
            limit("longitudinal_acceleration"),
        )

    def update(self, wheel: float, wheel_accel: float, accel: float) -> None:
        """One period: wheel speed [m/s], wheel and body acceleration [m/s²] as measured."""
        if math.isnan(self.wheel):
            self.vehicle = self.wheel = self.integrated = wheel
            self.p_vv = self.p_vw = self.p_ww = self.speed_variance
            return
        self._predict(wheel_accel, accel)
        self._correct(wheel)
        # the braked wheel is not faster than the car
        self.vehicle = max(self.vehicle, self.wheel - NOISE_SIGMAS * math.sqrt(self.p_ww))

    def _predict(self, wheel_accel: float, accel: float) -> None:
        h = self.step
        decel_max = REFERENCE_DECEL_MAX * GRAVITY
        self.integrated += accel * h
        self.p_vv += self.vehicle_process
        if accel <= -self.accel_limit:  # over range: assume the most the car can sustain
            hidden = (decel_max + accel) * h
            self.hidden += hidden
            self.p_vv += hidden**2
            self.vehicle -= decel_max * h
        else:
            self.vehicle += max(accel, -decel_max) * h
        self.p_ww += self.wheel_process
        if abs(wheel_accel) >= self.wheel_accel_limit:
            self.p_ww += (WHEEL_ACCEL_OVERRANGE * h) ** 2
        self.wheel += wheel_accel * h

    def _correct(self, wheel: float) -> None:
        if self.speed_variance == 0.0:
            self.wheel = wheel
            self.p_ww = self.p_vw = 0.0
            return
        innovation = self.p_ww + self.speed_variance
        gain_v, gain_w = self.p_vw / innovation, self.p_ww / innovation
        error = wheel - self.wheel
        self.vehicle += gain_v * error
        self.wheel += gain_w * error
        self.p_vv -= gain_v * self.p_vw
        self.p_vw *= 1.0 - gain_w
        self.p_ww *= 1.0 - gain_w

    def resync(self) -> None:
        """The wheel rolls (nearly) freely: v ← min(v, v_W (1 + λ_r)), v and v_W correlated."""
        self.vehicle = min(self.vehicle, self.wheel * (1.0 + RESYNC_SLIP))
        self.p_vv = self.p_ww + (RESYNC_SLIP * self.wheel) ** 2
        self.p_vw = self.p_ww

    def slip(self) -> tuple[float, float]:
        """λ̂ = (v − v_W)/v ≥ 0 and its std σ_λ = std(v − v_W)/v [-]."""
        speed = max(self.vehicle, SLIP_SPEED_FLOOR)
        spread = math.sqrt(max(self.p_vv + self.p_ww - 2.0 * self.p_vw, 0.0))
        return max(self.vehicle - self.wheel, 0.0) / speed, spread / speed

    def disagreement(self) -> float:
        """|v − (v_0 + ∫a_x)| beyond what the accelerometer's range may have hidden [m/s]."""
        return abs(self.vehicle - self.integrated) - self.hidden


class RuleBasedABS(BaseController):
    """A production-style ABS: the Bosch build / hold / release cycle on the sensors only.

    **Signals.** The wheel-speed sensor's v_W = r_ref Ω [m/s] and a_W = r_ref Ω̇ [m/s²] and the
    accelerometer's body acceleration a_x [m/s²] (negative when braking), read by channel name
    through the env's ``observation_layout`` (present in both the ``"sensors"`` and the
    ``"full"`` observation; the full one's vehicle speed and slip are never read), plus the
    hydraulic actuator's current T_B^mx when the env appends it. From the env it takes the
    control period h_c, T_max, ``sensor_noise`` and ``actuator_time_constant`` τ_a at
    construction, and its clock only to notice a reset; never the true speed or slip.

    **Cycle** (after the Bosch ABS control cycle: R. Bosch GmbH, *Automotive Handbook*, and M.
    Burckhardt, *Fahrwerktechnik: Radschlupf-Regelsysteme*, Vogel 1993, as summarised in the
    Bosch "typical control cycles" material, https://www.scribd.com/presentation/531253351 , and
    implemented in production, e.g. the Subaru ABS control-cycle description,
    https://alloemmanuals.com/manual/Subaru/2014/Outback%202.5i%2C%20Standard%20Trans/Repair%20and%20Diagnosis%20(Single%20Page)/Brakes/Traction%20Control/Abs%20-%20Mechanism%20%26%20Function/Anti-lock%20Brake%20System%20(ABS)/Abs%20Control%20Cycle%20Curves
    ; a hybrid-systems account of this five-phase family is W. Pasillas-Lépine, Vehicle System
    Dynamics 44(2), 2006, and M. Gerard et al., AAC 2010, hal-00525927). Bosch: the pressure is
    held when the wheel deceleration passes −a; reduced once the wheel speed falls below the
    slip switching threshold λ1 (against the reference speed) and as long as the deceleration is
    beyond −a; held while the wheel re-accelerates past +a; raised while it re-accelerates past
    +A; then, back in the stable part of the friction curve, raised in small steps, 5-10 times
    slower than the first application, until −a is passed again, when it is reduced at once
    without waiting for λ1. Here the valves are a torque command T (T_B^mx [Nm]) and:

    =======  =====================================================  ========================
    phase    brake torque per period                                leaves to
    =======  =====================================================  ========================
    build    first cycle: T += min(G_0/v̂, R_0,max) h_c (a fast,      release when λ̂_p − κσ_λ
             speed-scheduled first application); later: fast to   > λ_th (λ1), or a_rel <
             q_b T_trip at T_trip/t_f, then the slow "stepped"      −A_1 (−a; −A_0 in the
             rise T += (T_trip/t_b)(1 + k_d (1 − λ̂/λ_th)⁺) h_c      first cycle; not in the
             (at least R_min)                                       fast part)
    release  T ← T exp(−h_c/τ_r) (pressure reduction)               hold when â_rel > +A_2
                                                                    (+a) or λ̂_p + κσ_λ <
                                                                    q_r λ_th
    hold     T constant (pressure maintenance)                      release when λ̂_p − κσ_λ
                                                                    > λ_th and â_rel < 0 or
                                                                    the wheel is locking
                                                                    (λ̂ > λ_c,max, a_W < A_s);
                                                                    build when λ̂_p ≤ λ_th
    =======  =====================================================  ========================

    with T_trip the applied torque at the last release trigger, a_rel = a_W − a_x the wheel's
    acceleration relative to the car (the rate of −(v − v_W), zero while the slip holds; raw for
    the large −A thresholds, low-passed â_rel for the small ones), λ_th = clip(k_λ μ̂, λ_min,
    λ_max) (λ_0 in the first cycle) with μ̂ = d̂/g, d̂ the peak-tracking filtered deceleration
    (fast attack, decay with DECEL_DECAY_TIME only while building, so that the ABS's own release
    cannot talk the threshold down; on this tire λ* ≈ 0.078 μ_peak on every surface and
    k_λ μ(λ) > λ on the rising branch, so λ_th sits just past the friction peak), and λ̂_p = λ̂
    − c_p τ_a â_rel/v̂ the slip predicted one actuator lag ahead. Differences to Bosch: a_rel
    instead of the wheel's own deceleration (an accelerometer is there); the +A fast rise is the
    fast re-build to q_b T_trip; the slow rise speeds up with the slip deficit; with an actuator
    lag the command leads the desired torque, c = T + τ_a Ṫ (clipped to [0, T_max]).

    **Estimator** (:class:`SpeedObserver`). The reference (vehicle) speed v̂ is a Kalman filter
    on (v, v_W) predicted with a_x and a_W and corrected by v_W; both start from the free-rolling
    wheel, correlated, so v̂ is as good as the wheel-speed average until an over-range a_W sample
    (the channel clips at ±100 m/s²) decorrelates them; an over-range a_x (the channel clips at
    ±2 g) is taken as d_max, the most a car can sustain on the env's grippiest surface (μ_peak
    1.84 g at μ_n 1.5, raised by the brake's load transfer), with its uncertainty added to the
    filter; the short transients beyond it (to 3.4 g) let v̂ err high, which the
    re-synchronisations below correct. Measured decelerations beyond d_max are clipped to it.
    v̂ ≥ v̂_W − κ σ_W (the braked wheel is not faster than the car). v̂ is
    re-synchronised to the wheel, v̂ ← min(v̂, v̂_W (1 + λ_r)), when (a) the wheel has spun up:
    in hold, at an applied torque below q_s T_trip, after a re-acceleration past A_s and now
    stable (|â_rel| < A_2, or κ times the filtered noise), for t_s, while λ̂ > λ_th or σ_λ > λ_r;
    or (b) the slip and the friction disagree: λ̂ between c_s λ_th and λ_c,max, the wheel
    stable and the filtered deceleration below c_d d̂ for t_c (on the stable branch the tire
    cannot use that much slip for so little friction); or (c) in hold the wheel has been stable
    with λ_th < λ̂ < λ_c,max for t_h (a leaky count, down twice as fast as up: a held torque
    with a stable wheel is on the stable branch, below λ*). λ̂ = (v̂ − v̂_W)/v̂ and its std σ_λ come
    from the filter (σ_λ = 0 without noise).

    **Noise** (``sensor_noise`` σ_obs, read at construction; per sample σ_v = σ_obs v_scale,
    σ_aW = 100 σ_obs, σ_ax = 19.62 σ_obs): the Kalman filter weighs the channels by them; â_rel
    is low-passed with τ = h_c σ_rel²/(2 A_n²), σ_rel = hypot(σ_aW, σ_ax), so that its noise is
    A_n; d̂ with τ matched to DECEL_NOISE the same way; slip decisions keep κ σ_λ margins.

    **Fail-safe.** Plain full braking (a = +1) for the rest of the stop, with the reason in
    :attr:`fail_safe`, when (1) the stop starts below START_SPEED (too short for a cycle to
    pay), or with σ_v > r_s v̂ (the slip cannot be resolved at this speed with this noise);
    (2) v̂ and the pure integral v̂_0 + ∫a_x disagree by more than max(e_v |v̂_0 + ∫a_x|,
    e_min) + 2κσ_v beyond what an over-range a_x may have hidden (a sensor or the estimator is
    wrong); (3) it needed more than N_s re-synchronisations within about RESYNC_WINDOW (a leaky
    count), or it has released the brake (below q_s T_trip) for t_r,max without the wheel
    re-accelerating past A_s (a released wheel spins up at more than 10 m/s² even at μ_n 0.05):
    the cycle finds no stable state. From then on it does as the locked wheel does. Otherwise
    it cycles down to the env's stop speed (stopping the control near standstill, as
    production ABS do, gained nothing here and locked the wheel at the end).

    Constants (module level). Those marked * were tuned (two rounds of a random local search,
    120 candidates, on the mean of d/d_ideal plus a penalty on d/d_locked > 0.99, rounded to
    two digits) on the TUNING stops only: μ_n 0.1, 0.3, 0.65, 1.0, 1.3 × 20, 40, 100, 160 km/h
    × flat and ISO A roads (seed 0) × noise 0, 0.01 × lag 0, 20 ms, envs built for v0 up to
    200 km/h; never on the evaluation grid (``qcar_gym.evaluation``). The others are set from
    the model (λ_max, d_max, the over-range, the fail-safe bounds) or by the design: c_p = 1
    predicts exactly one actuator lag ahead (the search lowered it to 0.33 at 20 ms, which
    failed at 30 ms); re-synchronisation (c), the release time-out, the release of a locking
    wheel in hold and d_max = 2.5 g (was 4 g) came after the search, each kept only where the
    TUNING cost did not get worse. ``benchmarks/bench_rule_based_abs.py`` checks the result on
    a wider grid.

    ================================  ==========  ============================================
    constant                          value       meaning
    ================================  ==========  ============================================
    FIRST_BUILD_GAIN                  1600000     * G_0: first build rate × v̂ [Nm m/s²]
    FIRST_BUILD_RATE_MAX              200000      R_0,max: its cap [Nm/s]
    FIRST_DECEL_THRESHOLD             88          * A_0: −a of the first cycle [m/s²]
    WHEEL_DECEL_THRESHOLD             49          * A_1: −a, slip running away [m/s²]
    WHEEL_ACCEL_THRESHOLD             0.33        * A_2: +a, wheel re-accelerating [m/s²]
    SLIP_THRESHOLD_GAIN               0.09        * k_λ: λ_th per unit μ̂
    SLIP_THRESHOLD_MIN                0.004       λ_min
    SLIP_THRESHOLD_MAX                0.15        λ_max (λ* = 0.137 at μ_n 1.5)
    FIRST_SLIP_THRESHOLD              0.3         * λ_0: λ_th of the first cycle
    SLIP_RECOVERED_FRACTION           0.72        * q_r: release over by slip
    FAST_BUILD_TIME                   0.02        * t_f: fast re-build [s]
    REBUILD_FRACTION                  0.75        * q_b: end of the fast re-build
    BUILD_TIME                        0.19        * t_b: slow re-build [s]
    BUILD_DEFICIT_GAIN                44          * k_d: slow re-build per slip deficit
    BUILD_RATE_MIN                    1000        R_min [Nm/s]
    RELEASE_TIME                      0.012       * τ_r: release time constant [s]
    LAG_PREDICTION                    1           c_p: slip prediction per actuator lag
    REFERENCE_DECEL_MAX               2.5         d_max: deceleration bound of v̂ [g]
    DECEL_NOISE                       0.1         noise target of d̂ [m/s²]
    DECEL_DECAY_TIME                  0.18        * decay of d̂ while building [s]
    DECEL_NOW_TIME                    0.02        low pass of the present deceleration [s]
    NOISE_SIGMAS                      1.6         * κ: margins in noise std
    RELATIVE_ACCEL_NOISE              0.95        * A_n: noise target of â_rel [m/s²]
    WHEEL_ACCEL_OVERRANGE             300         a_W uncertainty when over range [m/s²]
    SPIN_UP_ACCEL                     3.9         * A_s: re-acceleration of a spin-up [m/s²]
    RESYNC_TIME                       0.04        * t_s: stable spun-up wheel [s]
    RESYNC_TORQUE                     0.5         q_s: released torque / T_trip
    RESYNC_SLIP                       0.005       λ_r: slip left at a re-synchronisation
    CONSISTENCY_SLIP                  0.7         c_s: slip / λ_th of a mismatch
    CONSISTENCY_MAX_SLIP              0.3         λ_c,max: above it the wheel is locking
    CONSISTENCY_DECEL                 0.55        * c_d: deceleration / d̂ of a mismatch
    CONSISTENCY_TIME                  0.02        * t_c: mismatch duration [s]
    SETTLED_TIME                      0.1         t_h: stable wheel at a held torque [s]
    START_SPEED                       3           no ABS below it at the start [m/s]
    START_RESOLUTION                  0.1         * r_s: largest σ_v / v̂ to start cycling
    PLAUSIBLE_SPEED_ERROR             0.05        e_v: allowed relative disagreement
    PLAUSIBLE_SPEED_ERROR_MIN         0.5         e_min: allowed disagreement [m/s]
    MAX_RESYNCS                       4           N_s: re-synchronisations in the window
    RESYNC_WINDOW                     2           time constant of that count [s]
    MAX_RELEASE_TIME                  0.15        t_r,max: release without a spin-up [s]
    ================================  ==========  ============================================

    Args:
        env: the braking env (``observation="sensors"`` or ``"full"``).

    Attributes:
        phase: the current phase (``PHASE_*``). torque: the desired T_B^mx [Nm].
        fail_safe: why it brakes fully for the rest of the stop ("" while it cycles).
    """

    stateful = True

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        layout = self.layout
        noise = float(self._base.sensor_noise)
        #: The env's sensor noise, a share of each channel's scale [-].
        self.noise = noise
        h = self.control_period
        #: τ_a of the env's hydraulic actuator [s].
        self.actuator_time = float(self._base.actuator_time_constant)
        self._channels = {
            name: (layout.index(name), layout.scale(name))
            for name in ("wheel_speed", "wheel_acceleration", "longitudinal_acceleration")
        }
        applied = "brake_torque_limit"  # the actuator's T_B^mx, appended when it is on
        self._i_applied = layout.index(applied) if layout.has(applied) else None
        # per-sample noise std of the channels [m/s], [m/s²], [m/s²]
        self.speed_noise = noise * layout.scale("wheel_speed")
        self.wheel_accel_noise = noise * layout.scale("wheel_acceleration")
        self.accel_noise = noise * layout.scale("longitudinal_acceleration")
        relative_noise = math.hypot(self.wheel_accel_noise, self.accel_noise)
        self.relative_gain = _smoothing(h, _matched_time(h, relative_noise, RELATIVE_ACCEL_NOISE))
        self.stable_band = max(  # |â_rel| of a stable wheel [m/s²]
            WHEEL_ACCEL_THRESHOLD, NOISE_SIGMAS * min(relative_noise, RELATIVE_ACCEL_NOISE)
        )
        decel_time = _matched_time(h, self.accel_noise, DECEL_NOISE)
        self.peak_gain = _smoothing(h, decel_time)
        self.decay_gain = _smoothing(h, DECEL_DECAY_TIME)
        self.decel_gain = _smoothing(h, max(DECEL_NOW_TIME, decel_time))
        self.actuator_gain = _smoothing(h, self.actuator_time)
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.observer = SpeedObserver.for_layout(self.layout, self.control_period, self.noise)
        self.phase = PHASE_BUILD
        self.first_cycle = True
        self.torque = 0.0  # desired T_B^mx [Nm]
        self.previous_torque = 0.0  # [Nm]
        self.applied_torque = 0.0  # the actuator's T_B^mx, measured or modelled [Nm]
        self.trip_torque = 0.0  # applied torque at the last release trigger [Nm]
        self.raw_relative_accel = 0.0  # a_rel [m/s²]
        self.relative_accel = 0.0  # â_rel [m/s²]
        self.peak_decel = 0.0  # d̂ = μ̂ g [m/s²]
        self.decel = 0.0  # low-passed present deceleration [m/s²]
        self.slip_estimate = 0.0  # λ̂ [-]
        self.slip_sigma = 0.0  # σ_λ [-]
        self.spun_up = False
        self.stable_time = 0.0  # [s]
        self.mismatch_time = 0.0  # [s]
        self.settled_time = 0.0  # [s]
        self.release_time = 0.0  # [s]
        self.resync_count = 0.0  # leaky count of re-synchronisations [-]
        self.fail_safe = ""

    @property
    def reference_speed(self) -> float:
        """v̂, the vehicle-speed estimate [m/s] (NaN before the first observation)."""
        return self.observer.vehicle

    @property
    def wheel_speed(self) -> float:
        """v̂_W, the filtered wheel speed [m/s]."""
        return self.observer.wheel

    def slip_threshold(self) -> float:
        """λ_th = clip(k_λ μ̂, λ_min, λ_max), μ̂ = d̂/g; λ_0 in the first cycle [-]."""
        if self.first_cycle:
            return FIRST_SLIP_THRESHOLD
        mu_estimate = self.peak_decel / GRAVITY
        return min(max(SLIP_THRESHOLD_GAIN * mu_estimate, SLIP_THRESHOLD_MIN), SLIP_THRESHOLD_MAX)

    # -- estimates ---------------------------------------------------------------------------
    def _read(self, obs: np.ndarray, name: str) -> float:
        i, scale = self._channels[name]
        return float(obs[i]) * scale

    def _estimate(self, obs: np.ndarray) -> None:
        wheel_accel = self._read(obs, "wheel_acceleration")
        accel = self._read(obs, "longitudinal_acceleration")
        self.observer.update(self._read(obs, "wheel_speed"), wheel_accel, accel)
        self._update_decel(max(-accel, 0.0))
        if self._i_applied is not None:
            self.applied_torque = float(obs[self._i_applied]) * self.torque_max
        self.raw_relative_accel = wheel_accel - accel
        self.relative_accel += self.relative_gain * (self.raw_relative_accel - self.relative_accel)
        self.slip_estimate, self.slip_sigma = self.observer.slip()

    def _update_decel(self, measured: float) -> None:
        """The present deceleration and d̂: fast attack, decay only while building [m/s²]."""
        self.decel += self.decel_gain * (measured - self.decel)
        if measured > self.peak_decel:
            self.peak_decel += self.peak_gain * (measured - self.peak_decel)
        elif self.phase == PHASE_BUILD:
            self.peak_decel += self.decay_gain * (measured - self.peak_decel)

    def _resync_if_needed(self, threshold: float) -> None:
        """Re-synchronise v̂ to a spun-up wheel, or when slip and friction disagree."""
        h = self.control_period
        if self.phase == PHASE_BUILD:
            self.spun_up = False
        elif self.relative_accel > SPIN_UP_ACCEL:
            self.spun_up = True
        stable = abs(self.relative_accel) < self.stable_band
        released = self.applied_torque < RESYNC_TORQUE * self.trip_torque
        unsure = self.slip_estimate > threshold or self.slip_sigma > RESYNC_SLIP
        rolling = self.phase == PHASE_HOLD and released and self.spun_up and stable and unsure
        self.stable_time = self.stable_time + h if rolling else 0.0
        # held torque, stable wheel: on the stable branch, so the slip cannot exceed λ*
        settled = self.phase == PHASE_HOLD and stable
        settled = settled and threshold < self.slip_estimate < CONSISTENCY_MAX_SLIP
        # counted down twice as fast as up, so that noise spikes of â_rel do not reset it
        self.settled_time = self.settled_time + h if settled else max(self.settled_time - 2 * h, 0)
        mismatch = (
            not self.first_cycle
            and stable
            and CONSISTENCY_SLIP * threshold < self.slip_estimate < CONSISTENCY_MAX_SLIP
            and self.decel < CONSISTENCY_DECEL * self.peak_decel
        )
        self.mismatch_time = self.mismatch_time + h if mismatch else 0.0
        # released, but the wheel does not spin up: its speed signal (or v̂) is implausible
        idle = self.phase == PHASE_RELEASE and released and self.relative_accel < SPIN_UP_ACCEL
        self.release_time = self.release_time + h if idle else 0.0
        self.resync_count *= math.exp(-h / RESYNC_WINDOW)
        if (
            self.stable_time > RESYNC_TIME
            or self.settled_time > SETTLED_TIME
            or self.mismatch_time > CONSISTENCY_TIME
        ):
            self.observer.resync()
            self.stable_time = self.settled_time = self.mismatch_time = 0.0
            self.resync_count += 1.0

    def _fail_safe_reason(self) -> str:
        """Why the ABS should brake fully from now on ("" if it should not)."""
        if self.first_cycle and self.torque == 0.0:
            reason = start_fail_safe_reason(self.observer.vehicle, self.speed_noise)
            if reason:
                return reason
        integrated = abs(self.observer.integrated)
        bound = max(PLAUSIBLE_SPEED_ERROR * integrated, PLAUSIBLE_SPEED_ERROR_MIN)
        if self.observer.disagreement() > bound + 2.0 * NOISE_SIGMAS * self.speed_noise:
            return "speed estimates disagree"
        if self.resync_count > MAX_RESYNCS or self.release_time > MAX_RELEASE_TIME:
            return "no stable state"
        return ""

    # -- cycle -------------------------------------------------------------------------------
    def _next_phase(self, threshold: float) -> None:
        accel = self.relative_accel
        speed = max(self.observer.vehicle, SLIP_SPEED_FLOOR)
        slip = self.slip_estimate - LAG_PREDICTION * self.actuator_time * accel / speed
        margin = NOISE_SIGMAS * self.slip_sigma
        beyond = slip - margin > threshold
        if self.phase == PHASE_BUILD:
            fast = not self.first_cycle and self.torque < REBUILD_FRACTION * self.trip_torque
            limit = FIRST_DECEL_THRESHOLD if self.first_cycle else WHEEL_DECEL_THRESHOLD
            if beyond or (not fast and self.raw_relative_accel < -limit):
                self.phase = PHASE_RELEASE
                self.trip_torque = self.applied_torque
                self.first_cycle = False
        elif self.phase == PHASE_RELEASE:
            recovered = slip + margin < SLIP_RECOVERED_FRACTION * threshold
            if accel > WHEEL_ACCEL_THRESHOLD or recovered:
                self.phase = PHASE_HOLD
        elif beyond and (accel < 0.0 or self._locking()):  # hold, but the wheel slips further
            self.phase = PHASE_RELEASE
        elif slip <= threshold:  # hold: back in the stable part of the friction curve
            self.phase = PHASE_BUILD

    def _locking(self) -> bool:
        """Whether the wheel is (nearly) locked and not spinning up: λ̂ > λ_c,max and its own
        acceleration a_W ≈ â_rel − d below A_s (a locked wheel has a_rel = +d, not < 0)."""
        wheel_accel = self.relative_accel - self.decel
        return self.slip_estimate > CONSISTENCY_MAX_SLIP and wheel_accel < SPIN_UP_ACCEL

    def _build_rate(self, threshold: float) -> float:
        """dT/dt of the build phase [Nm/s]."""
        if self.first_cycle:
            speed = max(self.observer.vehicle, SLIP_SPEED_FLOOR)
            return min(FIRST_BUILD_GAIN / speed, FIRST_BUILD_RATE_MAX)
        if self.torque < REBUILD_FRACTION * self.trip_torque:
            return max(self.trip_torque / FAST_BUILD_TIME, BUILD_RATE_MIN)
        deficit = max(1.0 - self.slip_estimate / threshold, 0.0)
        rate = max(self.trip_torque / BUILD_TIME, BUILD_RATE_MIN)
        return rate * (1.0 + BUILD_DEFICIT_GAIN * deficit)

    def _step_torque(self, threshold: float) -> None:
        h = self.control_period
        if self.phase == PHASE_BUILD:
            fast_end = REBUILD_FRACTION * self.trip_torque
            fast = not self.first_cycle and self.torque < fast_end
            self.torque += self._build_rate(threshold) * h
            if fast:
                self.torque = min(self.torque, fast_end)
        elif self.phase == PHASE_RELEASE:
            self.torque *= math.exp(-h / RELEASE_TIME)
        self.torque = min(max(self.torque, 0.0), self.torque_max)

    def _command(self) -> float:
        """The torque command c = T + τ_a Ṫ in [0, T_max] (leads the actuator's lag) [Nm]."""
        rate = (self.torque - self.previous_torque) / self.control_period
        command = min(max(self.torque + self.actuator_time * rate, 0.0), self.torque_max)
        self.previous_torque = self.torque
        if self._i_applied is None:  # model the actuator: T_B^mx follows with τ_a
            self.applied_torque += self.actuator_gain * (command - self.applied_torque)
        return command

    def _act(self, obs: np.ndarray) -> np.ndarray:
        if not self.fail_safe:
            self._estimate(obs)
            threshold = self.slip_threshold()
            self._next_phase(threshold)
            self._resync_if_needed(threshold)
            self.fail_safe = self._fail_safe_reason()
        if self.fail_safe:
            self.phase = PHASE_FULL_BRAKE
            return np.array([FULL_BRAKE], dtype=np.float32)
        self._step_torque(threshold)
        return _command_to_action(self._command() / self.torque_max, self.action_mapping)


# --- oracle slip controller ------------------------------------------------------------------
#: Closed-loop bandwidth of the slip loop, ω_p [1/s]: K_p = ω_p Θ_W v / r_ref [Nm per unit slip]
#: (the wheel integrates the torque error, λ̇ ≈ r_ref ΔT/(Θ_W v)).
ORACLE_BANDWIDTH = 200.0
#: Bounds of ω_p: ω_p h_c ≤ ORACLE_SAMPLING_LIMIT, ω_p τ ≤ ORACLE_ACTUATOR_LIMIT [-], or
#: ω_p τ ≤ ORACLE_INVERTED_ACTUATOR_LIMIT with the lag inverted (a first-order actuator without
#: a rate limit): looser, since there the lag holds the loop back only while the inverted
#: command saturates.
ORACLE_SAMPLING_LIMIT = 1.0
ORACLE_ACTUATOR_LIMIT = 0.5
ORACLE_INVERTED_ACTUATOR_LIMIT = 4.0
#: Integral corner ω_i [1/s]: the integrator adds K_p ω_i ∫e dt [Nm].
ORACLE_INTEGRAL_CORNER = 40.0
#: Share of the peak-friction torque μ_peak F_z,static r_ref applied as feedforward [-].
ORACLE_FEEDFORWARD = 1.0
#: How :class:`OracleSlipController` sets the torque its P term corrects (``torque_reference``):
#: ``"integral"`` the feedforward plus an integrator (PI; its state follows whoever drove the
#: car so far), ``"hold"`` the torque that holds the present slip, from the wheel's equation of
#: motion (no state of its own: the command is a function of the present snapshot).
ORACLE_TORQUE_REFERENCES = ("integral", "hold")


class OracleSlipController(BaseController):
    """PI control of the *true* braking slip λ to the simulator's λ* (the friction peak).

    Reads λ, λ* and the vehicle speed from the env's read-only ``snapshot()`` at every call, and
    μ_peak from its episode; the observation is not used. Torque command [Nm]:

    T = T_ff + K_p e + I,  e = λ* − λ,  İ = K_p ω_i e  (anti-windup: I is frozen while the
    command, T or the inverted u below, is saturated at 0 or T_max in the direction of e, and
    clamped so that T_ff + I stays in [0, T_max]),

    with the feedforward T_ff = c_ff μ_peak F_z,static r_ref (μ_peak at the static load and the
    episode's starting surface) and the speed-scheduled gain K_p = ω_p Θ_W max(v, v_floor) /
    r_ref, so that the loop bandwidth ω_p is the same at every speed: the wheel integrates a
    torque error, λ̇ ≈ r_ref ΔT/(Θ_W v). ω_p = :data:`ORACLE_BANDWIDTH`, lowered to
    :data:`ORACLE_SAMPLING_LIMIT` / h_c for long control periods and to
    :data:`ORACLE_ACTUATOR_LIMIT` / τ with a rate-limited hydraulic actuator (without a rate
    limit, see below).

    A first-order actuator without a rate limit (lag τ > 0, ``actuator_rate_limit`` inf, the
    env's exact exponential step) is inverted: the command u = (T − a T_a)/(1 − a),
    a = exp(−h_c/τ), T_a the actuator's present torque limit (from the snapshot), would bring
    T_a to T within one control period; it is clipped to [0, T_max], and the integrator is
    frozen while that clip holds it back. The lag then bounds the loop only at ω_p τ ≤
    :data:`ORACLE_INVERTED_ACTUATOR_LIMIT`. Without it, at ω_p τ ≤ 0.5, it stopped from 100 km/h
    on dry with a 10 ms lag in 1.12 × d_ideal; with the inversion in 1.02, as on an ideal
    actuator. With a rate limit it is not inverted.

    This is the practical upper bound that a learned policy is measured against: on a flat
    road from 100 km/h it stops within 2 % of d_ideal = v0²/(2 μ_peak g) (dry, where the
    strong load swings of the quarter car cost a little) and within 0.3 % on wet, snow, ice.

    With ``torque_reference="hold"`` the integrator is replaced by the hold torque, the brake
    torque that would keep the slip where it is: from the wheel's equation Θ_W Ω̇ = q_W + T_B
    (q_W the tire's torque about the wheel centre), at the present tire force, T_hold = T −
    Θ_W (Ω̇* − Ω̇), with T = −T_B the brake torque of the last physics step, Ω̇ the wheel's
    acceleration and Ω̇* = (1 − λ) a_x / r_ref the one at constant slip (a_x the chassis's; both
    means over the last control period). T_cmd = clip(T_hold, 0, T_max) + K_p e (T_ff + K_p e
    at brake onset), through the same lag inversion. An estimate: T is the last step's torque,
    not the period's mean, and Ω̇* leaves out the change of the dynamic radius and the
    knuckle's motion. Its command is a function of the present snapshot (which the last
    commands shaped; the instance only caches the episode's T_ff), not of an integral of the
    past, which makes it the teacher whose labels stay consistent when a student drives
    (:mod:`agents.distillation`; the PI's integrator winds up to full braking over a student's
    long stop a little below λ*). It also stops shorter where the feedforward is far off:
    from 30 km/h on dry 1.049 against 1.089 × d_ideal (flat road, 4 ms control, 2 ms lag), at
    μ_n 1.5 1.319 against 1.347; from 100 km/h 0-0.5 % shorter
    (``benchmarks/bench_oracle_references.py``).

    With ``slip_prediction`` p > 0 and an inverted lag, the slip error is taken on the slip
    predicted p τ ahead while it rises, e = λ* − (λ + p τ max(λ̇, 0)), λ̇ = r_ref (Ω̇* − Ω̇)/v
    (from the same snapshot means as the hold torque): the actuator needs about τ to take a
    release into effect, so it releases when λ is due to pass λ*, not once it has; a falling
    slip is not predicted (the rebuild waits for λ itself). λ̇ is an estimate as the hold
    torque is (r_ref for the dynamic radius). For the PI the predicted error drives its
    integrator too. At μ_n 1.5 from 10 and 30 km/h with a 30 ms lag (4 ms control) the hold
    oracle then stops in 0.95-0.97 × the locked wheel's distance instead of 1.03-1.05 (p = 0.5;
    ``benchmarks/bench_rule_based_abs.py --controller oracle_hold --slip-prediction 0.5``);
    with that lag 0.1-0.6 % longer at μ_n ≤ 0.8, with a 10 ms lag 0.1-0.3 % longer everywhere
    (README). The default 0 is the oracle as evaluated everywhere else.

    Args:
        env: the braking env (any observation mode).
        torque_reference: :data:`ORACLE_TORQUE_REFERENCES`: ``"integral"`` (PI, the default)
            or ``"hold"``.
        slip_prediction: p, the share of the actuator's time constant τ over which a rising
            slip is predicted [-], finite and ≥ 0 (0: none; no effect without an inverted lag).
    """

    stateful = True

    def __init__(
        self, env: gym.Env, torque_reference: str = "integral", slip_prediction: float = 0.0
    ) -> None:
        if torque_reference not in ORACLE_TORQUE_REFERENCES:
            allowed = list(ORACLE_TORQUE_REFERENCES)
            raise ValueError(f"torque_reference = {torque_reference!r}; allowed: {allowed}")
        if (
            isinstance(slip_prediction, bool)
            or not isinstance(slip_prediction, (int, float))
            or not 0.0 <= slip_prediction < math.inf
        ):
            raise ValueError(
                f"slip_prediction = {slip_prediction!r} must be a finite number ≥ 0 (a share "
                "of the actuator's time constant)"
            )
        self.torque_reference = torque_reference
        super().__init__(env)
        params = self._base.base_params
        self.wheel_inertia = float(params.masses.wheel_inertia)  # Θ_W [kg m²]
        self.static_load = float(params.masses.static_wheel_load)  # F_z,static [N]
        self.wheel_radius = float(self._base.wheel_radius)  # r_ref [m]
        # ω_p, limited by the sampling (ω_p h_c ≤ c_h) and by a hydraulic actuator's lag τ
        # (ω_p τ ≤ c_τ), either of which would otherwise make the loop ring
        h = self.control_period
        tau = float(self._base.actuator_time_constant)
        rate_limit = float(self._base.setup.arguments["actuator_rate_limit"])
        inverted = tau > 0.0 and math.isinf(rate_limit)
        #: a = exp(−h_c/τ), the share of the actuator's torque left after one control period
        #: (0: the lag is not inverted: no actuator, or one with a rate limit).
        self.actuator_decay = math.exp(-h / tau) if inverted else 0.0
        #: p τ, how far ahead a rising slip is predicted [s] (0 without an inverted lag).
        self.prediction_time = float(slip_prediction) * tau if inverted else 0.0
        bandwidth = min(ORACLE_BANDWIDTH, ORACLE_SAMPLING_LIMIT / h)
        if tau > 0.0:
            limit = ORACLE_INVERTED_ACTUATOR_LIMIT if inverted else ORACLE_ACTUATOR_LIMIT
            bandwidth = min(bandwidth, limit / tau)
        self.bandwidth = bandwidth  # [1/s]
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.integral = 0.0  # I [Nm]
        self.feedforward: float | None = None  # T_ff [Nm], set from the episode's surface

    def _act(self, obs: np.ndarray) -> np.ndarray:
        car = self._base.snapshot()
        if self.feedforward is None:  # μ_peak F_z,static r_ref of the episode [Nm]
            peak = car.episode.mu_peak * self.static_load * self.wheel_radius
            self.feedforward = ORACLE_FEEDFORWARD * peak
        holding = self.torque_reference == "hold" and car.time > 0.0
        steady_wheel_acceleration = (
            (1.0 - car.slip) * car.longitudinal_acceleration / self.wheel_radius
        )
        speed = max(car.vehicle_speed, SLIP_SPEED_FLOOR)
        if holding:  # the integral that makes T_ff + I = clip(T_hold, 0, T_max)
            hold_torque = -car.brake_torque - self.wheel_inertia * (
                steady_wheel_acceleration - car.wheel_acceleration
            )
            self.integral = min(
                max(hold_torque - self.feedforward, -self.feedforward),
                self.torque_max - self.feedforward,
            )
        slip = car.slip
        if self.prediction_time > 0.0 and car.time > 0.0:  # λ + p τ max(λ̇, 0)
            slip_rate = self.wheel_radius * (steady_wheel_acceleration - car.wheel_acceleration)
            slip += self.prediction_time * max(slip_rate / speed, 0.0)
        error = car.slip_target - slip
        gain = self.bandwidth * self.wheel_inertia * speed / self.wheel_radius
        torque = self.feedforward + gain * error + self.integral
        command = torque
        if self.actuator_decay > 0.0:  # the command that brings T_a to T in one period
            wanted = min(max(torque, 0.0), self.torque_max)
            decay = self.actuator_decay
            command = (wanted - decay * car.brake_torque_limit) / (1.0 - decay)
        saturated_high = command >= self.torque_max and error > 0.0
        saturated_low = command <= 0.0 and error < 0.0
        if not (holding or saturated_high or saturated_low):
            self.integral += gain * ORACLE_INTEGRAL_CORNER * error * self.control_period
            self.integral = min(
                max(self.integral, -self.feedforward), self.torque_max - self.feedforward
            )
        return _command_to_action(command / self.torque_max, self.action_mapping)
