"""agents.distillation: the oracle teaches the actor; its settings and their errors."""

from __future__ import annotations

import inspect
import itertools
import math

import numpy as np
import pytest
import torch
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

import qcar_gym
from agents.baselines import OracleSlipController
from agents.distillation import (
    DistillationConfig,
    _label_error,
    _least_squares,
    _student_actions,
    distill,
)
from agents.estimation import SpeedEstimateObservation, VecSpeedEstimate
from qcar_gym.envs import QuarterCarBrakeEnv

ENV = {"control_period": 0.01, "v0": (8.0, 15.0), "surface": "random_wide"}


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _teacher_error(model, normalizer, steps=300, env_kwargs=ENV, estimates=False) -> float:
    """RMS difference of the student's and the oracle's actions along the oracle's stops; with
    ``estimates`` the student reads the speed estimates too (the oracle its snapshot)."""
    env = QuarterCarBrakeEnv(**env_kwargs)
    teacher = OracleSlipController(env)
    width = env.observation_space.shape[0]
    if estimates:
        env = SpeedEstimateObservation(env, env_kwargs["sensor_noise"])
    errors = []
    obs, _ = env.reset(seed=123)
    start = True
    for _ in range(steps):
        action, _ = teacher.predict(obs[:width], episode_start=start)
        student = _student_actions(model.policy, normalizer.normalize_obs(obs)[None])[0]
        errors.append(float((student - action)[0] ** 2))
        obs, _, terminated, truncated, _ = env.step(action)
        start = terminated or truncated
        if start:
            obs, _ = env.reset()
    return float(np.sqrt(np.mean(errors)))


def test_distillation_brings_the_actor_to_the_oracle():
    venv = VecNormalize(qcar_gym.make_batched_vec_env(2, seed=0, **ENV))
    model = PPO("MlpPolicy", venv, policy_kwargs={"net_arch": [32, 32]}, device="cpu", seed=0)
    before = _teacher_error(model, venv)
    config = DistillationConfig(rounds=2, steps=3000, envs=4, epochs=20, batch_size=256)
    records = distill(model, ENV, config, normalizer=venv, seed=1, progress=False)
    assert [r["round"] for r in records] == [0, 1]
    assert [r["teacher_share"] for r in records] == [1.0, 0.0]
    assert records[1]["samples"] == 2 * 3000
    after = _teacher_error(model, venv)
    assert after < 0.5 * before, (before, after)
    assert venv.obs_rms.count > 3000  # the normaliser saw the teacher's round


