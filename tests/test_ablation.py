"""Ablations (docs/ablations.md): the variant registry, the folder plan, the comparison, the command."""

from __future__ import annotations

import fnmatch
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from codesign_core.config import TrainingConfig, deep_merge, dotted_items, resolve_config
from codesign_core.learning.ablation import (
    ABLATIONS,
    DEFAULT,
    VARIANTS,
    ablation_comparison,
    ablation_seeds,
    ablation_summary,
    label_variants,
    paired_seed_difference,
    parse_variants,
    training_plan,
    unchanged_variants,
    variant_settings,
)


def test_every_variant_overrides_valid_training_settings_and_changes_the_default():
    training = resolve_config("standard").training.model_dump(mode="json")  # the budgets the levers were chosen at
    assert VARIANTS[DEFAULT].overrides == {} and set(ABLATIONS) == set(VARIANTS) - {DEFAULT}
    for name, variant in VARIANTS.items():
        assert variant.description and "\n" not in variant.description
        settings = TrainingConfig.model_validate(variant_settings(training, name))  # refuses unknown keys
        for key, value in dotted_items(variant.overrides):
            group, name = key.split(".")
            assert getattr(getattr(settings, group), name) == value
    assert VARIANTS["paper-network"].overrides == {"network": {
        "decision_features": False, "peer_arrival_feature": False, "task_density_feature": False,
        "peer_race_summary": False}}
    assert VARIANTS["talent-logprob-every-decision"].overrides == {"ppo": {"talent_log_prob_every_decision": True}}
    assert VARIANTS["gae-0.95"].overrides == {"ppo": {"gae_lambda": 0.95}}
    assert VARIANTS["reward-per-success"].overrides == {"ppo": {"reward_timing": "per_success"}}
    assert VARIANTS["imitation-warm-start"].overrides["imitation"]["decisions"] > 0
    # the quick preset's defaults are what the ablations change, but the warm start, the KL early stop, the
    # rounds (with their talent search, flown one package lighter) and the peer lead it already takes;
    # `no-warm-start`, `no-self-improvement`, `no-talent-search`, `no-capacity-lighter` and `no-peer-lead`
    # take them away
    # the quick preset's team also takes front-reach (the envelope, the Q0.5-Q95 band, 8 Pareto candidates), so
    # front-reach is unchanged at its band; `no-front-reach` takes it away. `standard` searches the talents on
    # all of a round's instances, as `search-all-instances` does (quick searches on 32 of them)
    quick = resolve_config("standard")
    band = tuple(quick.boundary_settings("mrta")["speed_quantiles"])
    assert quick.mrta.capacity_model == "front_envelope" and band == (0.005, 0.95)
    assert unchanged_variants(training, list(ABLATIONS), "front_envelope", band) == [
        "target-kl-0.02", "imitation-ortools", "imitation-ortools-no-kl", "talent-search", "capacity-lighter",
        "rounds-32x128", "peer-lead", "front-envelope", "front-envelope-rounds", "front-reach",
        "search-all-instances"]
    # the quick team's rounds are 32 of 128 (the variants of 16 rounds of 256 now differ from it)
    assert (quick.case_training("mrta").self_improvement.rounds, quick.case_training("mrta").self_improvement.instances,
            quick.case_training("srta").self_improvement.instances) == (32, 128, 256)
    sixteen = deep_merge(training, {"self_improvement": {"rounds": 16, "instances": 256}})
    assert {"rounds-16x256", "self-improvement-k64-long", "imitation-ortools-k64-long"} <= set(
        unchanged_variants(sixteen, list(ABLATIONS), "front_envelope", band))
    assert "no-front-reach" in unchanged_variants(deep_merge(training, {"self_improvement": {"front_candidates": 0}}),
                                                  ["no-front-reach"], "surface", (0.05, 0.95))
    assert unchanged_variants(deep_merge(training, {"ppo": {"gae_lambda": 0.95}}),
                              ["gae-0.95", "paper-network"]) == ["gae-0.95"]
    # the front-envelope variant changes the boundary, not the training settings
    assert unchanged_variants(training, ["front-envelope"]) == []
    assert unchanged_variants(training, ["front-envelope"], capacity_model="front_envelope") == ["front-envelope"]
    # front-reach widens the speed band too: only a run with both that band and the envelope holds it
    assert unchanged_variants(training, ["front-reach"], "front_envelope", (0.05, 0.95)) == []
    reach = deep_merge(training, {"self_improvement": {"front_candidates": 8}})
    assert unchanged_variants(reach, ["front-reach"], "front_envelope", (0.005, 0.95)) == ["front-reach"]
    # a training without rounds is unchanged by what only the rounds read, not by what turns them on
    smoke = resolve_config("smoke").training.model_dump(mode="json")
    assert unchanged_variants(smoke, ["capacity-lighter", "talent-search", "self-improvement-k64"]) == [
        "capacity-lighter", "talent-search"]


