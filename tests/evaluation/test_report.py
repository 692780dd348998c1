"""The written files (names, columns, keys), the Markdown table and the terminal tables."""

from __future__ import annotations

import csv
import json
import math

import pytest

from qcar_gym.evaluation import OUTPUT_FILES
from qcar_gym.evaluation.report import markdown_table, print_tables
from qcar_gym.evaluation.summary import SUMMARY_KEYS

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
EPISODE_COLUMNS = ["controller", "surface", "v0_kmh", "road", "episode", "seed", *SUMMARY_KEYS]


@pytest.fixture(scope="module")
def written(tiny_result, tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "nested" / "eval"
    paths = tiny_result.write(out, model="runs/ppo")
    return out, paths


def test_write_creates_the_folder_and_exactly_the_output_files(written):
    out, paths = written
    tables = "episodes.csv summary.csv summary.json summary.md r13h.json"
    assert (*tables.split(), "stopping_distance.png", "time_histories.png") == OUTPUT_FILES
    assert paths == [out / name for name in OUTPUT_FILES]
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)  # no temporary files
    for name in ("stopping_distance.png", "time_histories.png"):
        assert (out / name).read_bytes()[:8] == PNG_SIGNATURE, name


def test_episodes_csv_has_one_row_per_stop(written, tiny_result):
    rows = list(csv.DictReader((written[0] / "episodes.csv").open()))
    assert list(rows[0]) == EPISODE_COLUMNS
    assert [r["controller"] for r in rows] == ["locked", "oracle"]
    assert float(rows[1]["stopping_distance"]) == tiny_result.rows[1]["stopping_distance"]
    summary = list(csv.DictReader((written[0] / "summary.csv").open()))
    assert list(summary[0]) == ["surface", "controller", "episodes", *SUMMARY_KEYS]


def test_summary_json_records_the_grid_the_model_and_the_means(written, tiny_result):
    document = json.loads((written[0] / "summary.json").read_text())
    assert list(document) == [
        "grid",
        "episodes",
        "seed",
        "model",
        "conditions",
        "controllers",
        "summary",
        "statistics",
        "robustness",
    ]
    assert list(document["controllers"]) == ["locked", "oracle"]
    for spec in tiny_result.controllers:
        assert document["controllers"][spec.name] == {
            "label": spec.label,
            "env_kwargs": json.loads(json.dumps(dict(spec.env_kwargs))),
        }
    assert document["grid"] == {
        "controllers": ["locked", "oracle"],
        "surfaces": ["dry"],
        "speeds": [80.0],
        "roads": ["flat"],
    }
    assert (document["episodes"], document["seed"], document["model"]) == (1, 1000, "runs/ppo")
    assert document["summary"] == tiny_result.summary


def test_r13h_json_holds_epsilon_and_both_jump_tests(written, tiny_result):
    r13h = json.loads((written[0] / "r13h.json").read_text())
    assert r13h == tiny_result.r13h
    assert list(r13h["oracle"]["mu_jump"]["high_to_low"]) == [
        "jump_time",
        "longest_lock_after_jump",
        "pass",
    ]
    assert list(r13h["oracle"]["mu_jump"]["low_to_high"]) == [
        "jump_time",
        "deceleration_before",
        "deceleration_after",
        "pass",
    ]


def test_the_markdown_table_has_a_row_per_surface_and_controller(written, tiny_result):
    text = (written[0] / "summary.md").read_text()
    assert text == markdown_table(tiny_result)
    lines = text.splitlines()
    assert lines[0] == (
        "| surface | controller | d / d_ideal | stopping distance [m] | ε | RMS λ error "
        "| locked [s] |"
    )
    assert lines[1] == "|---|---|---|---|---|---|---|"
    locked = tiny_result.summary[0]
    assert lines[2] == (
        f"| dry | locked wheel | {locked['distance_ratio']:.3f} "
        f"| {locked['stopping_distance']:.1f} | {locked['adhesion_utilisation']:.3f} "
        f"| {locked['rms_slip_error']:.3f} | {locked['time_locked']:.2f} |"
    )
    assert lines[3].startswith("| dry | slip oracle | ")
    # then the statistics table under its heading (no robustness table: it was not run)
    assert lines[4] == "" and lines[5].startswith("**d/d_ideal over all stops")
    assert lines[7].startswith("| controller | mean [95 % CI] | IQM [95 % CI] |")
    assert len(lines) == 11 and "Robustness" not in text


def test_the_terminal_tables_show_labels_and_verdicts(tiny_result, capsys):
    print_tables(tiny_result, plain=True)
    text = capsys.readouterr().out
    assert "Emergency stops: mean per surface" in text and "UN R13-H style checks" in text
    checks = text[text.index("UN R13-H style checks") :]
    locked_check = next(line for line in checks.splitlines() if line.startswith("locked wheel  "))
    assert "FAIL (longest lock" in locked_check
    epsilon = tiny_result.r13h["locked"]["epsilon"]["dry"]
    assert f"PASS (dry {epsilon:.2f})" in locked_check
    assert math.isfinite(epsilon)