def test_distillation_with_speed_estimates_on_the_sensors():
    """``speed_estimate``: the student reads the sensors and the two estimates (the teacher the
    env's own observation), and comes closer to the oracle on them."""
    env = {**ENV, "observation": "sensors", "sensor_noise": 0.01}
    venv = VecNormalize(VecSpeedEstimate(qcar_gym.make_batched_vec_env(2, seed=0, **env), env))
    model = PPO("MlpPolicy", venv, policy_kwargs={"net_arch": [32, 32]}, device="cpu", seed=0)
    before = _teacher_error(model, venv, env_kwargs=env, estimates=True)
    config = DistillationConfig(rounds=2, steps=3000, envs=4, epochs=20, batch_size=256)
    distill(model, env, config, normalizer=venv, speed_estimate=True, seed=1, progress=False)
    after = _teacher_error(model, venv, env_kwargs=env, estimates=True)
    assert after < 0.5 * before, (before, after)


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ({"rounds": 0}, "rounds = 0 must be a whole number"),
        ({"steps": 1.5}, "steps = 1.5 must be a whole number"),
        ({"learning_rate": -1.0}, "learning_rate = -1.0 must be a number > 0"),
        ({"gamma": 1.5}, r"gamma = 1.5 must lie in \(0, 1\]"),
        ({"final_learning_rate": 0.0}, "final_learning_rate = 0.0 must be a number > 0"),
        ({"final_learning_rate": "low"}, "final_learning_rate = 'low' must be a number > 0"),
        ({"weighting": "time"}, r"weighting = 'time'; allowed: \['steps', 'stops'\]"),
        (
            {"teacher_reference": "pid"},
            r"teacher_reference = 'pid'; allowed: \['integral', 'hold'\]",
        ),
        ({"final_learning_rate": 0.1}, "final_learning_rate = 0.1 must not exceed learning_rate"),
        ({"teacher": "rule_based"}, r"unknown key\(s\) \['teacher'\]"),
        ({"teacher_hold_above": 0.0}, "teacher_hold_above = 0.0 must be a number > 0"),
        ({"teacher_hold_above": "dry"}, "teacher_hold_above = 'dry' must be a number > 0"),
        (
            {"teacher_hold_above": 0.5, "teacher_reference": "hold"},
            "needs teacher_reference = 'integral', not 'hold'",
        ),
        ({"full_braking_margin": -0.1}, "full_braking_margin = -0.1 must be a number ≥ 0"),
        ({"full_braking_margin": True}, "full_braking_margin = True must be a number ≥ 0"),
        ({"full_braking_margin": "wide"}, "full_braking_margin = 'wide' must be a number ≥ 0"),
        ({"full_braking_margin": math.nan}, "full_braking_margin = nan must be a number ≥ 0"),
        (
            {"teacher_slip_prediction": -0.5},
            "teacher_slip_prediction = -0.5 must be a finite number ≥ 0",
        ),
        (
            {"teacher_slip_prediction": math.inf},
            "teacher_slip_prediction = inf must be a finite number ≥ 0",
        ),
        (
            {"teacher_slip_prediction": False},
            "teacher_slip_prediction = False must be a finite number ≥ 0",
        ),
        (
            {"hold_full_braking_margin": 1.0},
            "hold_full_braking_margin = 1.0 is the margin of the hold oracle's labels in a "
            "teacher_hold_above split; set teacher_hold_above",
        ),
        (
            {"hold_full_braking_margin": -1.0, "teacher_hold_above": 0.45},
            "hold_full_braking_margin = -1.0 must be a number ≥ 0",
        ),
        (
            {"hold_full_braking_margin": True, "teacher_hold_above": 0.45},
            "hold_full_braking_margin = True must be a number ≥ 0",
        ),
        (
            {"teacher_slip_prediction": math.nan},
            "teacher_slip_prediction = nan must be a finite number ≥ 0",
        ),
        (
            {"teacher_slip_prediction": "half"},
            "teacher_slip_prediction = 'half' must be a finite number ≥ 0",
        ),
        ("yes", "must be a mapping"),
    ],
)
def test_bad_settings_are_refused(entry, message):
    with pytest.raises(ValueError, match=message):
        DistillationConfig.from_entry(entry)


def test_absent_or_true_settings():
    assert DistillationConfig.from_entry(None) is None
    assert DistillationConfig.from_entry(False) is None
    assert DistillationConfig.from_entry(True) == DistillationConfig()
    assert DistillationConfig.from_entry({"rounds": 2}).rounds == 2
    assert DistillationConfig().teacher_reference == "integral"
    assert DistillationConfig.from_entry({"teacher_reference": "hold"}).teacher_reference == "hold"
    assert DistillationConfig().full_braking_margin == 0.0
    assert DistillationConfig().teacher_slip_prediction == 0.0
    entry = yaml.safe_load("{teacher_slip_prediction: 1}")  # a YAML int
    assert DistillationConfig.from_entry(entry).teacher_slip_prediction == 1
    entry = yaml.safe_load("{full_braking_margin: .inf}")  # as a hyperparameter file writes it
    assert DistillationConfig.from_entry(entry).full_braking_margin == math.inf


def test_final_learning_rate_anneals_a_fit(monkeypatch):
    """``final_learning_rate``: each fit's Adam steps start at ``learning_rate`` and fall along
    a cosine to ``final_learning_rate`` at the last mini-batch; without it the rate stays."""
    rates: list[float] = []
    original = torch.optim.Adam.step

    def recording_step(self, *args, **kwargs):
        rates.append(self.param_groups[0]["lr"])
        return original(self, *args, **kwargs)

    monkeypatch.setattr(torch.optim.Adam, "step", recording_step)
    x = np.ones((10, 1), dtype=np.float32)
    y = 2.0 * x
    for final in (1e-4, None):
        rates.clear()
        weight = torch.nn.Parameter(torch.zeros(1))
        config = DistillationConfig(
            epochs=3, batch_size=4, learning_rate=1e-2, final_learning_rate=final
        )
        _least_squares([weight], lambda t, w=weight: t * w, x, y, config, seed=0)
        assert len(rates) == 9  # 3 epochs of 3 mini-batches
        assert rates[0] == pytest.approx(1e-2)
        if final is None:
            assert rates == [pytest.approx(1e-2)] * 9
        else:
            assert rates[-1] == pytest.approx(1e-4)
            assert all(a > b for a, b in itertools.pairwise(rates))


