"""qcar_gym.evaluation.robustness, the statistics of a result and evaluating under conditions."""

from __future__ import annotations

import json

import pytest

from agents.comparison import default_controllers
from qcar_gym.evaluation import EvaluationGrid, evaluate
from qcar_gym.evaluation.robustness import (
    CONDITIONS,
    Condition,
    robustness,
    robustness_cells,
    robustness_grid,
)

GRID = EvaluationGrid(surfaces=("snow",), speeds_kmh=(60.0,), roads=("flat",), episodes=1)
NOISY = Condition(0.03, 0.01)


@pytest.fixture(scope="module")
def table():
    specs = default_controllers(["locked", "rule_based"])
    return robustness(specs, GRID, (Condition(0.0, 0.0), NOISY), progress=False)


def test_the_table_covers_noise_and_lag_for_every_controller():
    assert {(c.sensor_noise, c.actuator_time_constant) for c in CONDITIONS} == {
        (n, t) for n in (0.0, 0.01, 0.03) for t in (0.0, 0.01, 0.03)
    }


def test_its_grid_is_apart_from_the_evaluation_grid():
    grid = EvaluationGrid()
    own = robustness_grid(grid)
    assert own.surfaces == grid.surfaces and own.roads == grid.roads
    assert not set(own.speeds_kmh) & set(grid.speeds_kmh)
    assert own.seed >= grid.seed + grid.episodes


def test_one_row_per_controller_and_condition(table):
    assert [(r["controller"], r["sensor_noise"], r["actuator_time_constant"]) for r in table] == [
        ("locked", 0.0, 0.0),
        ("locked", 0.03, 0.01),
        ("rule_based", 0.0, 0.0),
        ("rule_based", 0.03, 0.01),
    ]
    locked, rule = table[0], table[2]
    assert locked["worse_than_locked"] == 0 and rule["worse_than_locked"] == 0
    assert 1.2 < locked["distance_ratio"] < 1.45  # a locked wheel on snow
    assert rule["distance_ratio"] < 1.1 < locked["distance_ratio"]
    # the conditions reach the env: the noisy lagged rule-based stop is another stop
    assert table[3]["distance_ratio"] != rule["distance_ratio"]


def test_the_table_text_names_the_conditions(table):
    columns, rows = robustness_cells(table, {"locked": "locked wheel", "rule_based": "rule"})
    assert columns == ["controller", "noise 0 / lag 0 ms", "noise 0.03 / lag 10 ms"]
    assert [row[0] for row in rows] == ["locked wheel", "rule"]
    assert rows[1][1] == f"{table[2]['distance_ratio']:.3f}"


def test_an_evaluation_under_conditions_writes_statistics_and_robustness(tmp_path, monkeypatch):
    import qcar_gym.evaluation.runner as runner

    monkeypatch.setattr(
        runner,
        "run_robustness",
        lambda specs, grid, progress: robustness(specs, grid, (NOISY,), progress=progress),
    )
    specs = default_controllers(["locked", "oracle"])
    result = evaluate(
        specs, GRID, progress=False, conditions={"sensor_noise": 0.01}, robustness=True
    )
    assert all(spec.env_kwargs["sensor_noise"] == 0.01 for spec in result.controllers)
    assert set(result.statistics) == {"locked", "oracle"}
    oracle = result.statistics["oracle"]
    assert oracle["better_cells"] == {"locked": 1.0}
    assert oracle["mean"]["ci_low"] <= oracle["mean"]["value"] <= oracle["mean"]["ci_high"]
    result.write(tmp_path)
    document = json.loads((tmp_path / "summary.json").read_text())
    assert document["conditions"] == {"sensor_noise": 0.01}
    assert document["statistics"]["locked"]["worst"] > 1.2
    assert [r["controller"] for r in document["robustness"]] == ["locked", "oracle"]
    markdown = (tmp_path / "summary.md").read_text()
    assert "stratified-bootstrap" in markdown and "noise 0.03 / lag 10 ms" in markdown
