"""Gymnasium's native vector API: the compiled vector env equals N single envs to the bit."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import qcar_gym
from qcar_gym.vector import QuarterCarBrakeVectorEnv
from qcar_gym.vector.cars import CarBatch, KernelChoice

#: Short, varied episodes: stops and truncations within a few hundred steps.
SHORT = {"v0": (3.0, 12.0), "surface": "random", "road": "iso_a", "control_period": 0.01}


def _assert_same(ours, theirs, where: str) -> None:
    if isinstance(theirs, tuple):
        assert len(ours) == len(theirs), where
        for k, (a, b) in enumerate(zip(ours, theirs, strict=True)):
            _assert_same(a, b, f"{where}[{k}]")
    elif isinstance(theirs, dict):
        assert set(ours) == set(theirs), f"{where}: keys {sorted(ours)} != {sorted(theirs)}"
        for key in theirs:
            _assert_same(ours[key], theirs[key], f"{where}[{key}]")
    elif isinstance(theirs, np.ndarray) and theirs.dtype == object:
        for a, b in zip(ours, theirs, strict=True):
            assert (a is None) == (b is None), where
            if b is not None:
                np.testing.assert_array_equal(a, b, err_msg=where)
    else:
        np.testing.assert_array_equal(ours, theirs, err_msg=where)
        assert np.asarray(ours).dtype == np.asarray(theirs).dtype, where


def _compare(mode: AutoresetMode, steps: int, **kwargs) -> int:
    n = 5
    ours = gym.make_vec(
        qcar_gym.ENV_ID, n, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kwargs
    )
    sync = gym.make_vec(
        qcar_gym.ENV_ID, n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode},
        **kwargs,
    )  # fmt: skip
    assert isinstance(ours.unwrapped, QuarterCarBrakeVectorEnv)
    assert ours.metadata["autoreset_mode"] == mode
    a, b = ours.reset(seed=11), sync.reset(seed=11)
    _assert_same(a, b, "reset")
    rng = np.random.default_rng(0)
    ends = 0
    for k in range(steps):
        actions = rng.uniform(-1.0, 1.0, (n, 1)).astype(np.float32)
        a, b = ours.step(actions), sync.step(actions)
        _assert_same(a, b, f"step {k}")
        ends += int(np.sum(a[2] | a[3]))
    return ends


def test_next_step_autoreset_equals_sync_vector_env():
    ends = _compare(AutoresetMode.NEXT_STEP, 400, max_episode_time=2.0, **SHORT)
    assert ends >= 5  # episode ends (stops and truncations) were part of the comparison


def test_same_step_autoreset_equals_sync_vector_env():
    ends = _compare(AutoresetMode.SAME_STEP, 300, max_episode_time=2.0, **SHORT)
    assert ends >= 5


def test_sensor_noise_and_actuator_equal_sync():
    kwargs = {**SHORT, "observation": "sensors", "sensor_noise": 0.01}
    assert _compare(AutoresetMode.NEXT_STEP, 120, actuator_time_constant=0.02, **kwargs) >= 1


def test_reset_mask_resets_only_the_masked_cars():
    env = QuarterCarBrakeVectorEnv(3, surface="dry", road="flat", v0=20.0)
    first, _ = env.reset(seed=0)
    for _ in range(5):
        moved, *_ = env.step(np.ones((3, 1), np.float32))
    mask = np.array([True, False, True])
    obs, info = env.reset(seed=0, options={"reset_mask": mask})
    np.testing.assert_array_equal(obs[mask], first[mask])
    np.testing.assert_array_equal(obs[~mask], moved[~mask])
    assert info["_slip"].tolist() == mask.tolist()
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": np.zeros(3, dtype=bool)})


def test_rgb_array_frames_per_car_in_both_vector_apis():
    env = QuarterCarBrakeVectorEnv(2, render_mode="rgb_array", surface="dry", road="flat")
    env.reset(seed=0)
    frames = env.render()
    assert len(frames) == 2 and frames[0].shape == (400, 600, 3) and frames[0].dtype == np.uint8
    venv = qcar_gym.make_batched_vec_env(2, seed=0, render_mode="rgb_array", surface="wet")
    venv.reset()
    images = venv.get_images()
    assert len(images) == 2 and images[1].shape == (400, 600, 3)
    assert venv.render().ndim == 3  # SB3 tiles the frames into one image


def test_video_recorder_on_the_batched_env(tmp_path):
    pytest.importorskip("moviepy", reason="VecVideoRecorder writes through moviepy")
    from stable_baselines3.common.vec_env import VecVideoRecorder

    venv = qcar_gym.make_batched_vec_env(2, seed=0, render_mode="rgb_array", **SHORT)
    recorder = VecVideoRecorder(venv, str(tmp_path), lambda step: step == 0, video_length=5)
    recorder.reset()
    for _ in range(6):
        recorder.step(np.zeros((2, 1), np.float32))
    recorder.close()
    assert list(tmp_path.glob("*.mp4")) or list(tmp_path.glob("*.json"))


def test_bad_vector_arguments():
    with pytest.raises(ValueError, match="DISABLED is not supported"):
        QuarterCarBrakeVectorEnv(2, autoreset_mode=AutoresetMode.DISABLED)
    with pytest.raises(ValueError, match=r"render_mode = 'human'; allowed"):
        QuarterCarBrakeVectorEnv(2, render_mode="human")
    with pytest.raises(ValueError, match=r"num_envs = 0 must be a positive integer"):
        QuarterCarBrakeVectorEnv(0)
    with pytest.raises(ValueError, match=r"kernel = 'gpu'; allowed"):
        QuarterCarBrakeVectorEnv(2, kernel="gpu")
    env = QuarterCarBrakeVectorEnv(2)
    with pytest.raises(ValueError, match="3 seeds given for num_envs = 2"):
        env.reset(seed=[1, 2, 3])


def test_cars_on_one_road_share_its_table():
    setup = QuarterCarBrakeVectorEnv(1, road="iso_b", road_seed=7).setup
    batch = CarBatch(setup, 40)
    for i in range(40):
        batch.seed(i, i)
        batch.start(i)
    assert batch.roads.rows_in_use == 1
    assert batch.roads.tables.shape[0] <= 2
    per_car = (batch.memory_bytes - batch.roads.tables.nbytes) / 40
    assert per_car < 16 * 1024


@pytest.mark.parametrize("mode", ["serial", "parallel", "auto"])
def test_every_kernel_gives_the_same_cars(mode):
    kwargs = {"surface": "random", "road": "iso_a", "v0": (10.0, 30.0)}
    reference = qcar_gym.make_batched_vec_env(20, seed=3, kernel="serial", **kwargs)
    other = qcar_gym.make_batched_vec_env(20, seed=3, kernel=mode, **kwargs)
    np.testing.assert_array_equal(reference.reset(), other.reset())
    actions = np.random.default_rng(1).uniform(-1, 1, (60, 20, 1)).astype(np.float32)
    for action in actions:
        a, b = reference.step(action), other.step(action)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])


def test_auto_kernel_measures_both_and_keeps_the_faster():
    choice = KernelChoice("auto", 64)
    calls = []
    choice._kernels = {
        "serial": lambda *a: calls.append("serial"),
        "parallel": lambda *a: (calls.append("parallel"), sum(range(20000))),
    }
    trial = 2 * (KernelChoice.WARM_UP + KernelChoice.TRIAL)
    for _ in range(trial + 10):
        choice.run()
    assert calls[:trial].count("serial") == KernelChoice.TRIAL + KernelChoice.WARM_UP
    assert choice.current == "serial" and calls[-10:] == ["serial"] * 10
    assert KernelChoice("auto", 4).mode == "serial"  # small batches: always serial


def test_road_pool_bounds_the_road_tables():
    venv = qcar_gym.make_batched_vec_env(64, seed=0, road="iso_a", road_pool=4, v0=5.0)
    venv.reset()
    batch = venv.vector.batch
    assert batch.roads.rows_in_use <= 4
    assert {e.road_seed for e in batch.episodes} <= set(range(4))
    # the same cars as single envs with the same pool
    single = gym.make(qcar_gym.ENV_ID, road="iso_a", road_pool=4, v0=5.0)
    obs, _ = single.reset(seed=5)
    np.testing.assert_array_equal(obs, batch.obs[5])
    with pytest.raises(ValueError, match=r"road_pool = 0 must be None or a positive integer"):
        qcar_gym.make_batched_vec_env(2, road_pool=0)


def test_cars_keep_no_road_of_their_own_beyond_the_shared_tables():
    venv = qcar_gym.make_batched_vec_env(6, seed=0, road="iso_b", v0=10.0)  # six random roads
    venv.reset()
    batch = venv.vector.batch
    assert all(a.road.size == 0 for a in batch.arrays)
    assert batch.roads.rows_in_use == 6
    # the snapshot still shows each car its own road, bit for bit as the single env has it
    single = gym.make(qcar_gym.ENV_ID, road="iso_b", v0=10.0)
    single.reset(seed=4)
    np.testing.assert_array_equal(
        batch.snapshot(4).episode.road_table, single.unwrapped.snapshot().episode.road_table
    )


def test_log_action_mapping_and_wide_surfaces_equal_sync():
    kwargs = {**SHORT, "surface": "random_wide", "action_mapping": "log"}
    assert _compare(AutoresetMode.NEXT_STEP, 200, max_episode_time=2.0, **kwargs) >= 3


def test_the_parallel_kernel_on_one_thread_gives_the_same_cars():
    import numba

    reference = qcar_gym.make_batched_vec_env(20, seed=3, kernel="serial", road="iso_b")
    other = qcar_gym.make_batched_vec_env(20, seed=3, kernel="parallel", road="iso_b")
    reference.reset()
    other.reset()
    actions = np.random.default_rng(0).uniform(-1, 1, (60, 20, 1)).astype(np.float32)
    threads = numba.get_num_threads()
    try:
        for k, a in enumerate(actions):
            numba.set_num_threads(1 if k % 2 else threads)
            reference.step(a)
            other.step(a)
    finally:
        numba.set_num_threads(threads)
    np.testing.assert_array_equal(other.cars, reference.cars)


def test_a_work_array_short_of_numba_threads_is_refused():
    import numba

    venv = qcar_gym.make_batched_vec_env(20, seed=0, kernel="parallel")
    venv.reset()
    batch = venv.vector.batch
    if numba.get_num_threads() < 2:
        pytest.skip("needs two numba threads")
    batch.works = batch.works[:1]
    state = batch.cars.copy()
    with pytest.raises(ValueError, match=r"the work array has 1 rows for \d+ numba threads"):
        venv.step(np.zeros((20, 1), np.float32))
    np.testing.assert_array_equal(batch.cars, state)