def test_weights_decide_what_the_fit_matches():
    """Weighted least squares: two samples of the same input with targets 1 and 3 are fitted
    at their mean without weights, at the one that carries all the weight with weights."""
    x = np.ones((2, 1), dtype=np.float32)
    y = np.array([[1.0], [3.0]], dtype=np.float32)
    config = DistillationConfig(epochs=300, batch_size=2, learning_rate=0.05)
    fitted = {}
    for name, weights in (("none", None), ("first", np.array([2.0, 0.0], dtype=np.float32))):
        weight = torch.nn.Parameter(torch.zeros(1))
        _least_squares([weight], lambda t, w=weight: t * w, x, y, config, 0, weights)
        fitted[name] = float(weight.detach()[0])
    assert fitted["none"] == pytest.approx(2.0, abs=0.01)
    assert fitted["first"] == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize("frames", [1, 4])
def test_the_stacks_are_those_of_vec_frame_stack(frames):
    """The distillation's stacks of 3 envs' observations, a stop starting now and then, are
    SB3's (``VecFrameStack``'s ``StackedObservations``) to the bit."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env.stacked_observations import StackedObservations

    from agents.distillation import _Stacks

    n, width = 3, 2
    rng = np.random.default_rng(0)
    space = gym.spaces.Box(-10.0, 10.0, (width,), dtype=np.float32)
    reference = StackedObservations(n, frames, space)
    stacks = _Stacks(n, width, frames)
    obs = rng.normal(size=(n, width)).astype(np.float32)
    expected = reference.reset(obs)
    for i in range(n):
        stacks.start(i, obs[i])
    np.testing.assert_array_equal(stacks.data, expected)
    for _ in range(12):
        obs = rng.normal(size=(n, width)).astype(np.float32)
        starts = rng.random(n) < 0.3
        infos = [{"terminal_observation": o} if s else {} for o, s in zip(obs, starts, strict=True)]
        expected, _ = reference.update(obs, starts, infos)
        stacks.push(obs, starts)
        np.testing.assert_array_equal(stacks.data, expected)


def test_label_error_past_full_braking():
    """``full_braking_margin`` m: at a label of +1 a prediction in [1, 1 + m] has no error,
    one above counts from 1 + m, one below as before; a label of −1 and inside labels keep
    the plain difference; m = 0 is the plain difference everywhere."""
    prediction = torch.tensor([0.9, 1.0, 1.04, 1.2, -0.9, -1.2, 0.7, 1.2])
    label = torch.tensor([1.0, 1.0, 1.0, 1.0, -1.0, -1.0, 0.5, 0.5])
    expected = [-0.1, 0.0, 0.0, 0.15, 0.1, -0.2, 0.2, 0.7]
    assert _label_error(prediction, label, 0.05).tolist() == pytest.approx(expected, abs=1e-6)
    unbounded = [-0.1, 0.0, 0.0, 0.0, 0.1, -0.2, 0.2, 0.7]
    assert _label_error(prediction, label, math.inf).tolist() == pytest.approx(unbounded, abs=1e-6)
    assert torch.equal(_label_error(prediction, label), prediction - label)


def test_label_error_with_a_margin_per_sample():
    """One margin per sample (``hold_full_braking_margin``): each sample's error is the one
    with its own margin; a margin of 0 is the plain difference."""
    prediction = torch.tensor([1.2, 1.2, 1.2, 0.9, -1.2, 0.7])
    label = torch.tensor([1.0, 1.0, 1.0, 1.0, -1.0, 0.5])
    margins = torch.tensor([0.0, 0.05, 1.0, 1.0, 1.0, 1.0])
    expected = [0.2, 0.15, 0.0, -0.1, -0.2, 0.2]
    assert _label_error(prediction, label, margins).tolist() == pytest.approx(expected, abs=1e-6)
    for i, margin in enumerate(margins.tolist()):
        one = _label_error(prediction[i : i + 1], label[i : i + 1], margin)
        assert float(one) == pytest.approx(expected[i], abs=1e-6)
    unbounded = torch.full_like(margins, math.inf)
    assert _label_error(prediction, label, unbounded).tolist() == pytest.approx(
        [0.0, 0.0, 0.0, -0.1, -0.2, 0.2], abs=1e-6
    )


@pytest.mark.parametrize("margin", [0.0, 1.0, math.inf])
def test_a_margin_per_sample_fits_as_the_same_margin_for_all(margin):
    """Through the fit, one margin per sample, all equal, gives the fit of that margin as a
    number, bit for bit (so the margins line up with the samples: (N, 1), not broadcast)."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=(600, 3)).astype(np.float32)
    y = np.where(rng.random((600, 1)) < 0.4, 1.0, rng.uniform(-1.0, 1.0, (600, 1)))
    y = y.astype(np.float32)
    config = DistillationConfig(epochs=2, batch_size=64)

    def fit(full_braking_margin):
        torch.manual_seed(0)
        net = torch.nn.Linear(3, 1)
        with torch.no_grad():
            net.bias.fill_(1.2)  # means past full braking, where the margin acts
        loss = _least_squares(
            list(net.parameters()), net, x, y, config, 0, full_braking_margin=full_braking_margin
        )
        return loss, [p.detach().clone() for p in net.parameters()]

    number = fit(margin)
    per_sample = fit(np.full(len(x), margin, dtype=np.float32))
    assert per_sample[0] == number[0]
    assert all(torch.equal(a, b) for a, b in zip(per_sample[1], number[1], strict=True))
    if margin != 0.0:
        assert fit(0.0)[0] != number[0]  # the margin changes the fit


