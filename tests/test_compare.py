"""`codesign compare`: groups of evaluation folders (one per training seed) compared with the report's
statistics; the training seed read from the training folder each evaluated; bad folders refused."""

import json

import numpy as np
import pandas as pd
import pytest

from codesign_cli.app import main
from codesign_core.config import resolve_config
from codesign_core.io import write_table
from codesign_core.reporting.comparison import compare_groups, read_evaluated_policy

SCALES = ((50, 5), (100, 10))
EPISODES = 20


def _rows(policy: str, kind: str, talents, rates, n_tasks: int, n_uavs: int) -> pd.DataFrame:
    n = len(rates)
    return pd.DataFrame({
        "policy": policy, "policy_kind": kind, "range_km": talents[0], "speed_kmh": talents[1],
        "capacity": talents[2], "n_tasks": n_tasks, "n_uavs": n_uavs, "episode_seed": np.arange(n),
        "instance_digest": [f"{n_tasks}-{i:04d}" for i in range(n)], "n_success": (np.asarray(rates) * n_tasks),
        "completion_rate": rates, "reachability_bound": n_tasks, "decisions": n_tasks, "planned_tasks": -1,
        "plan_deviations": 0, "planner_time_capped": False})


def _evaluation_folder(tmp_path, name: str, seed: int, policy_rate: float, nearest_rate: float,
                       ortools_rate: float | None = None, kind: str = "codesign", talents=(9.4, 31.0, 4.0),
                       train_folder: bool = True):
    """An evaluation folder as `codesign evaluate --policy TRAIN --policy nearest [--policy ortools]` leaves it,
    and (``train_folder``) the training folder TRAIN of seed ``seed`` it names."""
    train = tmp_path / name
    if train_folder:
        train.mkdir()
        (train / "config.yaml").write_text(resolve_config("smoke").model_copy(update={"seed": seed}).to_yaml())
    rng = np.random.default_rng(seed)
    frames = []
    for n_tasks, n_uavs in SCALES:
        noise = rng.normal(0, 0.01, EPISODES)
        frames.append(_rows(name, kind, talents, np.clip(policy_rate + noise, 0, 1), n_tasks, n_uavs))
        frames.append(_rows("nearest", "heuristic", talents, np.clip(nearest_rate + noise / 2, 0, 1), n_tasks, n_uavs))
        if ortools_rate is not None:
            frames.append(_rows("ortools", "planner", talents, np.full(EPISODES, ortools_rate), n_tasks, n_uavs))
    out = tmp_path / f"eval-{name}"
    out.mkdir()
    write_table(pd.concat(frames, ignore_index=True), out / "evaluation.parquet", "evaluation")
    marker = {"arguments": {"policies": [str(train), "nearest"], "talents": list(talents)}, "command": "evaluate",
              "version": 1}
    (out / ".codesign-folder.json").write_text(json.dumps(marker))
    return out


def test_groups_are_paired_on_training_seeds_and_instances(tmp_path):
    better = [_evaluation_folder(tmp_path, f"a-s{s}", s, 0.92, 0.90, ortools_rate=0.93) for s in (0, 1, 2)]
    worse = [_evaluation_folder(tmp_path, f"b-s{s}", s, 0.90, 0.89, kind="fixed-talent", talents=(8.5, 32.3, 5.0))
             for s in (0, 1)]
    a = [read_evaluated_policy(f) for f in better]
    assert [p.training_seed for p in a] == [0, 1, 2] and a[0].case == "mrta"
    against_nearest, against_reference = compare_groups({"a": a, "b": [read_evaluated_policy(f) for f in worse]})

    rows = against_nearest.set_index(["group", "n_tasks"])
    assert rows.loc[("a", 50), "seeds"] == 3 and rows.loc[("b", 50), "seeds"] == 2
    assert rows.loc[("a", 50), "minus_nearest"] == pytest.approx(0.02, abs=0.004)
    assert rows.loc[("a", 50), "gap_closed"] == pytest.approx(2 / 3, abs=0.15)  # (0.92 - 0.90) / (0.93 - 0.90)
    assert np.isnan(rows.loc[("b", 50), "gap_closed"])  # no OR-Tools rows in b's folders
    pooled = against_reference.set_index("scale").loc["all"]
    assert pooled["baseline"] == "b" and pooled["seeds"] == 2 and pooled["pairs"] == 2 * len(SCALES) * EPISODES
    assert pooled["minus_baseline"] == pytest.approx(0.02, abs=0.004) and pooled["p_better"] == 1.0
    assert set(against_reference["scale"]) == {"all", "50x5", "100x10"}


def test_the_command_prints_both_tables_and_json_and_writes_nothing(tmp_path, capsys):
    a = [_evaluation_folder(tmp_path, f"a-s{s}", s, 0.92, 0.90) for s in (0, 1)]
    b = [_evaluation_folder(tmp_path, f"b-s{s}", s, 0.91, 0.90, train_folder=False) for s in (0, 1)]
    before = sorted(p for p in tmp_path.rglob("*"))
    b_args = ",".join(f"{f}@{s}" for s, f in enumerate(b))  # b's training folders are gone: seeds given
    assert main(["lab", "compare", f"a={a[0]},{a[1]}", f"b={b_args}"]) == 0
    text = capsys.readouterr().out
    assert "minus nearest" in text and "P(a better)" in text and "50x5" in text
    assert main(["lab", "compare", f"a={a[0]},{a[1]}", f"b={b_args}", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {r["group"] for r in data["against_nearest"]} == {"a", "b"}
    assert data["against_reference"][0]["baseline"] == "b"
    assert sorted(p for p in tmp_path.rglob("*")) == before


def test_bad_groups_get_one_line_and_exit_code_2(tmp_path, capsys):
    a = [_evaluation_folder(tmp_path, f"a-s{s}", s, 0.92, 0.90) for s in (0, 1)]
    orphan = _evaluation_folder(tmp_path, "c-s0", 0, 0.9, 0.9, train_folder=False)
    other = tmp_path / "other"
    other.mkdir()
    table = read_evaluated_policy(a[0]).rows.drop(columns="training_seed")
    write_table(table.assign(instance_digest="x" + table["instance_digest"]), other / "evaluation.parquet",
                "evaluation")
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "evaluation.parquet").write_bytes(b"not parquet")
    cases = {
        "no equals sign": [str(a[0])],
        "missing folder": [f"a={tmp_path / 'nowhere'}"],
        "unknown seed": [f"a={a[0]}", f"c={orphan}"],
        "same seed twice": [f"a={a[0]},{a[0]}"],
        "other instances": [f"a={a[0]}", f"o={other}@0"],
        "corrupt table": [f"a={a[0]}", f"x={tmp_path / 'broken'}@0"],
        "group given twice": [f"a={a[0]}", f"a={a[1]}"],
        "a built-in name": [f"nearest={a[0]}"],
    }
    for what, args in cases.items():
        assert main(["lab", "compare", *args]) == 2, what
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and "\n" not in err, (what, err)