def test_a_continuing_variant_changes_only_what_acts_after_the_ppo_it_continues_and_is_planned_after_it(tmp_path):
    for name, variant in VARIANTS.items():
        if variant.continues is None:
            continue
        source = VARIANTS[variant.continues]
        assert source.continues is None, name  # one level: the source trains from scratch
        before_rounds = {k: v for k, v in variant.overrides.items() if k != "self_improvement"}
        # it differs in its rounds' settings, or in the boundary that decodes its talents from the rounds on
        differs = variant.overrides != source.overrides or variant.own_boundary
        assert before_rounds == source.overrides and differs, name
    plan = [(p.variant, p.seed) for p in training_plan(tmp_path, ["imitation-ortools-k64"], [0, 1], [0])]
    assert plan == [(DEFAULT, 0), (DEFAULT, 1), ("imitation-ortools", 0), ("imitation-ortools", 1),
                    ("imitation-ortools-k64", 0), ("imitation-ortools-k64", 1)]


def test_the_ablate_command_owns_every_variant_folder():
    from codesign_core.output_folder import OUTPUTS

    for name in VARIANTS:
        assert any(fnmatch.fnmatchcase(name, pattern) for pattern in OUTPUTS["ablate"]), name
    assert "ablations" in OUTPUTS["run"]


def test_variants_are_parsed_in_registry_order_and_unknown_ones_refused():
    assert parse_variants(None) == list(ABLATIONS)
    assert parse_variants("gae-0.95, paper-network") == ["paper-network", "gae-0.95"]
    for bad in ("gae-0.9", "default", "", "paper-network,,gae-0.95"):
        with pytest.raises(ValueError, match="choose from paper-network, talent-logprob-every-decision, gae-0.95, "
                                             "reward-per-success, imitation-warm-start, imitation-long"):
            parse_variants(bad)


def test_seeds_default_to_the_runs_and_at_least_two():
    assert ablation_seeds(7, 1) == [7, 8]
    assert ablation_seeds(7, 3) == [7, 8, 9]
    assert ablation_seeds(999, 1, 3) == [999, 0, 1]  # below the test runs' seeds (1000 and up)
    assert ablation_seeds(2**32 - 1, 1, 2) == [295, 296]
    with pytest.raises(ValueError, match="at least 2"):
        ablation_seeds(0, 5, 1)


def test_training_plan_reuses_the_runs_codesign_and_labels_folders_by_variant(tmp_path):
    plan = training_plan(tmp_path, ["gae-0.95"], [0, 1], run_training_seeds=[0])
    where = {(p.variant, p.seed): (p.folder.relative_to(tmp_path).as_posix(), p.reused) for p in plan}
    assert where == {(DEFAULT, 0): ("mrta/seed-0/codesign", True),
                     (DEFAULT, 1): ("ablations/default/seed-1/codesign", False),
                     ("gae-0.95", 0): ("ablations/gae-0.95/seed-0/gae-0.95", False),
                     ("gae-0.95", 1): ("ablations/gae-0.95/seed-1/gae-0.95", False)}
    assert [p.variant for p in plan][:2] == [DEFAULT, DEFAULT]  # the default first
    # another budget than the run's: the default is retrained for every seed
    assert not any(p.reused for p in training_plan(tmp_path, [], [0, 1], [0, 1], same_budget=False))
    # the evaluation labels (folder names) become variant names
    from codesign_core.evaluation.policies import check_policy_labels

    for item in plan:
        item.folder.mkdir(parents=True)
    labels = check_policy_labels([str(p.folder) for p in plan if p.seed == 1])
    table = pd.DataFrame({"policy": labels})
    assert list(label_variants(table)["policy"]) == [DEFAULT, "gae-0.95"]


