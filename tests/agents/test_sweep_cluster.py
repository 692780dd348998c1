"""sweep.py --address on a real two-node Ray cluster started on this machine
(``ray.cluster_utils.Cluster``: a head and a worker node of 1 CPU each, every process of which
the cluster stops afterwards): the trials run on both nodes, and a trial whose node dies is
retried on the other."""

from __future__ import annotations

import csv
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

import sweep

pytestmark = pytest.mark.slow
ray = pytest.importorskip("ray")
from ray.cluster_utils import Cluster  # noqa: E402

#: A tiny plain PPO entry without a ``qcar-gym`` warm start (a trial of the shipped ppo.yml would
#: distil the oracle for minutes before PPO).
BASE = """\
QuarterCarBrake-v0:
  policy: MlpPolicy
  n_envs: 4
  n_steps: 128
  batch_size: 256
  n_epochs: 1
  learning_rate: lin_3e-4
  normalize: {norm_obs: true, norm_reward: true}
  policy_kwargs: {net_arch: [16]}
  env_kwargs: {control_period: 0.01}
"""
SPACE = """\
QuarterCarBrake-v0:
  gamma: {uniform: [0.95, 0.99]}
"""


@pytest.fixture
def two_nodes() -> Iterator[Cluster]:
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        yield cluster
    finally:
        cluster.shutdown()


def _options(folder: Path, address: str) -> list[str]:
    base, space = folder / "base.yml", folder / "space.yml"
    base.write_text(BASE)
    space.write_text(SPACE)
    return ["--hyperparams", str(base), "--space", str(space), "--address", address]


def _results(out: Path) -> list[dict[str, str]]:
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_the_trials_run_on_both_nodes_of_the_cluster(two_nodes, tmp_path):
    out = tmp_path / "out"
    options = [*_options(tmp_path, two_nodes.address), "--trials", "2", "--search", "random"]
    tiny = ["--timesteps", "1024", "--eval-freq", "512", "--no-progress", "--out", str(out)]
    assert sweep.main([*options, *tiny]) == 0
    rows = _results(out)
    assert [row["status"] for row in rows] == ["finished", "finished"]
    nodes = {node.node_id for node in two_nodes.list_all_nodes()}
    assert len(nodes) == 2
    assert {row["node"] for row in rows} == nodes, "one trial on each 1-CPU node"
    assert not ray.is_initialized(), "sweep.py disconnected from the cluster"
    assert two_nodes.remaining_processes_alive(), "the cluster itself is left running"


def test_a_trial_whose_node_dies_is_retried_on_the_other_node(two_nodes, tmp_path):
    from agents.sweep import SweepSettings
    from agents.sweep.runner import run_sweep
    from agents.sweep.trainable import train_trial

    (worker,) = two_nodes.worker_nodes
    head = two_nodes.head_node.node_id
    starts = tmp_path / "starts"
    starts.mkdir()

    def noting_its_node(config, settings):  # pickled by value: a local function
        trial = ray.tune.get_context().get_trial_id()
        with open(starts / trial, "a") as f:
            f.write(ray.get_runtime_context().get_node_id() + "\n")
        train_trial(config, settings)

    killed: list[str] = []

    def kill_the_worker_once_a_trial_runs_there() -> None:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and not killed:
            for marker in starts.iterdir():
                if worker.node_id in marker.read_text():
                    two_nodes.remove_node(worker, allow_graceful=False)
                    killed.append(marker.name)
                    break
            time.sleep(0.05)

    base, space = (tmp_path / "base.yml", tmp_path / "space.yml")
    base.write_text(BASE)
    space.write_text(SPACE)
    settings = SweepSettings.from_options(
        hyperparams=base,
        space=space,
        trials=2,
        search="random",
        timesteps=2048,
        eval_freq=1024,
        max_failures=1,
    )
    killer = threading.Thread(target=kill_the_worker_once_a_trial_runs_there)
    killer.start()
    try:
        outcome = run_sweep(
            settings,
            tmp_path / "out",
            address=two_nodes.address,
            show_progress=False,
            trainable=noting_its_node,
        )
    finally:
        killed.append("")  # stops the killer if nothing ran on the worker
        killer.join()
    assert killed[0], "a trial ran on the worker node"
    rows = {row.trial: row for row in outcome.rows}
    assert [row.status for row in rows.values()] == ["finished", "finished"]
    retried = rows[killed[0]]
    assert retried.node == head, "the retry ran on the node that is left"
    assert (starts / killed[0]).read_text().split() == [worker.node_id, head]
