"""The report's claims over training seeds and its single- vs multi-robot pairing, on synthetic tables."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from codesign_core.reporting.tables import over_training_seeds, single_vs_multi_robot


def _rows(case: str, policy: str, n_uavs: int, seed: int, rates) -> pd.DataFrame:
    return pd.DataFrame({"case": case, "policy": policy, "training_seed": seed, "n_tasks": 50, "n_uavs": n_uavs,
                         "episode_seed": np.arange(len(rates)), "instance_digest": [f"d{i}" for i in range(len(rates))],
                         "completion_rate": rates})


def test_over_training_seeds_aggregates_runs_and_gives_the_probability_of_improvement():
    table = pd.concat([
        _rows("mrta", "codesign", 5, 0, [0.9, 0.8, 0.7]), _rows("mrta", "codesign", 5, 1, [0.9, 0.9, 0.8]),
        _rows("mrta", "nearest", 5, 0, [0.8, 0.8, 0.6]), _rows("mrta", "nearest", 5, 1, [0.9, 0.7, 0.7]),
    ], ignore_index=True)
    aggregates, improvements = over_training_seeds(table, "mrta")
    codesign = aggregates.set_index("policy").loc["codesign"]
    # one scale: a seed's score is its mean over the instances (0.8 and 0.8667; nearest 0.7333 and 0.7667)
    assert codesign["n_runs"] == 2 and codesign["n_tasks"] == 1
    assert np.isclose(codesign["mean"], np.mean([0.8, (0.9 + 0.9 + 0.8) / 3]))
    assert codesign["iqm_low"] <= codesign["iqm"] <= codesign["iqm_high"]
    # every co-design seed score beats every nearest seed score
    assert np.isclose(improvements.set_index("policy").loc["nearest", "probability_of_improvement"], 1.0)


def test_single_vs_multi_robot_pairs_the_same_instances():
    table = pd.concat([_rows("mrta", "codesign", 5, 0, [0.9, 0.8, 0.7]),
                       _rows("srta", "codesign", 1, 0, [0.5, 0.6, 0.1]),
                       _rows("srta", "codesign", 1, 0, [0.0, 0.0, 0.0]).assign(n_tasks=100)], ignore_index=True)
    paired = single_vs_multi_robot(table)
    assert paired["n_tasks"].tolist() == [50] and paired["pairs"].tolist() == [3]
    assert np.isclose(paired["mean_difference"].iloc[0], np.mean([0.4, 0.2, 0.6]))
    assert single_vs_multi_robot(table.drop(columns="instance_digest")).empty


def test_ceiling_table_gives_the_share_of_the_gap_each_learned_policy_closes():
    from codesign_core.reporting.tables import ceiling_table

    def rows(policy, rates):
        return _rows("mrta", policy, 5, 0, rates).assign(reachability_bound=50)

    table = pd.concat([rows("nearest", [0.8, 0.8, 0.8]), rows("codesign", [0.85, 0.85, 0.8]),
                       rows("ortools", [0.9, 0.9]), rows("edf", [0.5, 0.5, 0.5])], ignore_index=True)
    ceiling = ceiling_table(table, "mrta")  # on the two instances OR-Tools played: gap 0.1, co-design +0.05
    assert ceiling["policy"].tolist() == ["codesign"] and ceiling["instances"].tolist() == [2]
    assert np.isclose(ceiling["gap_closed"].iloc[0], 0.5) and np.isclose(ceiling["bound"].iloc[0], 1.0)
    # OR-Tools 0.25 tasks per instance above nearest-feasible: a share of that gap would divide by noise
    close = pd.concat([rows("nearest", [0.8, 0.8]), rows("codesign", [0.7, 0.8]), rows("ortools", [0.81, 0.80])],
                      ignore_index=True)
    assert ceiling_table(close, "mrta")["gap_closed"].isna().all()


def test_improvement_over_a_policy_that_played_fewer_instances_pairs_on_those():
    table = pd.concat([_rows("mrta", "codesign", 5, 0, [0.9, 0.8, 0.7]),
                       _rows("mrta", "codesign", 5, 1, [0.9, 0.9, 0.8]),
                       _rows("mrta", "ortools", 5, 0, [1.0]), _rows("mrta", "ortools", 5, 1, [0.8])], ignore_index=True)
    aggregates, improvements = over_training_seeds(table, "mrta")
    assert aggregates.set_index("policy").loc["ortools", "n_tasks"] == 1
    row = improvements.set_index("policy").loc["ortools"]  # instance 0 only: codesign 0.9, 0.9 vs ortools 1.0, 0.8
    assert row["n_tasks"] == 1 and np.isclose(row["probability_of_improvement"], 0.5)


def test_markdown_tables_keep_the_cell_text():
    import markdown

    from codesign_core.reporting.report_sections import markdown_table

    frame = pd.DataFrame({"stage": ["train", "  training mrta/seed-0/codesign", "a|b"],
                          "mean [95 % CI]": ["0.882 [0.873, 0.891]", "0.100 [0.100, 0.100]", ""],
                          "error": [1.23e-4, np.nan, 0.5], "n": [3, 40, 500]})
    text = markdown_table(frame, {"error": ".1e"})
    lines = text.splitlines()
    assert len(lines) == 2 + len(frame) and all(line.startswith("|") and line.endswith("|") for line in lines)
    # cells as written: numbers not re-read (0.100 stays 0.100), formats applied, NaN kept, '|' escaped
    cells = [[cell.strip() for cell in line[1:-1].split(" | ")] for line in lines]
    assert cells[0] == ["stage", "mean [95 % CI]", "error", "n"]
    assert cells[2] == ["train", "0.882 [0.873, 0.891]", "1.2e-04", "3"]
    assert cells[3] == ["training mrta/seed-0/codesign", "0.100 [0.100, 0.100]", "nan", "40"]
    assert cells[4] == ["a\\|b", "", "5.0e-01", "500"]
    assert "|   training mrta" in lines[3]  # leading spaces kept
    # and it is a Markdown table: one <tr> per row, the escaped pipe a literal in its cell
    html = markdown.markdown(text, extensions=["tables"])
    assert html.count("<tr>") == 1 + len(frame) and ">a|b</td>" in html


def test_team_comparison_splits_the_lead_over_a_baseline_into_talents_and_policy():
    from codesign_core.reporting.teams import team_comparison

    rng = np.random.default_rng(0)
    rates = {name: rng.uniform(0.5, 1.0, size=(2, 4)) for name in ("codesign", "nearest", "baseline-b", "greedy-b")}
    evaluation = pd.concat([_rows("mrta", policy, 5, seed, rates[policy][seed])
                            for policy in ("codesign", "nearest", "baseline-b") for seed in (0, 1)], ignore_index=True)
    teams = pd.concat([_rows("mrta", "nearest", 5, seed, rates["greedy-b"][seed]) for seed in (0, 1)],
                      ignore_index=True).assign(talents_of="baseline-b")
    table = team_comparison(evaluation, teams, "mrta").set_index("team")
    assert table.index.tolist() == ["codesign", "baseline-b"] and table["pairs"].tolist() == [8, 8]
    own, other = table.loc["codesign"], table.loc["baseline-b"]
    assert np.isclose(own["lift"], (rates["codesign"] - rates["nearest"]).mean())
    assert np.isclose(other["team_difference"], (rates["nearest"] - rates["greedy-b"]).mean())
    # the co-design's lead = its talents' lead under the greedy rule + its lift - the baseline's lift
    assert np.isclose(other["policy_difference"], other["team_difference"] + own["lift"] - other["lift"])
    for column in ("lift", "team_difference", "policy_difference"):
        assert other[f"{column}_low"] <= other[column] <= other[f"{column}_high"]
    assert np.isnan(own["team_difference"])
    assert team_comparison(evaluation, teams.iloc[:0], "srta").empty


def test_headline_pairs_the_codesign_with_the_greedy_rule_the_solver_and_each_baseline():
    from codesign_core.reporting.headline import against_baselines, greedy_and_ceiling
    from codesign_core.reporting.tables import ceiling_table

    def rows(policy, seed, rates):
        return _rows("mrta", policy, 5, seed, rates).assign(reachability_bound=50)

    table = pd.concat([
        rows("codesign", 0, [0.9, 0.9, 0.8]), rows("codesign", 1, [0.9, 0.8, 0.8]),
        rows("nearest", 0, [0.8, 0.8, 0.8]), rows("nearest", 1, [0.8, 0.8, 0.7]),
        rows("ortools", 0, [1.0]), rows("ortools", 1, [1.0]),
        rows("baseline-a", 0, [0.7, 0.7, 0.7]), rows("baseline-a", 1, [0.8, 0.8, 0.8]),
        rows("baseline-b", 0, [0.9, 0.9, 0.9]),  # one seed only: paired with the co-design's seed 0
        rows("baseline-c", 2, [0.9, 0.9, 0.9]),  # no seed in common: left out
    ], ignore_index=True)
    greedy = greedy_and_ceiling(table, ceiling_table(table, "mrta"), "mrta")
    row = greedy.iloc[0]
    assert (row["seeds"], row["pairs"]) == (2, 6)
    # the mean of the six paired differences: 0.1 0.1 0 / 0.1 0 0.1
    assert np.isclose(row["minus_nearest"], 0.4 / 6)
    assert row["minus_nearest_low"] <= row["minus_nearest"] <= row["minus_nearest_high"]
    # OR-Tools played instance 0 only: nearest 0.8, co-design 0.9, OR-Tools 1.0 in both seeds
    assert np.isclose(row["gap_closed"], 0.5) and row["ceiling_instances"] == 2
    against = against_baselines(table, "mrta", ["baseline-a", "baseline-b", "baseline-c"])
    assert against["baseline"].tolist() == ["baseline-a", "baseline-b"]
    assert against["seeds"].tolist() == [2, 1] and against["pairs"].tolist() == [6, 3]
    assert np.isclose(against["minus_baseline"].iloc[1], (0.0 + 0.0 - 0.1) / 3)
    # seed scores: co-design 0.867, 0.833; baseline-a 0.7, 0.8: every co-design seed beats every baseline one
    assert np.isclose(against["minus_baseline"].iloc[0], (0.2 + 0.2 + 0.1 + 0.1 + 0.0 + 0.0) / 6)
    assert np.isclose(against["p_better"].iloc[0], 1.0)
    # without nearest-feasible rows there is nothing to pair
    assert greedy_and_ceiling(table[table["policy"] != "nearest"], pd.DataFrame(), "mrta").empty


def test_the_stored_headline_reads_back_as_its_tables_and_a_bad_one_is_refused(tmp_path):
    import json

    from codesign_core.reporting.headline import (
        BASELINE_COLUMNS,
        GREEDY_COLUMNS,
        HEADLINE_FILE,
        headline_record,
        read_headline,
    )
    from codesign_core.reporting.run_results import ReportInputError

    nan = float("nan")
    greedy = pd.DataFrame([[50, 5, 2, 200, 0.9, 0.88, 0.02, 0.01, 0.03, nan, nan, nan, 0],
                           [100, 10, 2, 200, 0.9, 0.89, 0.01, 0.0, 0.02, 0.4, 0.1, 0.7, 40]],
                          columns=list(GREEDY_COLUMNS))
    against = pd.DataFrame([["baseline-a", 2, 600, 0.01, 0.0, 0.02, 0.75, 0.5, 1.0]], columns=list(BASELINE_COLUMNS))
    text = json.dumps(headline_record({"mrta": (greedy, against)}))  # strict JSON: the NaN share as null
    assert "NaN" not in text and json.loads(text)["cases"]["mrta"]["against_nearest"][0]["gap_closed"] is None
    (tmp_path / HEADLINE_FILE).write_text(text)
    back_greedy, back_against = read_headline(tmp_path)["mrta"]
    pd.testing.assert_frame_equal(back_greedy, greedy, check_dtype=False)
    pd.testing.assert_frame_equal(back_against, against, check_dtype=False)
    wrong_columns = '{"version": 1, "cases": {"mrta": {"against_nearest": [{"x": 1}], "against_baselines": []}}}'
    for bad in ('{"version": 2, "cases": {}}', wrong_columns, "[1, 2"):
        (tmp_path / HEADLINE_FILE).write_text(bad)
        with pytest.raises(ReportInputError, match="headline"):
            read_headline(tmp_path)


def test_the_headline_says_which_team_each_seed_of_a_baseline_flew():
    """A run picks each seed's baselines around that seed's own team: one label, several teams."""
    from codesign_core.reporting.headline import against_baselines, greedy_and_ceiling
    from codesign_core.reporting.report_sections import headline_markdown, teams_by_seed
    from codesign_core.reporting.tables import ceiling_table

    def rows(policy, seed, rates, team):
        return _rows("mrta", policy, 5, seed, rates).assign(range_km=team[0], speed_kmh=team[1], capacity=team[2])

    four, three = (9.36, 31.3, 4), (10.53, 29.2, 3)
    table = pd.concat([
        rows("codesign", 0, [0.9, 0.9], four), rows("codesign", 1, [0.9, 0.8], three),
        rows("codesign", 2, [0.9, 0.9], four),
        *(rows("nearest", s, [0.8, 0.8], t) for s, t in ((0, four), (1, three), (2, four))),
        rows("baseline-m", 0, [0.7, 0.7], (8.54, 32.3, 5)), rows("baseline-m", 1, [0.8, 0.8], (9.54, 30.6, 4)),
        rows("baseline-m", 2, [0.7, 0.7], (8.54, 32.3, 5)),
    ], ignore_index=True)
    assert teams_by_seed(table, "codesign") == "seeds 0, 2: (9.36 km, 31.3 km/h, 4); seed 1: (10.53 km, 29.2 km/h, 3)"
    assert teams_by_seed(table, "absent") == ""
    tables = {"mrta": (greedy_and_ceiling(table, ceiling_table(table, "mrta"), "mrta"),
                       against_baselines(table, "mrta", ["baseline-m"]))}
    text = "\n".join(headline_markdown(tables, table))
    assert "The co-design's learned team: seeds 0, 2: (9.36 km, 31.3 km/h, 4); seed 1: (10.53" in text
    row = next(line for line in text.splitlines() if line.startswith("| baseline-m"))
    assert "seeds 0, 2: (8.54 km, 32.3 km/h, 5); seed 1: (9.54 km, 30.6 km/h, 4)" in row
    assert "its team per training seed" not in "\n".join(headline_markdown(tables))  # no table, no column