def _table(rates: dict[str, dict[int, list[float]]]) -> pd.DataFrame:
    """variant -> training seed -> completion per instance (two scales' worth of episodes)."""
    rows = []
    for variant, per_seed in rates.items():
        for seed, values in per_seed.items():
            for k, rate in enumerate(values):
                rows.append({"policy": variant, "training_seed": seed, "n_tasks": 20 if k < 2 else 50,
                             "n_uavs": 2 if k < 2 else 5, "episode_seed": 100 + k, "completion_rate": rate})
    return pd.DataFrame(rows)


def test_comparison_on_a_hand_checkable_table():
    table = _table({
        DEFAULT: {0: [0.8, 0.6, 0.7, 0.9], 1: [0.6, 0.8, 0.9, 0.7]},
        "gae-0.95": {0: [0.7, 0.5, 0.6, 0.8], 1: [0.5, 0.7, 0.8, 0.6]},   # 0.1 below on every pair
        "paper-network": {0: [0.8, 0.6, 0.7, 0.9], 1: [0.6, 0.8, 0.9, 0.7]},  # the default's exact scores
    })
    comparison = ablation_comparison(table, n_resamples=500).set_index("variant")
    assert list(comparison.index) == [DEFAULT, "paper-network", "gae-0.95"]  # registry order
    assert comparison.loc[DEFAULT, "mean"] == pytest.approx(0.75)
    assert comparison.loc[DEFAULT, "iqm"] == pytest.approx(0.75)  # the middle 4 of 8: 0.7, 0.7, 0.8, 0.8
    assert comparison.loc["gae-0.95", "mean"] == pytest.approx(0.65)
    assert (comparison["seeds"] == 2).all() and (comparison["cells"] == 2).all()  # strata: the two scales
    gae = comparison.loc["gae-0.95"]
    assert gae["pairs"] == 8
    # every pair differs by exactly 0.1: the difference and both ends of its interval are 0.1
    assert gae["default_minus_variant"] == pytest.approx(0.1)
    assert gae["difference_low"] == pytest.approx(0.1) and gae["difference_high"] == pytest.approx(0.1)
    # per scale, the default's two seed scores against the variant's: 20/2 {0.7, 0.7} vs {0.6, 0.6} -> 4 of 4
    assert gae["p_default_better"] == pytest.approx(1.0)
    assert gae["p_default_better_low"] == pytest.approx(1.0) and gae["p_default_better_high"] == pytest.approx(1.0)
    same = comparison.loc["paper-network"]
    assert same["default_minus_variant"] == pytest.approx(0.0) and same["p_default_better"] == pytest.approx(0.5)
    assert same["difference_low"] == pytest.approx(0.0) and same["difference_high"] == pytest.approx(0.0)
    assert comparison.loc[DEFAULT, ["default_minus_variant", "p_default_better"]].isna().all()
    for low, mid, high in (("iqm_low", "iqm", "iqm_high"), ("mean_low", "mean", "mean_high")):
        assert ((comparison[low] <= comparison[mid] + 1e-12).all()
                and (comparison[mid] <= comparison[high] + 1e-12).all())
    summary = ablation_summary(comparison.reset_index(), {DEFAULT: {0: 1.0, 1: 2.0}}, 1024)
    json.dumps(summary, allow_nan=False)  # NaN written as null
    assert summary["variants"][0]["default_minus_variant"] is None and summary["total_decisions"] == 1024


def test_paired_difference_interval_covers_seed_and_instance_spread():
    table = _table({DEFAULT: {0: [1.0, 0.0, 1.0, 0.0], 1: [0.0, 1.0, 0.0, 1.0]},
                    "gae-0.95": {0: [0.5] * 4, 1: [0.5] * 4}})
    result = paired_seed_difference(table, DEFAULT, "gae-0.95", n_resamples=2000)
    assert result["pairs"] == 8 and result["mean_difference"] == pytest.approx(0.0)
    assert result["ci_low"] < -0.1 and result["ci_high"] > 0.1  # +-0.5 on every pair: a wide interval
    assert paired_seed_difference(table, DEFAULT, "gae-0.95") == paired_seed_difference(table, DEFAULT, "gae-0.95")