def test_a_full_braking_margin_lets_the_fit_past_a_saturated_label():
    """A line fitted to labels 0, 1, 1 at inputs 0, 1, 2 (the teacher brakes fully at the
    last two): the two-sided squared error leaves it inside the bound at the first saturated
    input (2/3 instead of 1), as a policy that brakes at 0.98 where its teacher brakes fully;
    with an infinite margin it passes through the first two labels and past the bound at the
    third (met there). Labels of 0, −1, −1 and labels inside the bounds are fitted as
    before."""
    x = np.array([[0.0], [1.0], [2.0]], dtype=np.float32)
    config = DistillationConfig(epochs=2000, batch_size=3, learning_rate=0.05)

    def fitted(y: np.ndarray, margin: float) -> np.ndarray:
        slope, offset = torch.nn.Parameter(torch.zeros(1)), torch.nn.Parameter(torch.zeros(1))
        _least_squares(
            [slope, offset],
            lambda t: t * slope + offset,
            x,
            y,
            config,
            0,
            full_braking_margin=margin,
        )
        return x[:, 0] * float(slope.detach()[0]) + float(offset.detach()[0])

    top = np.array([[0.0], [1.0], [1.0]], dtype=np.float32)
    assert fitted(top, 0.0)[1] == pytest.approx(2.0 / 3.0, abs=0.01)  # slope 1/2, offset 1/6
    up = fitted(top, math.inf)
    assert up[:2] == pytest.approx([0.0, 1.0], abs=0.01) and up[2] > 1.5  # the third label met
    for y in (-top, np.array([[0.0], [0.5], [0.5]], dtype=np.float32)):
        assert fitted(y, math.inf) == pytest.approx(fitted(y, 0.0))


def test_the_full_braking_margin_reaches_the_actor_fit(monkeypatch):
    """``distill`` passes ``full_braking_margin`` to the actor's fit, not to the critic's."""
    seen: list[float] = []
    original = _least_squares
    signature = inspect.signature(original)

    def recording(*args, **kwargs):
        bound = signature.bind(*args, **kwargs)
        bound.apply_defaults()
        seen.append(bound.arguments["full_braking_margin"])
        return original(*args, **kwargs)

    monkeypatch.setattr("agents.distillation._least_squares", recording)
    venv = VecNormalize(qcar_gym.make_batched_vec_env(2, seed=0, **ENV))
    model = PPO("MlpPolicy", venv, policy_kwargs={"net_arch": [32, 32]}, device="cpu", seed=0)
    config = DistillationConfig(
        rounds=2, steps=1000, envs=2, epochs=1, batch_size=128, full_braking_margin=0.25
    )
    distill(model, ENV, config, normalizer=venv, seed=1, progress=False)
    # round 0 (the teacher drives): the actor's fit; round 1 (the student drives): the actor's,
    # then the critic's, fitted once a stop of the round has finished (seeded: the same stops)
    assert seen == [0.25, 0.25, 0.0]


