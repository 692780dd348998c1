"""Teacher-student distillation: the privileged slip oracle teaches a policy that sees only its
observation (DAgger), before the policy is trained on the env's reward.

The teacher is :class:`agents.OracleSlipController`, which reads the true slip λ and the slip
at the friction peak λ* from the simulator: what no sensor measures (and inverts the actuator's
lag, which it knows). The student is the actor
of an SB3 policy (its ``mlp_extractor`` policy branch and ``action_net``) on the observation
the env gives (normalised as in training, and stacked when ``frame_stack`` > 1). DAgger (Ross,
Gordon & Bagnell, AISTATS 2011): round 0 lets the teacher drive and records its actions; every
later round lets the student drive, records what the teacher would have done in the states the
student reaches, and refits the student on everything recorded so far. This is the "learning
by cheating" / privileged-teacher scheme of Chen et al. (CoRL 2019) and Lee et al. (Science
Robotics 2020), here with an exact teacher. The critic is then fitted to the student's returns
so that the policy-gradient training that follows starts from a consistent value function.

The teacher must label a state by that state alone. The PI oracle (``teacher_reference:
integral``) does not: its integrator integrates the slip error of whoever drives, so in a stop
the student holds a little below λ* it winds up until its label is full braking, whatever the
present state. ``teacher_reference: hold`` takes the oracle without that state (the hold torque
from the wheel's equation in place of the integral, ``torque_reference="hold"`` of
:class:`agents.OracleSlipController`); with it the fit's loss fell from 0.17 to 0.06 and
validation after the distillation from 1.023 to 1.015 × d_ideal (full observation, seed 0). Its
label is the present torque corrected by K_p (λ* − λ), though, which a student must see λ − λ*
to follow: the sensors student, which cannot, learnt to keep whatever torque it had on snow and
ice (1.109 against 1.041 with the PI teacher, validation after the distillation). Where λ* is
large it can: on dry the hold labels taught it to 1.055 against 1.071. ``teacher_hold_above:
μ`` gives a stop whose friction peak μ_peak is at least μ the hold oracle's labels and every
other stop the PI's (only the stop's own oracle is asked, and it starts the stop afresh: the
labels are those of two oracles that both watched every stop);
``ppo_sensors.yml`` takes the hold oracle from μ_peak 0.45 (dry and wet) and the PI below (snow
and ice).

With ``randomize`` groups (:mod:`agents.experiment.randomization`) the envs are dealt out to
the groups in turn, so ``envs`` must be a multiple of the number of groups.

A hyperparameter file asks for it in its ``qcar-gym`` section (ignored by the RL Zoo)::

    qcar-gym:
      distill: {rounds: 4, steps: 150000, final_learning_rate: 1.0e-5, teacher_reference: hold}
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from agents.baselines import ORACLE_TORQUE_REFERENCES, OracleSlipController
from qcar_gym import reporting

#: The weightings of the actor's fit (:attr:`DistillationConfig.weighting`).
WEIGHTINGS = ("steps", "stops")


@dataclass(frozen=True)
class DistillationConfig:
    """Settings of :func:`distill`; every count ≥ 1, the rates > 0."""

    rounds: int = 4  # DAgger rounds; round 0 lets the teacher drive
    steps: int = 150_000  # control periods recorded per round (over all envs)
    envs: int = 16  # single envs stepped side by side
    epochs: int = 4  # passes over the data after each round
    batch_size: int = 2048
    learning_rate: float = 1e-3  # Adam, for the actor and the critic fit
    #: the learning rate at the end of every fit, reached by a cosine from ``learning_rate``
    #: over the fit's mini-batches; None keeps ``learning_rate`` throughout
    final_learning_rate: float | None = None
    gamma: float | None = None  # discount of the critic fit; None: the algorithm's
    #: how the actor's fit weighs the recorded steps (:data:`WEIGHTINGS`): ``"steps"`` every
    #: step the same, so a stop weighs by its length (an ice stop 10 × a dry one from the same
    #: speed); ``"stops"`` a step by 1/t_ideal of its stop (mean 1), so every stop about the same
    weighting: str = "steps"
    #: the teacher's torque reference (:data:`agents.baselines.ORACLE_TORQUE_REFERENCES`):
    #: ``"integral"`` the PI oracle as evaluated, whose integrator, in the rounds the student
    #: drives, integrates the student's slip error (a stop held a little below λ* winds it up to
    #: labels of full braking); ``"hold"`` the stateless oracle, whose label is a function of
    #: the present state only
    teacher_reference: str = "integral"
    #: the friction peak μ_peak from which a stop is labelled by the ``"hold"`` oracle instead
    #: (with ``teacher_reference`` ``"integral"``); None: every stop by ``teacher_reference``.
    #: A student that reads the slip from noisy sensors follows the hold labels (the present
    #: torque corrected by the slip error) where λ* is large, but not on snow and ice
    teacher_hold_above: float | None = None
    #: how far past full braking (the action bound +1) the actor's mean may go where the
    #: teacher's label is full braking, in the actor's fit: a label of +1 is met by any mean in
    #: [1, 1 + m] (the env clips the action to 1); above the zone the error counts from 1 + m.
    #: 0 (the default): the squared error on both sides, which pulls the mean inside the bound
    #: where the teacher brakes fully: under the log mapping 0.985 instead of 1 is 1920 Nm
    #: instead of 2000 (4 % of the deceleration where the brake, not the tyre, limits it, as
    #: at μ_n 1.5). m is in action units; ``.inf``: any mean ≥ 1 meets it. A release label
    #: (−1) stays two-sided
    full_braking_margin: float = 0.0
    #: with ``teacher_hold_above``, the ``full_braking_margin`` of the hold oracle's labels
    #: only (the PI's keep ``full_braking_margin``); None: one margin for every label
    hold_full_braking_margin: float | None = None
    #: the teachers' ``slip_prediction`` (:class:`agents.OracleSlipController`): the share of
    #: the actuator's lag τ over which they predict a rising slip, so that with a long lag they
    #: release before λ passes λ*, not after; 0 (the default): the oracle as evaluated
    teacher_slip_prediction: float = 0.0

    def check_groups(self, groups: int) -> None:
        """``ValueError`` unless the ``envs`` divide evenly into ``groups`` groups of randomised
        env arguments, so that every group drives an equal share of the recorded steps."""
        if self.envs % groups:
            raise ValueError(
                f"distill: envs = {self.envs} do not divide into the {groups} groups of "
                f"randomize, so some groups would record fewer stops or none: use a multiple "
                f"of {groups}"
            )

    @classmethod
    def from_entry(cls, entry: Any) -> DistillationConfig | None:
        """The ``distill`` entry (None: no distillation); ``ValueError`` naming a bad key or
        value."""
        if entry is None or entry is False:
            return None
        if entry is True:
            return cls()
        if not isinstance(entry, Mapping):
            raise ValueError(f"distill = {entry!r} must be a mapping, true or absent")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(entry) - known)
        if unknown:
            raise ValueError(f"distill: unknown key(s) {unknown}; allowed: {sorted(known)}")
        config = cls(**dict(entry))
        for f in fields(cls):
            value = getattr(config, f.name)
            if f.name == "gamma":
                if value is not None and not (0.0 < float(value) <= 1.0):
                    raise ValueError(f"distill: gamma = {value!r} must lie in (0, 1]")
                continue
            optional = ("final_learning_rate", "teacher_hold_above", "hold_full_braking_margin")
            if f.name in optional and value is None:
                continue
            if f.name in ("full_braking_margin", "hold_full_braking_margin"):
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                    raise ValueError(
                        f"distill: {f.name} = {value!r} must be a number ≥ 0 (or .inf)"
                    )
                continue
            if f.name == "teacher_slip_prediction":
                number = not isinstance(value, bool) and isinstance(value, (int, float))
                if not (number and 0.0 <= value < math.inf):
                    raise ValueError(
                        f"distill: teacher_slip_prediction = {value!r} must be a finite number ≥ 0"
                    )
                continue
            if f.name == "weighting":
                if value not in WEIGHTINGS:
                    raise ValueError(f"distill: weighting = {value!r}; allowed: {list(WEIGHTINGS)}")
                continue
            if f.name == "teacher_reference":
                if value not in ORACLE_TORQUE_REFERENCES:
                    allowed = list(ORACLE_TORQUE_REFERENCES)
                    raise ValueError(f"distill: teacher_reference = {value!r}; allowed: {allowed}")
                continue
            whole = f.name not in ("learning_rate", "final_learning_rate", "teacher_hold_above")
            bad = isinstance(value, bool) or not isinstance(value, (int, float))
            bad = bad or (whole and not isinstance(value, int)) or not value > 0
            if bad:
                kind = "a whole number ≥ 1" if whole else "a number > 0"
                raise ValueError(f"distill: {f.name} = {value!r} must be {kind}")
        if config.hold_full_braking_margin is not None and config.teacher_hold_above is None:
            raise ValueError(
                f"distill: hold_full_braking_margin = {config.hold_full_braking_margin!r} is the "
                "margin of the hold oracle's labels in a teacher_hold_above split; set "
                "teacher_hold_above, or use full_braking_margin (every label's margin)"
            )
        if config.teacher_hold_above is not None and config.teacher_reference != "integral":
            raise ValueError(
                f"distill: teacher_hold_above = {config.teacher_hold_above!r} chooses the hold "
                f"oracle for some stops, so it needs teacher_reference = 'integral', not "
                f"{config.teacher_reference!r}"
            )
        final = config.final_learning_rate
        if final is not None and final > config.learning_rate:
            raise ValueError(
                f"distill: final_learning_rate = {final!r} must not exceed "
                f"learning_rate = {config.learning_rate!r} (the rate falls to it)"
            )
        return config


class _Stacks:
    """The last ``frames`` normalised observations of each env, as ``VecFrameStack`` keeps them."""

    def __init__(self, n: int, width: int, frames: int):
        self.width = width
        self.data = np.zeros((n, width * frames), dtype=np.float32)

    def start(self, i: int, obs: np.ndarray) -> None:
        self.data[i] = 0.0
        self.data[i, -self.width :] = obs

    def push(self, obs: np.ndarray, starts: np.ndarray) -> None:
        """Every env's next observation ``obs`` (n, width); ``starts[i]``: env i's begins an
        episode (its older frames are cleared)."""
        width = self.width
        self.data[:, :-width] = self.data[:, width:]
        self.data[starts, :-width] = 0.0
        self.data[:, -width:] = obs


def _student_actions(policy: Any, obs: np.ndarray) -> np.ndarray:
    """The actor's mean actions (the deterministic ones), clipped to [-1, 1]."""
    import torch

    with torch.no_grad():
        tensor = torch.as_tensor(obs, dtype=torch.float32, device=policy.device)
        features = policy.extract_features(tensor, policy.pi_features_extractor)
        mean = policy.action_net(policy.mlp_extractor.forward_actor(features))
    return np.clip(mean.cpu().numpy(), -1.0, 1.0)