def test_comparison_refuses_tables_it_cannot_pair():
    table = _table({DEFAULT: {0: [0.8, 0.6, 0.7, 0.9], 1: [0.6, 0.8, 0.9, 0.7]},
                    "gae-0.95": {0: [0.7, 0.5, 0.6, 0.8], 1: [0.5, 0.7, 0.8, 0.6]}})
    with pytest.raises(ValueError, match="lacks the column"):
        ablation_comparison(table.drop(columns="training_seed"))
    with pytest.raises(ValueError, match="no rows of the 'default'"):
        ablation_comparison(table[table["policy"] != DEFAULT])
    other_instances = table.assign(episode_seed=np.where(table["policy"] == DEFAULT, table["episode_seed"],
                                                         table["episode_seed"] + 1))
    with pytest.raises(ValueError):
        ablation_comparison(other_instances)


def test_report_gains_an_ablation_section_and_refuses_a_bad_table(tmp_path):
    from codesign_core.io import write_table
    from codesign_core.reporting.report_sections import ablation_markdown
    from codesign_core.reporting.run_results import ReportInputError, load_ablations

    table = _table({DEFAULT: {0: [0.8, 0.6, 0.7, 0.9], 1: [0.6, 0.8, 0.9, 0.7]},
                    "gae-0.95": {0: [0.7, 0.5, 0.6, 0.8], 1: [0.5, 0.7, 0.8, 0.6]}})
    lines = "\n".join(ablation_markdown(ablation_comparison(table, n_resamples=200)))
    rows = [[cell.strip() for cell in line.strip("|").split("|")]
            for line in lines.splitlines() if line.startswith("|")]
    assert "## Ablations" in lines and ["gae-0.95", "GAE lambda 0.95 instead of 1.0", "2"] in [r[:3] for r in rows]
    assert "+0.100 [+0.100, +0.100]" in lines and "1.00 [1.00, 1.00]" in lines
    # a run folder's ablation table that lacks a column, or a variant on other instances, is refused
    (tmp_path / "ablations").mkdir()
    write_table(table, tmp_path / "ablations" / "ablations.parquet", "ablations")
    raw, comparison = load_ablations(tmp_path)
    assert len(raw) == len(table) and list(comparison["variant"]) == [DEFAULT, "gae-0.95"]
    write_table(table.drop(columns="training_seed"), tmp_path / "ablations" / "ablations.parquet", "ablations")
    with pytest.raises(ReportInputError, match="training_seed"):
        load_ablations(tmp_path)
    shifted = table.assign(episode_seed=table["episode_seed"] + (table["policy"] == DEFAULT))
    write_table(shifted, tmp_path / "ablations" / "ablations.parquet", "ablations")
    with pytest.raises(ReportInputError, match="cannot be compared"):
        load_ablations(tmp_path)