def test_stop_weighting_weighs_each_stop_by_its_ideal_time(monkeypatch):
    """``weighting="stops"``: every recorded step carries 1/t_ideal of its stop (mean 1 over the
    data), constant within a stop, so a dry stop's steps weigh about ten times an icy one's."""
    import agents.distillation as distillation

    captured = []
    fit = distillation._fit

    def recording_fit(policy, x, y, config, seed, weights=None, margins=None):
        captured.append((len(x), weights))
        return fit(policy, x, y, config, seed, weights)

    monkeypatch.setattr(distillation, "_fit", recording_fit)
    venv = VecNormalize(qcar_gym.make_batched_vec_env(2, seed=0, **ENV))
    model = PPO("MlpPolicy", venv, policy_kwargs={"net_arch": [32, 32]}, device="cpu", seed=0)
    config = DistillationConfig(
        rounds=2, steps=3000, envs=4, epochs=2, batch_size=256, weighting="stops"
    )
    groups = ({"surface": "dry"}, {"surface": "ice"})  # envs 0, 2 dry; 1, 3 icy
    distill(model, ENV, config, normalizer=venv, groups=groups, seed=1, progress=False)
    samples, weights = captured[-1]
    assert weights is not None and weights.shape == (samples,) == (6000,)
    assert float(weights.mean()) == pytest.approx(1.0, rel=1e-5)
    per_env = weights.reshape(-1, 4)  # row: one step of the 4 envs
    dry, icy = per_env[:, 0::2], per_env[:, 1::2]
    assert float(dry.mean()) > 5.0 * float(icy.mean())
    first_dry = per_env[:, 0]
    changes = int(np.count_nonzero(np.diff(first_dry)))
    assert 1 <= changes <= len(first_dry) // 20  # new value at each new stop only


@pytest.mark.parametrize(
    ("reference", "hold_above", "prediction"),
    [("integral", None, 0.0), ("hold", None, 0.5), ("integral", 0.45, 0.25)],
)
def test_the_teacher_settings_reach_the_teachers(monkeypatch, reference, hold_above, prediction):
    """``teacher_reference`` builds every env's oracle with that reference (and with
    ``teacher_hold_above`` a hold oracle too), each with ``teacher_slip_prediction``."""
    import agents.distillation as distillation

    built = []

    class Recording(OracleSlipController):
        def __init__(self, env, torque_reference="integral", slip_prediction=0.0):
            super().__init__(env, torque_reference, slip_prediction)
            built.append((self.torque_reference, self.prediction_time))

    monkeypatch.setattr(distillation, "OracleSlipController", Recording)
    env_kwargs = {**ENV, "actuator_time_constant": 0.02}
    venv = VecNormalize(qcar_gym.make_batched_vec_env(2, seed=0, **env_kwargs))
    model = PPO("MlpPolicy", venv, policy_kwargs={"net_arch": [32, 32]}, device="cpu", seed=0)
    config = DistillationConfig(
        rounds=1,
        steps=400,
        envs=2,
        epochs=1,
        batch_size=128,
        teacher_reference=reference,
        teacher_hold_above=hold_above,
        teacher_slip_prediction=prediction,
    )
    distill(model, env_kwargs, config, normalizer=venv, seed=1, progress=False)
    time = pytest.approx(prediction * 0.02, rel=1e-12)
    expected = [(reference, time)] * 2 + ([("hold", time)] * 2 if hold_above else [])
    assert built == expected


