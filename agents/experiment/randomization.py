"""Domain randomisation of the training env: groups of cars with other sensor noise, lag, road.

The compiled batched env gives all its cars one configuration, so a randomised training env is
a :class:`GroupedVecEnv`: one batched env per combination of the randomised values, each with
an equal share of the cars, stepped one after the other and seen by SB3 as one ``VecEnv``.
A hyperparameter entry asks for it with ``randomize`` (a mapping of env argument to the list of
values; every combination is one group), e.g.::

    randomize:
      sensor_noise: [0.0, 0.01, 0.02, 0.03]
      actuator_time_constant: [0.005, 0.01, 0.02, 0.03]

gives 16 groups of ``n_envs / 16`` cars. Car i is seeded ``seed + i`` as in the plain batched env.
``road`` takes road names (``qcar_gym.envs.episode.ENV_ROADS``), e.g. ``road: [iso_a, iso_b]``.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from qcar_gym.envs.episode import ENV_ROADS

#: The env arguments a ``randomize`` entry may vary: what a real car's sensors and brake
#: hydraulics vary in, and the road class (the observation keeps its shape across their values).
RANDOMIZABLE = ("sensor_noise", "actuator_time_constant", "road")
#: Of those, the ones whose values are names, not numbers, and the names allowed.
NAMED: dict[str, tuple[str, ...]] = {"road": ENV_ROADS}


@dataclass(frozen=True)
class Randomization:
    """The randomised env arguments and their values (each a non-empty tuple)."""

    values: dict[str, tuple[float | str, ...]]

    @classmethod
    def from_entry(cls, entry: Any) -> Randomization | None:
        """The ``randomize`` value of a hyperparameter entry (None: no randomisation);
        ``ValueError`` naming a bad key or value."""
        if entry is None:
            return None
        if not isinstance(entry, Mapping) or not entry:
            raise ValueError(f"randomize = {entry!r} must be a mapping of env argument to values")
        values: dict[str, tuple[float | str, ...]] = {}
        for key, options in entry.items():
            if key not in RANDOMIZABLE:
                raise ValueError(
                    f"randomize: {key!r} cannot be randomised; allowed: {RANDOMIZABLE}"
                )
            if not isinstance(options, Sequence) or isinstance(options, str) or not options:
                raise ValueError(f"randomize: {key} = {options!r} must be a non-empty list")
            if key in NAMED:
                bad = [v for v in options if v not in NAMED[key]]
                if bad:
                    raise ValueError(
                        f"randomize: {key} = {list(options)} has {bad}; allowed: {list(NAMED[key])}"
                    )
                values[key] = tuple(str(v) for v in options)
                continue
            if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in options):
                raise ValueError(f"randomize: {key} = {list(options)} must be a list of numbers")
            values[key] = tuple(float(v) for v in options)
        lags = [float(t) for t in values.get("actuator_time_constant", ())]
        if lags and (0.0 in lags) and any(t > 0.0 for t in lags):
            raise ValueError(
                f"randomize: actuator_time_constant = {list(lags)} mixes 0 (no actuator) with "
                "lags > 0, whose observation has the actuator channel too; use a small lag "
                "such as 0.002 s instead of 0"
            )
        return cls(values)

    def groups(self) -> list[dict[str, float | str]]:
        """Every combination of the values, in order (the last key varies fastest)."""
        keys = list(self.values)
        return [
            dict(zip(keys, combo, strict=True))
            for combo in itertools.product(*self.values.values())
        ]

    def as_dict(self) -> dict[str, list[float | str]]:
        return {k: list(v) for k, v in self.values.items()}

    def check_env_kwargs(self, env_kwargs: Mapping[str, Any]) -> None:
        """``ValueError`` unless every group observes the channels of ``env_kwargs`` itself,
        the env the run validates and is evaluated in: a lag in every group but none in
        ``env_kwargs`` adds the actuator channel to the training observation only."""
        from agents.experiment.checks import check_env_kwargs

        nominal = check_env_kwargs(env_kwargs).layout
        for group in self.groups():
            layout = check_env_kwargs({**env_kwargs, **group}).layout
            if layout.names != nominal.names:
                advice = (
                    "give env_kwargs a nominal actuator_time_constant > 0 when randomize "
                    "varies the lag"
                    if layout.actuator
                    else "use lags > 0 in randomize when env_kwargs have one"
                )
                raise ValueError(
                    f"randomize group {group} observes {list(layout.names)}, but env_kwargs "
                    f"(the validation and evaluation env) observe {list(nominal.names)}: "
                    f"{advice}"
                )

    def group_size(self, n_envs: int) -> int:
        """Cars per group of ``n_envs``; ``ValueError`` unless they divide evenly."""
        groups = len(self.groups())
        if n_envs % groups:
            raise ValueError(
                f"n_envs = {n_envs} cars do not divide into the {groups} groups of randomize "
                f"{self.as_dict()}: use a multiple of {groups}"
            )
        return n_envs // groups


def check_randomized_entry(
    entry: Mapping[str, Any], n_envs: int, env_kwargs: Mapping[str, Any]
) -> Randomization | None:
    """The ``randomize`` of a hyperparameter entry, checked against the run before anything
    starts: ``n_envs`` cars divide into its groups, every group observes what ``env_kwargs``
    (the validation env) observe, and the ``distill`` envs divide into the groups;
    ``ValueError`` naming what does not hold."""
    from agents.distillation import DistillationConfig

    randomization = Randomization.from_entry(entry.get("randomize"))
    if randomization is None:
        return None
    randomization.group_size(n_envs)
    randomization.check_env_kwargs(env_kwargs)
    distillation = DistillationConfig.from_entry(entry.get("distill"))
    if distillation is not None:
        distillation.check_groups(len(randomization.groups()))
    return randomization


def randomized_batched_env(
    n_envs: int, seed: int, env_kwargs: Mapping[str, Any], randomization: Randomization
) -> GroupedVecEnv:
    """A :class:`GroupedVecEnv` of one batched env per group, ``n_envs`` cars in all;
    ``ValueError`` if they do not divide evenly or a group's arguments are invalid."""
    import qcar_gym

    groups = randomization.groups()
    size = randomization.group_size(n_envs)
    envs = [
        qcar_gym.make_batched_vec_env(size, seed=seed + g * size, **{**env_kwargs, **group})
        for g, group in enumerate(groups)
    ]
    return GroupedVecEnv(envs, groups)