@pytest.mark.slow
@pytest.mark.timeout(1500)  # its smoke trainings and six ablations: 730 s beside other jobs (2026-12-17)
def test_ablate_command_on_a_smoke_run(prefect_api, tmp_path):
    from codesign_cli.app import main
    from codesign_core.io import read_table

    run = tmp_path / "run"
    assert main(["run", "--preset", "smoke", "--out", str(run)]) == 0
    assert main(["lab", "ablate", str(run), "--variants", "gae-0.95"]) == 0
    table = read_table(run / "ablations" / "ablations.parquet", "ablations")
    # the run's own baselines join on the seed the run trained them for (seed 0), flying their talents
    baselines = {p for p in set(table["policy"]) if p.startswith("baseline-")}
    assert len(baselines) == 2 and set(table.loc[table["policy"].isin(baselines), "training_seed"]) == {0}
    table = table[~table["policy"].isin(baselines)]
    assert set(table["policy"]) == {DEFAULT, "gae-0.95", "nearest"} and set(table["training_seed"]) == {0, 1}
    # every variant and seed on the same instances, and nearest-feasible on each variant's team there too
    assert table.groupby(["policy", "talents_of", "training_seed"])["episode_seed"].apply(tuple).nunique() == 1
    greedy = table[table["policy"] == "nearest"]
    assert set(greedy["talents_of"]) == {DEFAULT, "gae-0.95"}
    for (variant, seed), rows in greedy.groupby(["talents_of", "training_seed"]):
        flown = table[(table["policy"] == variant) & (table["training_seed"] == seed)]
        assert rows[["range_km", "speed_kmh", "capacity"]].drop_duplicates().values.tolist() == \
            flown[["range_km", "speed_kmh", "capacity"]].drop_duplicates().values.tolist()
    assert (run / "ablations" / "default" / "seed-1" / "codesign").is_dir()  # the seed the run lacks
    assert not (run / "ablations" / "default" / "seed-0").exists()  # the run's own co-design, reused
    summary = json.loads((run / "ablations" / "summary.json").read_text())
    assert [v["variant"] for v in summary["variants"]] == [DEFAULT, "gae-0.95"]
    assert {(v["variant"], v["seeds"]) for v in summary["against_baselines"]} == {(DEFAULT, 1), ("gae-0.95", 1)}
    assert all(v["minus_nearest"] is not None for v in summary["variants"])
    assert "## Ablations" in (run / "report.md").read_text()
    # a rerun with other variants is refused without --force; one that adds variants extends the ablation
    assert main(["lab", "ablate", str(run), "--variants", "paper-network"]) == 2
    trained = (run / "ablations" / "gae-0.95" / "seed-0" / "gae-0.95" / "training_history.parquet").stat().st_mtime_ns
    assert main(["lab", "ablate", str(run), "--variants", "gae-0.95,paper-network"]) == 0
    table = read_table(run / "ablations" / "ablations.parquet", "ablations")
    assert set(table["policy"]) - baselines == {DEFAULT, "gae-0.95", "paper-network", "nearest"}
    assert (run / "ablations" / "gae-0.95" / "seed-0" / "gae-0.95" / "training_history.parquet").stat().st_mtime_ns \
        == trained  # reused, not retrained
    assert main(["lab", "ablate", str(run), "--variants", "gae-0.95"]) == 2  # dropping one is not extending
    # a variant acting after PPO continues the default's PPO training of its seed: the same history, then rounds
    assert main(["lab", "ablate", str(run), "--variants", "gae-0.95,paper-network,self-improvement"]) == 0
    for seed, default in ((0, run / "mrta" / "seed-0" / "codesign"),
                          (1, run / "ablations" / "default" / "seed-1" / "codesign")):
        folder = run / "ablations" / "self-improvement" / f"seed-{seed}" / "self-improvement"
        assert len(json.loads((folder / "self_improvement.json").read_text())) == 8
        assert read_table(folder / "training_history.parquet", "training_history").equals(
            read_table(default / "training_history.parquet", "training_history"))
    table = read_table(run / "ablations" / "ablations.parquet", "ablations")
    assert set(table["policy"]) - baselines == {DEFAULT, "gae-0.95", "paper-network", "self-improvement", "nearest"}
    # the single robot's co-design: its own folder, its boundary, one UAV, the MRTA ablation left alone
    before = (run / "ablations" / "ablations.parquet").stat().st_mtime_ns
    assert main(["lab", "ablate", str(run), "--case", "srta", "--variants", "gae-0.95", "--seeds", "2"]) == 0
    single = read_table(run / "ablations-srta" / "ablations.parquet", "ablations")
    assert set(single["policy"]) == {DEFAULT, "gae-0.95", "nearest", "baseline-more-capacity"}
    assert set(single["n_uavs"]) == {1}
    assert (run / "ablations-srta" / "gae-0.95" / "seed-1" / "gae-0.95").is_dir()
    assert (run / "ablations" / "ablations.parquet").stat().st_mtime_ns == before
    report = (run / "report.md").read_text()
    assert "## Ablations (docs/ablations.md)" in report and "## Ablations of the SRTA co-design" in report
    # a variant with a boundary of its own: the run's front refitted with the front-envelope decoder
    from codesign_core.learning.trained_policy import TrainedPolicy
    from codesign_core.talents.boundary import TalentBoundary

    variants = "gae-0.95,paper-network,self-improvement,front-envelope"
    assert main(["lab", "ablate", str(run), "--variants", variants]) == 0
    refitted = TalentBoundary.load(run / "ablations" / "front-envelope" / "boundary.json")
    assert refitted.capacity_model == "front_envelope"
    assert refitted.capacity_coef == TalentBoundary.load(run / "mrta" / "boundary.json").capacity_coef
    trained = TrainedPolicy(run / "ablations" / "front-envelope" / "seed-0" / "front-envelope")
    assert trained.boundary == refitted
    assert "front-envelope" in set(read_table(run / "ablations" / "ablations.parquet", "ablations")["policy"])


