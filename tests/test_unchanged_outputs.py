"""Outputs written again only when what they show changed (tasks/unchanged_outputs.py)."""

from __future__ import annotations

import pandas as pd

from codesign_cli.app import main
from tasks.unchanged_outputs import outputs_are_current, outputs_key, record_outputs


def test_the_key_follows_the_inputs_content():
    table = pd.DataFrame({"a": [1, 2], "b": [0.5, 0.25]})
    assert outputs_key(table, "mrta") == outputs_key(table.copy(), "mrta")
    assert outputs_key(table, "mrta") != outputs_key(table, "srta")
    assert outputs_key(table) != outputs_key(table.assign(b=[0.5, 0.5]))
    assert outputs_key(table) != outputs_key(table.astype({"a": "float64"}))


def test_outputs_are_current_only_while_the_files_are_as_recorded(tmp_path):
    figure, data = tmp_path / "figure.png", tmp_path / "data.parquet"
    figure.write_bytes(b"png")
    data.write_bytes(b"parquet")
    assert not outputs_are_current(tmp_path, "stage", "k")  # nothing recorded yet
    record_outputs(tmp_path, "stage", "k", [figure, data])
    assert outputs_are_current(tmp_path, "stage", "k")
    assert not outputs_are_current(tmp_path, "stage", "other key")
    figure.write_bytes(b"edited")
    assert not outputs_are_current(tmp_path, "stage", "k")
    record_outputs(tmp_path, "stage", "k", [figure, data])
    data.unlink()
    assert not outputs_are_current(tmp_path, "stage", "k")
    (tmp_path / ".stage.outputs.json").write_text("{not json")
    assert not outputs_are_current(tmp_path, "stage", "k")


def test_a_rerun_keeps_the_figures_it_would_draw_the_same_and_redraws_a_deleted_one(prefect_api, tmp_path):
    out = tmp_path / "pareto"
    argv = ["pareto", "--preset", "smoke", "--runs", "2", "--out", str(out)]
    assert main(argv) == 0
    outputs = ("pareto.parquet", "boundary.json", "pareto_front.png", ".pareto.outputs.json")
    written = {name: (out / name).stat().st_mtime_ns for name in outputs}
    assert main(argv) == 0
    assert {name: (out / name).stat().st_mtime_ns for name in outputs} == written
    (out / "pareto_front.png").unlink()
    assert main(argv) == 0
    assert (out / "pareto_front.png").is_file()
    assert (out / "pareto.parquet").stat().st_mtime_ns != written["pareto.parquet"]  # written again, all of it