class GroupedVecEnv(VecEnv):
    """Several VecEnvs with the same spaces as one: car indices run through them in order.

    ``groups[g]`` are the env arguments of ``envs[g]`` (``get_attr`` of those returns each car's
    own value).
    """

    def __init__(self, envs: Sequence[VecEnv], groups: Sequence[Mapping[str, Any]]):
        if not envs or len(envs) != len(groups):
            raise ValueError("GroupedVecEnv needs one group of arguments per env, at least one")
        first = envs[0]
        for g, env in enumerate(envs):
            if env.observation_space != first.observation_space:
                raise ValueError(
                    f"group {dict(groups[g])} has the observation space {env.observation_space},"
                    f" not {first.observation_space} of group {dict(groups[0])}"
                )
        self.envs = list(envs)
        self.groups = [dict(g) for g in groups]
        self.bounds = np.cumsum([0, *(env.num_envs for env in envs)])
        super().__init__(int(self.bounds[-1]), first.observation_space, first.action_space)

    def _parts(self) -> list[tuple[VecEnv, slice]]:
        return [
            (env, slice(int(self.bounds[g]), int(self.bounds[g + 1])))
            for g, env in enumerate(self.envs)
        ]

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        for env, part in self._parts():
            env.seed(None if seed is None else seed + part.start)
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        for env, part in self._parts():
            env.set_options(options[part] if isinstance(options, list) else options)

    def reset(self) -> np.ndarray:
        observations = []
        for env, part in self._parts():
            observations.append(env.reset())
            self.reset_infos[part] = env.reset_infos
        return np.concatenate(observations)

    def step_async(self, actions: np.ndarray) -> None:
        for env, part in self._parts():
            env.step_async(actions[part])

    def step_wait(self):
        obs, rewards, dones, infos = [], [], [], []
        for env, part in self._parts():
            o, r, d, i = env.step_wait()
            obs.append(o)
            rewards.append(r)
            dones.append(d)
            infos += list(i)
            self.reset_infos[part] = env.reset_infos
        return np.concatenate(obs), np.concatenate(rewards), np.concatenate(dones), infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)

    def _owner(self, i: int) -> tuple[VecEnv, int]:
        g = int(np.searchsorted(self.bounds, i, side="right")) - 1
        return self.envs[g], i - int(self.bounds[g])

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        result = []
        for i in self._indices(indices):
            env, j = self._owner(i)
            result += env.get_attr(attr_name, [j])
        return result

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        for i in self._indices(indices):
            env, j = self._owner(i)
            env.set_attr(attr_name, value, [j])

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any):
        result = []
        for i in self._indices(indices):
            env, j = self._owner(i)
            result += env.env_method(method_name, *args, indices=[j], **kwargs)
        return result

    def env_is_wrapped(self, wrapper_class: Any, indices: Any = None) -> list[bool]:
        result = []
        for i in self._indices(indices):
            env, j = self._owner(i)
            result += env.env_is_wrapped(wrapper_class, [j])
        return result

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [image for env in self.envs for image in env.get_images()]