def _fake_run(folder, case: str = "mrta", **training):
    """A run folder with config.yaml and ``case``'s boundary file, but no trained co-design; ``training``: its
    training section's groups (``ppo={"gae_lambda": 0.95}``)."""
    cfg = resolve_config("smoke", None, {"training": training, "split": "dev"})  # a dev run's co-designs are reused
    (folder / case).mkdir(parents=True)
    (folder / "config.yaml").write_text(cfg.to_yaml())
    (folder / case / "boundary.json").write_text("{}")
    return folder


def test_ablate_refuses_a_run_without_codesign_or_a_variant_that_changes_nothing(tmp_path, capsys):
    from codesign_cli.app import main

    run = _fake_run(tmp_path / "run")
    assert main(["lab", "ablate", str(run)]) == 2
    assert "no co-design training in" in capsys.readouterr().err
    assert main(["lab", "ablate", str(run), "--total-decisions", "0"]) == 2
    assert "training.ppo.total_decisions" in capsys.readouterr().err
    tuned = _fake_run(tmp_path / "tuned", ppo={"gae_lambda": 0.95})
    assert main(["lab", "ablate", str(tuned), "--variants", "gae-0.95,paper-network"]) == 2
    assert "gae-0.95 change nothing" in capsys.readouterr().err
    improved = _fake_run(tmp_path / "improved", self_improvement={"rounds": 8, "instances": 256, "rollouts": 64})
    assert main(["lab", "ablate", str(improved), "--variants", "self-improvement-k64"]) == 2
    assert "self-improvement-k64 change nothing" in capsys.readouterr().err
    assert main(["lab", "ablate", str(improved)]) == 2  # all variants: the one it holds is left out
    assert "no co-design training in" in capsys.readouterr().err
    # a setting of rounds the run does not have changes nothing (the smoke preset plays no rounds)
    assert main(["lab", "ablate", str(run), "--variants", "gae-0.95,capacity-lighter"]) == 2
    assert "capacity-lighter change nothing" in capsys.readouterr().err
    # nor may a variant's settings contradict the run's (capacity offsets need a window of 1)
    windowed = _fake_run(tmp_path / "windowed", self_improvement={"rounds": 2, "window": 2})
    assert main(["lab", "ablate", str(windowed), "--variants", "capacity-mix"]) == 2
    assert "variant capacity-mix does not fit" in capsys.readouterr().err
    assert main(["lab", "ablate", str(windowed)]) == 2  # all variants: those that fit
    assert "no co-design training in" in capsys.readouterr().err
    assert not any((folder / "ablations").exists() for folder in (run, tuned, improved, windowed))
    # the single robot's ablation reads its own boundary and trainings
    assert main(["lab", "ablate", str(run), "--case", "srta"]) == 2
    assert "no SRTA boundary yet" in capsys.readouterr().err
    single = _fake_run(tmp_path / "single", "srta")
    assert main(["lab", "ablate", str(single), "--case", "srta", "--variants", "gae-0.95"]) == 2
    assert f"{single / 'srta' / 'seed-0' / 'codesign'}" in capsys.readouterr().err
    assert not (single / "ablations-srta").exists()


def test_the_single_robot_plan_reuses_its_own_co_design(tmp_path):
    from codesign_core.learning.ablation import ablation_folder

    plan = training_plan(tmp_path, ["gae-0.95"], [0, 1], [0], case="srta")
    assert [item.folder for item in plan] == [
        tmp_path / "srta" / "seed-0" / "codesign", tmp_path / "ablations-srta" / "default" / "seed-1" / "codesign",
        tmp_path / "ablations-srta" / "gae-0.95" / "seed-0" / "gae-0.95",
        tmp_path / "ablations-srta" / "gae-0.95" / "seed-1" / "gae-0.95"]
    assert [item.reused for item in plan] == [True, False, False, False]
    assert ablation_folder(tmp_path) == tmp_path / "ablations"