def _label_error(prediction: Any, label: Any, full_braking_margin: Any = 0.0) -> Any:
    """The fit's error of the actor's mean ``prediction`` on the teacher's ``label`` (torch
    tensors of one shape, actions in [-1, 1] units): prediction − label, but where the label
    is full braking (+1) with a ``full_braking_margin`` m > 0, zero for a prediction in
    [1, 1 + m] and counted from 1 + m above it (m = inf: any prediction ≥ 1 meets the label).
    A number m ≤ 0 gives the plain difference; the config refuses a negative or NaN m. ``m`` may
    also be a tensor of one margin ≥ 0 per sample (shaped as ``label``), an entry of 0 giving
    that sample the plain difference."""
    import torch

    error = prediction - label
    if torch.is_tensor(full_braking_margin):
        upper = 1.0 + full_braking_margin
        past = prediction - torch.minimum(torch.clamp(prediction, min=1.0), upper)
        return torch.where(label >= 1.0, past, error)
    if full_braking_margin <= 0.0:
        return error
    past = prediction - torch.clamp(prediction, 1.0, 1.0 + full_braking_margin)
    return torch.where(label >= 1.0, past, error)


def _least_squares(
    params: list[Any],
    predict: Any,
    x: np.ndarray,
    y: np.ndarray,
    config: DistillationConfig,
    seed: int,
    weights: np.ndarray | None = None,
    full_braking_margin: float | np.ndarray = 0.0,
) -> float:
    """Fit ``predict(x) ≈ y`` in ``params`` by Adam on mini-batches; the last epoch's mean
    squared error (each sample's error times ``weights``, when given), the error by
    ``_label_error`` with ``full_braking_margin`` (a number, or one per sample of ``x``). With
    ``config.final_learning_rate`` the rate falls from ``config.learning_rate`` to it along a
    cosine over the fit's mini-batches (reaching it at the last one; a fit of a single
    mini-batch runs at ``config.learning_rate``)."""
    import torch

    optimizer = torch.optim.Adam(params, lr=config.learning_rate)
    schedule = None
    if config.final_learning_rate is not None:
        batches_per_epoch = -(-len(x) // config.batch_size)
        schedule = torch.optim.lr_scheduler.CosineAnnealingLR(
            optimizer,
            T_max=max(config.epochs * batches_per_epoch - 1, 1),
            eta_min=config.final_learning_rate,
        )
    rng = np.random.default_rng(seed)
    device = params[0].device if params else None
    xs, ys = torch.as_tensor(x, device=device), torch.as_tensor(y, device=device)
    ws = None if weights is None else torch.as_tensor(weights, device=device)[:, None]
    margins = None
    if isinstance(full_braking_margin, np.ndarray):
        margins = torch.as_tensor(full_braking_margin, device=device)[:, None]
    loss_sum = math.nan
    for _ in range(config.epochs):
        order = torch.as_tensor(rng.permutation(len(x)), device=device)
        loss_sum, batches = 0.0, 0
        for start in range(0, len(x), config.batch_size):
            index = order[start : start + config.batch_size]
            margin = full_braking_margin if margins is None else margins[index]
            squared = _label_error(predict(xs[index]), ys[index], margin) ** 2
            loss = torch.mean(squared if ws is None else ws[index] * squared)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            if schedule is not None:
                schedule.step()
            loss_sum += float(loss.detach())
            batches += 1
        loss_sum /= max(batches, 1)
    return loss_sum


def _fit(
    policy: Any,
    x: np.ndarray,
    y: np.ndarray,
    config: DistillationConfig,
    seed: int,
    weights: np.ndarray | None = None,
    margins: np.ndarray | None = None,
) -> float:
    """(Weighted) least squares of the actor's mean action on the teacher's (with
    ``config.full_braking_margin`` past full braking, or ``margins``, one per sample)."""

    def mean_action(obs: Any) -> Any:
        features = policy.extract_features(obs, policy.pi_features_extractor)
        return policy.action_net(policy.mlp_extractor.forward_actor(features))

    params = [
        *policy.pi_features_extractor.parameters(),
        *policy.mlp_extractor.policy_net.parameters(),
        *policy.action_net.parameters(),
    ]
    margin = config.full_braking_margin if margins is None else margins
    return _least_squares(
        params, mean_action, x, y, config, seed, weights, full_braking_margin=margin
    )


def _fit_critic(
    policy: Any, x: np.ndarray, returns: np.ndarray, config: DistillationConfig, seed: int
) -> float:
    """Least squares of the critic on the discounted returns of the student's round."""

    def value(obs: Any) -> Any:
        features = policy.extract_features(obs, policy.vf_features_extractor)
        return policy.value_net(policy.mlp_extractor.forward_critic(features))

    params = [
        *policy.vf_features_extractor.parameters(),
        *policy.mlp_extractor.value_net.parameters(),
        *policy.value_net.parameters(),
    ]
    targets = returns[:, None].astype(np.float32)
    return _least_squares(params, value, x, targets, config, seed)


def _discounted(rewards: list[list[float]], gamma: float) -> np.ndarray:
    """Discounted return from every step of each episode (the episode's own steps only)."""
    out = []
    for episode in rewards:
        g, tail = 0.0, []
        for r in reversed(episode):
            g = r + gamma * g
            tail.append(g)
        out += tail[::-1]
    return np.asarray(out, dtype=np.float64)


def distill(
    model: Any,
    env_kwargs: Mapping[str, Any],
    config: DistillationConfig,
    *,
    normalizer: Any = None,
    frames: int = 1,
    groups: Sequence[Mapping[str, Any]] = ({},),
    speed_estimate: bool = False,
    actuator_input: bool = False,
    seed: int = 0,
    progress: bool = True,
) -> list[dict[str, float]]:
    """Distil the slip oracle into ``model``'s actor (in place), then fit its critic.

    Args:
        model: an SB3 on-policy model with an ``ActorCriticPolicy`` (PPO).
        env_kwargs: the training env's arguments; each env adds one of ``groups`` (the
            randomised arguments, dealt out in turn).
        speed_estimate: the student sees the speed estimates too (:mod:`agents.estimation`,
            designed for ``env_kwargs``' noise as in training); the oracle teacher reads the
            simulator's snapshot, whatever the student observes.
        actuator_input: the student sees its env's actuator time constant too, after the
            estimates (:mod:`agents.actuator_input`).
        config: rounds, steps and the fit's settings.
        normalizer: the training ``VecNormalize`` (or None): its observation statistics are
            updated with round 0's observations and used for every observation; its reward
            statistics scale the critic's targets as in training.
        frames: observations the policy sees at once (``frame_stack``).
        seed: seed of the envs and the shuffling.
        progress: show a progress bar over the recorded steps.

    Returns:
        One record per round: ``round``, ``samples``, ``loss`` (mean squared action error of the
        fit), ``teacher_share`` (1 in round 0, then 0) and ``student_action_error`` (RMS
        difference between the student's and the teacher's actions in the states of the round).
    """
    from agents.actuator_input import ActuatorInputObservation
    from agents.estimation import SpeedEstimateObservation
    from qcar_gym.envs import QuarterCarBrakeEnv

    config.check_groups(len(groups))
    bases = [
        QuarterCarBrakeEnv(**{**env_kwargs, **groups[i % len(groups)]}) for i in range(config.envs)
    ]
    prediction = config.teacher_slip_prediction
    teachers = [OracleSlipController(env, config.teacher_reference, prediction) for env in bases]
    hold_above = config.teacher_hold_above
    holders = [
        OracleSlipController(env, "hold", prediction) for env in bases if hold_above is not None
    ]
    envs: list[Any] = list(bases)
    own = envs[0].observation_space.shape[0]  # the width of the env's own observation
    if speed_estimate:
        noise = float(env_kwargs.get("sensor_noise", 0.0))
        envs = [SpeedEstimateObservation(env, noise) for env in envs]
    if actuator_input:
        envs = [ActuatorInputObservation(env) for env in envs]
    width = envs[0].observation_space.shape[0]
    gamma = config.gamma if config.gamma is not None else float(getattr(model, "gamma", 0.99))
    policy = model.policy
    policy.set_training_mode(False)

    def normalised(raw: np.ndarray) -> np.ndarray:
        if normalizer is None or not normalizer.norm_obs:
            return raw.astype(np.float32)
        return normalizer.normalize_obs(raw).astype(np.float32)

    def stop_weight(i: int) -> float:
        """The weight of env i's current stop: 1/t_ideal [1/s] (``weighting="stops"``)."""
        return 1.0 / bases[i].snapshot().episode.t_ideal if config.weighting == "stops" else 1.0

    def labeller(i: int) -> OracleSlipController:
        """The teacher of env i's current stop: the hold oracle from μ_peak ≥ ``hold_above``.
        Only it is asked during the stop; the other's state is reset at the next stop's start,
        so it needs no steps of this one."""
        if hold_above is not None and bases[i].snapshot().episode.mu_peak >= hold_above:
            return holders[i]
        return teachers[i]

    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    ws: list[np.ndarray] = []
    ms: list[np.ndarray] = []  # per-step margins, with hold_full_braking_margin
    split_margin = config.hold_full_braking_margin is not None

    def margins_of(labellers: list[OracleSlipController]) -> np.ndarray:
        """Each env's label margin this step: the hold oracle's or the PI's."""
        hold = float(config.hold_full_braking_margin or 0.0)
        pi = float(config.full_braking_margin)
        rows = [hold if t is holders[i] else pi for i, t in enumerate(labellers)]
        return np.array(rows, dtype=np.float32)

    records = []
    total = config.rounds * config.steps
    with reporting.progress(total, "distilling the oracle", disable=not progress) as bar:
        for round_ in range(config.rounds):
            teacher_drives = round_ == 0
            raw = np.stack(
                [env.reset(seed=seed + 7919 * round_ + i)[0] for i, env in enumerate(envs)]
            )
            starts = np.ones(len(envs), dtype=bool)
            weight = np.array([stop_weight(i) for i in range(len(envs))], dtype=np.float32)
            labellers = [labeller(i) for i in range(len(envs))]
            if normalizer is not None and teacher_drives:
                normalizer.obs_rms.update(raw)
            stacks = _Stacks(len(envs), width, frames)
            for i in range(len(envs)):
                stacks.start(i, normalised(raw[i]))
            round_x, round_y, round_w, errors = [], [], [], []
            round_m: list[np.ndarray] = []
            episode_rewards: list[list[float]] = [[] for _ in envs]
            done_rewards: list[list[float]] = []
            done_x: list[np.ndarray] = []
            episode_x: list[list[np.ndarray]] = [[] for _ in envs]
            running = np.zeros(len(envs))  # VecNormalize's discounted return, for its reward scale
            steps = 0
            while steps < config.steps:
                student = _student_actions(policy, stacks.data)
                teacher = np.stack(
                    [
                        t.predict(raw[i, :own], episode_start=starts[i])[0]
                        for i, t in enumerate(labellers)
                    ]
                )
                round_x.append(stacks.data.copy())
                round_y.append(teacher.astype(np.float32))
                round_w.append(weight.copy())
                if split_margin:
                    round_m.append(margins_of(labellers))
                errors.append(np.mean((student - teacher) ** 2))
                actions = teacher if teacher_drives else student
                new_raw = np.empty_like(raw)
                for i, env in enumerate(envs):
                    obs, reward, terminated, truncated, _ = env.step(actions[i])
                    episode_x[i].append(stacks.data[i].copy())
                    episode_rewards[i].append(float(reward))
                    running[i] = running[i] * gamma + float(reward)
                    starts[i] = terminated or truncated
                    if starts[i]:
                        done_rewards.append(episode_rewards[i])
                        done_x += episode_x[i]
                        episode_rewards[i], episode_x[i] = [], []
                        obs, _ = env.reset()
                        weight[i] = stop_weight(i)
                        labellers[i] = labeller(i)
                    new_raw[i] = obs
                stacks.push(normalised(new_raw), starts)
                if normalizer is not None and teacher_drives:
                    normalizer.obs_rms.update(new_raw)
                    normalizer.ret_rms.update(running)
                running[starts] = 0.0
                raw = new_raw
                steps += len(envs)
                bar.advance(len(envs))
            xs.append(np.concatenate(round_x))
            ys.append(np.concatenate(round_y))
            ws.append(np.concatenate(round_w))
            if split_margin:
                ms.append(np.concatenate(round_m))
            policy.set_training_mode(True)
            weights = None
            if config.weighting == "stops":
                weights = np.concatenate(ws)
                weights = weights / weights.mean()
            margins = np.concatenate(ms) if split_margin else None
            loss = _fit(
                policy,
                np.concatenate(xs),
                np.concatenate(ys),
                config,
                seed + round_,
                weights,
                margins=margins,
            )
            if not teacher_drives and done_rewards:
                returns = _discounted(done_rewards, gamma)
                if normalizer is not None and normalizer.norm_reward:
                    returns = returns / np.sqrt(normalizer.ret_rms.var + normalizer.epsilon)
                _fit_critic(policy, np.stack(done_x), returns, config, seed + round_)
            policy.set_training_mode(False)
            records.append(
                {
                    "round": round_,
                    "samples": int(sum(len(x) for x in xs)),
                    "loss": loss,
                    "teacher_share": 1.0 if teacher_drives else 0.0,
                    "student_action_error": float(np.sqrt(np.mean(errors))),
                }
            )
    for env in envs:
        env.close()
    policy.set_training_mode(True)
    return records