def test_teacher_hold_above_labels_the_high_grip_stops_by_the_hold_oracle(monkeypatch):
    """``teacher_hold_above``: a step of a stop whose μ_peak is at or above it carries the hold
    oracle's label, every other step the PI's; only the stop's own oracle is asked, and it
    starts the stop afresh. The fake oracles label a step by ± the μ_peak of the stop they see
    (hold +, PI −); the threshold is wet's μ_peak exactly, so wet stops test the "at"."""
    import agents.distillation as distillation

    resets = {"integral": 0, "hold": 0}
    begun = {"integral": 0, "hold": 0}  # stops whose first step an oracle labelled

    class Signed(OracleSlipController):
        def reset(self):
            super().reset()
            resets[self.torque_reference] += 1

        def _act(self, obs):
            car = self._base.snapshot()
            begun[self.torque_reference] += car.time == 0.0
            held = car.episode.mu_peak >= threshold
            assert held == (self.torque_reference == "hold"), "asked for another's stop"
            sign = 1.0 if self.torque_reference == "hold" else -1.0
            return np.array([sign * car.episode.mu_peak], dtype=np.float32)

    captured, captured_margins = [], []

    def recording_fit(policy, x, y, config, seed, weights=None, margins=None):
        captured.append(y)
        captured_margins.append(margins)
        return 0.0

    wet = QuarterCarBrakeEnv(**{**ENV, "surface": "wet"})
    wet.reset(seed=0)
    threshold = wet.snapshot().episode.mu_peak
    monkeypatch.setattr(distillation, "OracleSlipController", Signed)
    monkeypatch.setattr(distillation, "_fit", recording_fit)
    venv = VecNormalize(qcar_gym.make_batched_vec_env(2, seed=0, **ENV))
    model = PPO("MlpPolicy", venv, policy_kwargs={"net_arch": [32, 32]}, device="cpu", seed=0)
    config = DistillationConfig(
        rounds=1,
        steps=4000,
        envs=4,
        epochs=1,
        batch_size=128,
        teacher_hold_above=threshold,
        full_braking_margin=0.25,
        hold_full_braking_margin=1.0,
    )
    groups = [{"surface": s} for s in ("wet", "dry", "snow", "random")]
    distill(model, ENV, config, normalizer=venv, groups=groups, seed=1, progress=False)
    labels = captured[-1][:, 0].reshape(-1, 4)  # row: one step of the 4 envs
    # hold_full_braking_margin: each step's margin is that of the oracle that labelled it
    step_margins = captured_margins[-1].reshape(-1, 4)
    np.testing.assert_array_equal(step_margins, np.where(labels > 0, 1.0, 0.25))
    assert (labels[:, 3] > 0).any() and (labels[:, 3] < 0).any()  # both oracles in one env
    assert np.all(labels[:, 0] == np.float32(threshold))  # wet: at the threshold, hold
    held = labels > 0
    np.testing.assert_array_equal(held, np.abs(labels) >= np.float32(threshold))
    assert held[:, 1].all() and not held[:, 2].any()  # dry: hold; snow: PI
    assert len(np.unique(labels[:, 3])) > 1  # random: each stop labelled by its own μ_peak
    # every oracle is reset once when built (4 envs) and once at the start of each stop it
    # labels, the stops after the first ones too
    assert begun["hold"] > 4 and begun["integral"] > 4
    assert resets == {reference: 4 + count for reference, count in begun.items()}


def test_the_shipped_files_choose_their_teachers():
    """ppo.yml distils the stateless oracle with a label of full braking met by any mean in
    [1, 2], ppo_sensors.yml that oracle on dry and wet and the PI on snow and ice, with the
    squared error at full braking (README: why)."""
    from agents.training import HYPERPARAMS_DIR

    def teacher(name: str) -> tuple[str, float | None, float]:
        entry = yaml.safe_load((HYPERPARAMS_DIR / name).read_text())["qcar-gym"]["distill"]
        config = DistillationConfig.from_entry(entry)
        return config.teacher_reference, config.teacher_hold_above, config.full_braking_margin

    assert teacher("ppo.yml") == ("hold", None, 1.0)
    assert teacher("ppo_sensors.yml") == ("integral", 0.45, 0.0)


def test_the_envs_must_divide_into_the_randomized_groups(tmp_path):
    """With fewer distillation envs than groups (or a share that does not divide), some groups
    would record no stops: refused by distill() and by a run's config before any file."""
    from agents.experiment.config import RunConfig

    DistillationConfig(envs=32).check_groups(32)
    DistillationConfig(envs=32).check_groups(16)
    with pytest.raises(ValueError, match="envs = 16 do not divide into the 32 groups"):
        DistillationConfig(envs=16).check_groups(32)
    with pytest.raises(ValueError, match="use a multiple of 3"):
        distill(None, {}, DistillationConfig(envs=4), groups=({}, {}, {}))
    entry = {"n_envs": 4, "n_timesteps": 1000, "env_kwargs": {"control_period": 0.01}}
    randomize = {"road": ["flat", "iso_b"], "sensor_noise": [0, 0.01]}
    extras = {"distill": {"envs": 2}, "randomize": randomize}
    path = tmp_path / "groups.yml"
    path.write_text(yaml.safe_dump({qcar_gym.ENV_ID: entry, "qcar-gym": extras}))
    with pytest.raises(ValueError, match="envs = 2 do not divide into the 4 groups"):
        RunConfig.from_options(algo="ppo", hyperparams=path, out=tmp_path / "run")
    assert not (tmp_path / "run").exists()