def test_every_variant_is_compared_with_nearest_feasible_flying_its_own_talents():
    table = _table({
        DEFAULT: {0: [0.8, 0.6, 0.7, 0.9], 1: [0.6, 0.8, 0.9, 0.7]},
        "gae-0.95": {0: [0.7, 0.5, 0.6, 0.8], 1: [0.5, 0.7, 0.8, 0.6]},
    }).assign(talents_of=lambda t: t["policy"])
    # nearest on the default's team: 0.05 below it on every pair; on gae-0.95's team: 0.1 above it
    greedy = pd.concat([
        table[table["policy"] == DEFAULT].assign(policy="nearest", talents_of=DEFAULT,
                                                 completion_rate=lambda t: t["completion_rate"] - 0.05),
        table[table["policy"] == "gae-0.95"].assign(policy="nearest", talents_of="gae-0.95",
                                                    completion_rate=lambda t: t["completion_rate"] + 0.1)])
    comparison = ablation_comparison(pd.concat([table, greedy], ignore_index=True), n_resamples=300)
    comparison = comparison.set_index("variant")
    assert list(comparison.index) == [DEFAULT, "gae-0.95"]  # nearest is no variant
    assert comparison.loc[DEFAULT, "minus_nearest"] == pytest.approx(0.05)
    assert comparison.loc[DEFAULT, "minus_nearest_low"] == pytest.approx(0.05)
    assert comparison.loc["gae-0.95", "minus_nearest"] == pytest.approx(-0.1)
    assert comparison.loc["gae-0.95", "nearest_mean"] == pytest.approx(0.75)
    assert comparison.loc[DEFAULT, "mean"] == pytest.approx(0.75)  # the nearest rows leave the variants alone
    # without nearest rows (an older table) the columns are empty
    assert np.isnan(ablation_comparison(table, n_resamples=100).set_index("variant").loc[DEFAULT, "minus_nearest"])


def test_every_variant_is_compared_with_the_runs_baselines_on_the_seeds_they_have():
    from codesign_core.learning.ablation import baseline_comparison

    table = _table({
        DEFAULT: {0: [0.8, 0.6, 0.7, 0.9], 1: [0.6, 0.8, 0.9, 0.7]},
        "gae-0.95": {0: [0.7, 0.5, 0.6, 0.8], 1: [0.5, 0.7, 0.8, 0.6]},
        "baseline-more-capacity": {0: [0.75, 0.55, 0.65, 0.85]},  # the run finished seed 0's only
    })
    comparison = ablation_comparison(table, n_resamples=200)
    assert list(comparison["variant"]) == [DEFAULT, "gae-0.95"]  # a baseline is no variant
    against = baseline_comparison(table, n_resamples=200).set_index("variant")
    assert list(against.index) == [DEFAULT, "gae-0.95"] and set(against["baseline"]) == {"baseline-more-capacity"}
    assert (against["seeds"] == 1).all() and (against["pairs"] == 4).all()  # seed 0 only
    assert against.loc[DEFAULT, "variant_minus_baseline"] == pytest.approx(0.05)
    assert against.loc["gae-0.95", "variant_minus_baseline"] == pytest.approx(-0.05)
    assert against.loc[DEFAULT, "p_variant_better"] == pytest.approx(1.0)
    assert baseline_comparison(table[table["policy"] != "baseline-more-capacity"]).empty


def test_only_finished_baselines_of_the_run_are_compared(tmp_path):
    from codesign_core.config import resolve_config
    from codesign_core.learning.ablation import finished_baselines
    from codesign_core.learning.training import train

    settings = resolve_config("smoke").training.updated({"ppo": {"total_decisions": 1024}})  # 2 updates
    seed_dir = tmp_path / "mrta" / "seed-0"
    train(settings, seed_dir / "baseline-more-capacity", pinned_talents=(8.0, 35.0, 5), seed=0)
    train(settings.updated({"ppo": {"total_decisions": 512}}), seed_dir / "baseline-less-capacity",
          pinned_talents=(9.4, 33.0, 2), seed=0)  # half of the budget: an interrupted training
    (seed_dir / "baseline-empty").mkdir()
    assert finished_baselines(tmp_path, "mrta", 0, settings.model_dump(mode="json")) == [
        seed_dir / "baseline-more-capacity"]
    more_rounds = settings.updated({"self_improvement": {"rounds": 2}}).model_dump(mode="json")
    assert finished_baselines(tmp_path, "mrta", 0, more_rounds) == []
    assert finished_baselines(tmp_path, "mrta", 1, settings.model_dump(mode="json")) == []


@pytest.mark.slow  # about 28 s; the default suite keeps the front-envelope refit (test_ablate_command_on_a_smoke_run)
def test_a_variant_with_its_own_speed_band_refits_the_runs_front_once(tmp_path, paper_budget_fronts):
    from codesign_core.io import write_table
    from codesign_core.talents.boundary import TalentBoundary
    from flows.ablate import variant_boundary

    cfg = resolve_config("quick")
    run = tmp_path / "run"
    (run / "mrta").mkdir(parents=True)
    write_table(paper_budget_fronts["mrta"], run / "mrta" / "pareto.parquet", "pareto")
    assert variant_boundary(cfg, run, "mrta", "gae-0.95") == str(run / "mrta" / "boundary.json")
    path = variant_boundary(cfg, run, "mrta", "front-reach")
    refitted = TalentBoundary.load(path)
    assert refitted.speed_quantiles == (0.005, 0.95) and refitted.capacity_model == "front_envelope"
    # no-front-reach fits the paper's band and the floored surface (those of the quick preset's team before it
    # took front-reach)
    surface = TalentBoundary.load(variant_boundary(cfg, run, "mrta", "no-front-reach"))
    assert surface.speed_quantiles == (0.05, 0.95) and surface.capacity_model == "surface"
    # the wider band starts below the Q05 line at every range, so more of the front's slow designs decode
    r = paper_budget_fronts["mrta"]["range_km"].to_numpy()
    assert (refitted.speed_band(r)[0] < surface.speed_band(r)[0]).all()
    mtime = Path(path).stat().st_mtime_ns
    assert variant_boundary(cfg, run, "mrta", "front-reach") == path and Path(path).stat().st_mtime_ns == mtime


def test_ablate_reuses_the_single_robots_codesign_when_its_own_settings_pin_the_budget(tmp_path):
    """--total-decisions changes the team's budget; a budget that srta.training pins stays the run's, so the
    run's own SRTA co-design is the default (reused), as `codesign progress` reads the ablation folder."""
    from codesign_cli.inputs import ablation_inputs
    from codesign_cli.options import UsageError

    run = _fake_run(tmp_path / "run", "srta")
    cfg = resolve_config("smoke", None, {"srta": {"training": {"ppo": {"total_decisions": 4096}}}, "split": "dev"})
    (run / "config.yaml").write_text(cfg.to_yaml())
    (run / "mrta").mkdir()
    (run / "mrta" / "boundary.json").write_text("{}")
    with pytest.raises(UsageError, match="no co-design training in .*srta"):  # it would reuse the run's
        ablation_inputs(run, "gae-0.95", 2, 8192, "srta")
    team = ablation_inputs(run, "gae-0.95", 2, 8192, "mrta")  # the team's budget did change: retrained
    assert not team.same_budget and team.cfg.training.ppo.total_decisions == 8192


BAD_VARIANTS = {
    "unknown key": {"x": {"description": "d", "overrides": {}, "continue": "default"}},
    "unknown setting": {"x": {"description": "d", "overrides": {"ppo": {"gae_lamda": 0.9}}}},
    "unknown group": {"x": {"description": "d", "overrides": {"optimizer": {"gae_lambda": 0.9}}}},
    "bad value": {"x": {"description": "d", "overrides": {"ppo": {"gae_lambda": "high"}}}},
    "no description": {"x": {"overrides": {}}},
    "continues a later variant": {"x": {"description": "d", "continues": "y"}, "y": {"description": "d"}},
    "continues a continuing variant": {"y": {"description": "d", "continues": "default"},
                                       "x": {"description": "d", "continues": "y"}},
    "unknown capacity model": {"x": {"description": "d", "capacity_model": "cubic"}},
    "a default that overrides": {"default": {"description": "d", "overrides": {"ppo": {"gae_lambda": 0.9}}}},
}


def test_the_variants_are_data_read_from_the_presets_folder():
    from codesign_core.learning.ablation import DEFAULT, VARIANTS, load_variants, variants_from

    assert load_variants() == VARIANTS and next(iter(VARIANTS)) == DEFAULT and len(VARIANTS) > 30
    extra = {"x": {"description": "d", "continues": DEFAULT}}
    assert variants_from({DEFAULT: {"description": "own"}, **extra})["x"].continues == DEFAULT


@pytest.mark.parametrize("case", BAD_VARIANTS)
def test_a_bad_variant_is_refused_with_its_name(case):
    """A variant naming an unknown key or setting, a bad value, a default that overrides something or a
    ``continues`` that does not name an earlier scratch variant is refused with a message naming it."""
    from codesign_core.learning.ablation import variants_from

    with pytest.raises(ValueError, match="'x'|gae_lambda|'default'"):
        variants_from({"default": {"description": "the run's own", "overrides": {}}, **BAD_VARIANTS[case]})
