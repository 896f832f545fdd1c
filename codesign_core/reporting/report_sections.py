"""The sections of the run report, each a function from the run's tables to Markdown lines or text.

:func:`codesign_core.reporting.report.report_markdown` puts them in order on the page; each one here builds
one part: the headline, the completion and advantage tables, the teams, the landscape, the ablations, the
training budget, and the sentences that state what a run's configuration did.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from codesign_core.config import dotted_items
from codesign_core.evaluation.landscape import landscape_over_scales, share_of_grid_below
from codesign_core.reporting.attribution import STEP_MEANING, attribution_sentence
from codesign_core.reporting.run_results import (
    CODESIGN,
    RunResults,
)
from codesign_core.reporting.tables import (
    policy_kinds,
)
from codesign_core.talents.baselines import SAME_TALENTS
from codesign_core.talents.boundary import BEYOND_DEPTHS, TalentBoundary
from codesign_core.talents.uav_model import MORPHOLOGY_COLUMNS
from codesign_core.vocabulary import TALENT_COLUMNS, format_duration

CASE_TITLES = {"mrta": "Multi-robot task allocation (MRTA)", "srta": "Single-robot task allocation (SRTA)"}


def generalization_markdown(table: pd.DataFrame) -> list[str]:
    def number(value: float) -> str:
        return f"{value:.3f}" if np.isfinite(value) else "n/a"

    shown = pd.DataFrame({
        "scale": [f"{t}/{u}" for t, u in zip(table["n_tasks"], table["n_uavs"])],
        "episodes (all seeds)": table["episodes"], "co-design": table["codesign"].map(number),
        "nearest-feasible": table["nearest"].map(number),
        "co-design minus nearest [95 % CI]": interval_column(table, "difference", missing="n/a"),
        "OR-Tools (its instances)": [
            f"{number(o)} vs co-design {number(c)} on {n}" + (f", {k} time-capped" if k else "") if n else "not played"
            for o, c, n, k in zip(table["ortools"], table["codesign_on_ortools_instances"], table["ortools_instances"],
                                  table["ortools_capped"])],
        "bound": table["bound"].map(number)})
    return ["## Generalization beyond the training scale (MRTA)", "",
            ("Every training seed's co-design, trained at the training scale, and nearest-feasible flying its "
             "talents, on unseen instances of larger teams and task sets (`evaluation.generalization_scales`); "
             "differences are paired by training seed and instance. OR-Tools plays only the first instances of "
             "each scale (`evaluation.generalization_ortools_episodes`), each search capped by "
             "`ortools_time_limit_s`; a capped search is flagged (its plan depends on the machine)."), "",
            markdown_table(shown), ""]


def team_text(talents) -> str:
    """A team (range km, speed km/h, capacity) as the report writes it: ``(9.36 km, 31.3 km/h, 4)``."""
    return f"({talents[0]:.2f} km, {talents[1]:.1f} km/h, {int(talents[2])})"


def self_improvement_text(records: list[dict]) -> str:
    if not records:
        return ""
    first, last = records[0], records[-1]
    text = (f" Self-improvement: {len(records)} rounds; on each round's fresh training instances the greedy "
            f"completion went from {first['greedy_completion']:.3f} to {last['greedy_completion']:.3f} (best of "
            f"{last.get('rollouts', '?')}: {first['best_completion']:.3f} to {last['best_completion']:.3f}), "
            f"{sum(r['wall_s'] for r in records):.0f} s.")
    if "talents" in last and "talents_before" in first:
        moved = sum(r["talents"] != r["talents_before"] for r in records)
        searched = int(last.get("search_episodes", 0)) // max(1, int(last["talent_candidates"]))
        where = (f" on {searched} of its {last['instances']} instances"
                 if "instances" in last and 0 < searched < int(last["instances"]) else "")
        text += (f" Its talent search ({last['talent_candidates']} candidates a round{where}) moved the team in "
                 f"{moved} of them, from {team_text(first['talents_before'])} to {team_text(last['talents'])}.")
    return text


def table_cell(value, form: str | None) -> str:
    """One table cell as text: ``format(value, form)`` for a finite number given a format, else ``str``;
    a ``|`` is escaped (it would end the cell)."""
    if form is not None and isinstance(value, (int, float, np.integer, np.floating)) and np.isfinite(value):
        text = format(value, form)
    else:
        text = str(value)
    return text.replace("|", "\\|")


def markdown_table(frame: pd.DataFrame, formats: dict[str, str] | None = None) -> str:
    """``frame`` as a Markdown (pipe) table through ``DataFrame.to_markdown`` (tabulate), no index.

    Every cell is made text first (:func:`table_cell`, with ``formats[column]`` for numbers of that column), and
    tabulate is told not to re-read numbers (``disable_numparse``) nor strip spaces, so that what the report
    writes (``0.882 [0.873, 0.891]``, ``0.100``) is exactly what the table shows."""
    formats = formats or {}
    cells = [[table_cell(value, formats.get(column)) for value in frame.iloc[:, i]]
             for i, column in enumerate(frame.columns)]
    text = pd.DataFrame(dict(enumerate(cells)), index=range(len(frame)), columns=range(frame.shape[1]))
    headers = [str(column).replace("|", "\\|") for column in frame.columns]
    return text.to_markdown(index=False, headers=headers, disable_numparse=True, preserve_whitespace=True)


def completion_markdown(summary: pd.DataFrame) -> str:
    shown = pd.DataFrame({
        "scale": [f"{t}/{u}" for t, u in zip(summary["n_tasks"], summary["n_uavs"])],
        "policy": summary["policy"],
        "episodes": summary["episodes"],
        "mean [95 % CI]": interval_column(summary, "mean", ".3f", "ci_low", "ci_high"),
        "median": summary["median"].map(lambda x: f"{x:.3f}"),
        "bound": summary["reachability_bound"].map(lambda x: f"{x:.3f}"),
        "paper median": summary["paper_median"],
    })
    return markdown_table(shown)


def advantage_markdown(advantage: pd.DataFrame) -> str:
    shown = pd.DataFrame({
        "scale": [f"{t}/{u}" for t, u in zip(advantage["n_tasks"], advantage["n_uavs"])],
        "co-design minus": advantage["reference"],
        "mean difference [95 % CI]": interval_column(advantage, "mean_difference", low="ci_low", high="ci_high"),
        "wins / ties / losses": [f"{w} / {t} / {loss}" for w, t, loss in
                                 zip(advantage["wins"], advantage["ties"], advantage["losses"])],
    })
    return markdown_table(shown)


def design_markdown(designs: pd.DataFrame) -> str:
    columns = {"policy": "policy", "target_range_km": "target range km", "target_speed_kmh": "target speed km/h",
               "target_capacity": "target capacity", "range_km": "range km", "speed_kmh": "speed km/h",
               "capacity": "capacity", "error": "error"}
    columns |= {name: name for name in MORPHOLOGY_COLUMNS if name != "packages"}
    shown = designs[[c for c in columns if c in designs]].rename(columns=columns)
    formats = {name: ".3f" for name in shown.columns} | {"error": ".1e", "target capacity": ".0f", "capacity": ".0f",
                                                         "motor_power_w": ".0f", "battery_energy_wh": ".0f"}
    return markdown_table(shown, formats)


def front_summary(front: pd.DataFrame, boundary: TalentBoundary) -> str:
    spans = (f"range {front['range_km'].min():.1f}-{front['range_km'].max():.1f} km, speed "
             f"{front['speed_kmh'].min():.1f}-{front['speed_kmh'].max():.1f} km/h, "
             f"{front['capacity'].min():.0f}-{front['capacity'].max():.0f} packages")
    low, high = boundary.speed_quantiles
    text = (f"{len(front)} Pareto designs ({spans}); speed band between the Q{100 * low:g} and Q{100 * high:g} "
            f"lines; capacity surface of degree {boundary.capacity_degree}"
            f"{'' if boundary.capacity_quantile is None else f' fitted to the {boundary.capacity_quantile:g} quantile'}"
            f", R² {boundary.capacity_r2:.3f}")
    if boundary.capacity_model == "front_envelope":
        text += (f"; decoded capacity from the front's envelope instead (the most packages of a Pareto design with no "
                 f"less range and speed, {len(boundary.capacity_envelope)} corners)")
    if np.isfinite(boundary.beyond_front_fraction):
        deep = dict(zip(BEYOND_DEPTHS, boundary.beyond_front_deep))
        text += (f"; of {boundary.beyond_front_samples:,} decoded talents, "
                 f"{100 * boundary.beyond_front_fraction:.1f} % "
                 f"dominate a Pareto point ({100 * deep.get(0.01, np.nan):.1f} % by more than 1 %)")
    return text + "."


def learned_talents(history: pd.DataFrame) -> str:
    last = history.iloc[-1]
    text = (f"{last['talent_range_km']:.2f} km, {last['talent_speed_kmh']:.1f} km/h, "
            f"{last['talent_capacity']:.0f} packages after {int(last['decisions']):,} decisions")
    if np.isfinite(last.get("talent_y1", np.nan)):  # learned talents (a fixed-talent run has none)
        text += f" (talent std in y space {last['talent_std_y1']:.3f} / {last['talent_std_y2']:.3f})"
    return text


def teams_trained(cases: list[str], training: dict) -> str:
    """The trainings' scale per case the run reproduced (a run of one case says so: ``cases``)."""
    teams = {"mrta": f"{training.get('n_uavs')} UAVs for MRTA", "srta": "1 UAV for SRTA"}
    shown = f"{training.get('n_tasks')} tasks, " + ", ".join(teams[case] for case in cases)
    return shown if len(cases) > 1 else f"{shown}; the run reproduces {cases[0].upper()} only"


def ortools_budget(evaluation: dict) -> str:
    if "ortools_solution_limit" in evaluation:
        return (f"{evaluation['ortools_solution_limit']} solutions "
                f"(capped at {evaluation.get('ortools_time_limit_s')} s)")
    return f"{evaluation.get('ortools_time_limit_s')} s"


def network_statement(training: dict) -> str:
    """Which policy network and learning settings produced the run's numbers (``training``: the grouped
    training section of a run's configuration)."""
    shape, ppo = training.get("network") or {}, training.get("ppo") or {}
    improving = training.get("self_improvement") or {}
    network = ("the GCAPCN encoder and attention decoder plus a decision-feature MLP in the pointer (distance, "
               "deadline slack, range margin; this project's default, not in the paper)"
               if shape.get("decision_features", True) else
               "the paper's network: GCAPCN encoder and attention decoder only")
    talent_log_prob = ("at every decision (the authors' code)" if ppo.get("talent_log_prob_every_decision")
                       else "at the design step only (the paper)")
    rounds = int(improving.get("rounds") or 0)
    symmetries = int(improving.get("symmetries") or 1)
    images = (f" over {symmetries} symmetric images of each instance (each image's first rollout arg-max)"
              if symmetries > 1 else "")
    offsets = [int(o) for o in improving.get("capacity_offsets") or [0]]
    teams = [("its own team" if o == 0 else
              f"its team with {abs(o)} package{'s' if abs(o) > 1 else ''} {'less' if o < 0 else 'more'}")
             for o in offsets]
    mix = (f", flown by {teams[0]}" if len(teams) == 1 else
           f", split evenly over {', '.join(teams[:-1])} and {teams[-1]}") if offsets != [0] else ""
    improvement = (f" After PPO, every learned policy self-improved for {rounds} rounds, cloning its best of "
                   f"{improving.get('rollouts')} sampled rollouts{images} on "
                   f"{improving.get('instances')} training instances per round{mix} (not in the "
                   "paper; docs/training.md)." if rounds else "")
    return (f"Policy network: {network}; width {shape.get('width')}, {shape.get('encoder_layers')} encoder "
            f"layers. Talent log-probability counted {talent_log_prob}; GAE lambda {ppo.get('gae_lambda')}; "
            f"{training.get('seeds', 1)} training seed(s) per learned policy.{improvement}")


def single_robot_training(cfg: dict) -> str:
    """The settings in which the single robot's trainings differ (``srta.training``), as a sentence."""
    overrides = (cfg.get("srta") or {}).get("training") or {}
    if not overrides:
        return ""
    shown = ", ".join(f"`{key}: {value}`" for key, value in dotted_items(overrides))
    return f" The single robot's trainings differ in {shown}."


def budget_markdown(budget: pd.DataFrame) -> list[str]:
    """The training budget by phase (:func:`codesign_core.reporting.budget.phase_budget`) beside the paper's."""
    if budget.empty:
        return []

    def count(value: float, estimated: bool = False) -> str:
        return "n/a" if not np.isfinite(value) else ("≈ " if estimated else "") + f"{value:,.0f}"

    shown = pd.DataFrame({
        "case": budget["case"], "phase": budget["phase"], "trainings": budget["trainings"],
        "episodes": [count(v) for v in budget["episodes"]],
        "decisions": [count(v, e) for v, e in zip(budget["decisions"], budget["decisions_estimated"])],
        "wall time": budget["wall_s"].map(format_duration),
        "core time": [format_duration(v) if np.isfinite(v) else "n/a" for v in budget["cpu_s"]],
        "episodes / decisions per training": [
            f"{count(e)} / {count(d, est)}" for e, d, est in
            zip(budget["episodes_per_training"], budget["decisions_per_training"], budget["decisions_estimated"])],
        "paper per training": ["none" if not np.isfinite(e) else f"{count(e)} / {count(d)}"
                               for e, d in zip(budget["paper_episodes"], budget["paper_decisions"])]})
    return ["### Training budget by phase", "",
            ("What every phase of the run's trainings simulated and cost, summed over the trainings of a case, "
             "from each training's own records: the warm start (the teacher plans every episode it shows), PPO, "
             "the rounds (K sampled rollouts of every round instance) and the rounds' talent search (a greedy "
             "episode per candidate team and instance). The paper trains with PPO alone, so a budget compared "
             "with the paper's counts every phase, not PPO's decisions only. Core time is the training "
             "processes' CPU time; ≈ marks decisions estimated from the kept rollouts' length."),
            "", markdown_table(shown), ""]


def seed_markdown(aggregates: pd.DataFrame, improvements: pd.DataFrame) -> list[str]:
    runs = int(aggregates["n_runs"].max()) if len(aggregates) else 0
    lines = ["### Over training seeds", "",
             (f"{runs} training seed(s) per learned policy (heuristics and OR-Tools fly each seed's learned "
              "talents). A seed's score on a scale is its mean completion over the scale's instances; "
              "interquartile mean (IQM) and mean of these scores over seeds and scales, with "
              "stratified-bootstrap 95 % intervals over seeds (scales as strata), and the probability that "
              "the co-design's seed scores beat each other policy's (Agarwal et al. 2021, the rliable "
              "methods).")]
    if runs < 2:
        lines[-1] += (" **With one training seed these intervals reflect the evaluation instances only: "
                      "they support no claim about training.**")
    shown = pd.DataFrame({
        "policy": aggregates["policy"], "seeds": aggregates["n_runs"], "scales": aggregates["n_tasks"],
        "IQM [95 % CI]": interval_column(aggregates, "iqm", ".3f"),
        "mean [95 % CI]": interval_column(aggregates, "mean", ".3f")})
    lines += ["", markdown_table(shown), ""]
    if len(improvements):
        better = pd.DataFrame({
            "co-design better than": improvements["policy"],
            "P(improvement) [95 % CI]": interval_column(improvements, "probability_of_improvement", ".2f", "poi_low",
                                                   "poi_high")})
        lines += [markdown_table(better), ""]
    return lines


def trained_teams(run: RunResults, case: str) -> dict[str, np.ndarray]:
    """Label -> the talents (n, 3) every training seed's co-design and each baseline flew in the evaluation."""
    rows = run.evaluation[run.evaluation["case"] == case]
    teams = {CODESIGN: rows.loc[rows["policy"] == CODESIGN, ["training_seed", *TALENT_COLUMNS]]}
    kinds = policy_kinds(rows)
    for name in sorted(p for p, kind in kinds.items() if kind == "fixed-talent"):
        teams[name] = rows.loc[rows["policy"] == name, ["training_seed", *TALENT_COLUMNS]]
    return {name: frame.drop_duplicates("training_seed")[list(TALENT_COLUMNS)].to_numpy(dtype=float)
            for name, frame in teams.items() if len(frame)}


def landscape_markdown(run: RunResults, case: str, figures: dict[str, Path]) -> list[str]:
    """Where the trained teams lie on the greedy rule's landscape (:mod:`codesign_core.evaluation.landscape`)."""
    landscape = run.landscapes[case]
    grid = landscape_over_scales(landscape)
    best = grid.loc[grid["completion"].idxmax()]
    points, episodes = math.isqrt(len(grid)), int(landscape["episodes"].max())
    envelope = run.boundaries[case].capacity_model == "front_envelope"
    decoder = "front's envelope" if envelope else "capacity surface"
    lines = ["### Talent landscape", "",
             (f"Nearest-feasible flies each point of a {points} x {points} grid of the talent boundary (y in "
              f"[0, 1]², range then speed within its band; the capacity follows from the {decoder}) on the "
              f"evaluation's instances ({episodes} per scale), averaged over the scales. The best grid point, "
              f"({best['range_km']:.2f} km, {best['speed_kmh']:.1f} km/h, {int(best['capacity'])} packages), "
              f"completes {best['completion']:.3f}; the median point {grid['completion'].median():.3f}. Each "
              "trained team, flown by the same rule on the same instances (per training seed; the share of "
              "grid points it beats):"), ""]
    rows = run.evaluation[run.evaluation["case"] == case]
    flown = {CODESIGN: rows[rows["policy"] == "nearest"]}
    if run.teams is not None:
        teams = run.teams[(run.teams["case"] == case) & (run.teams["policy"] == "nearest")]
        flown |= {name: group for name, group in teams.groupby("talents_of", sort=True)}
    for name, group in flown.items():
        per_seed = group.groupby("training_seed").agg(
            completion=("completion_rate", "mean"), **{c: (c, "first") for c in TALENT_COLUMNS})
        cells = [f"seed {s}: ({r.range_km:.2f} km, {r.speed_kmh:.1f} km/h, {int(r.capacity)}) "
                 f"{r.completion:.3f}, above {share_of_grid_below(landscape, r.completion):.0%}"
                 for s, r in per_seed.iterrows()]
        lines.append(f"- `{name}`: " + "; ".join(cells))
    lines.append("")
    if f"landscape_{case}" in figures:
        lines += [f"![{case} talent landscape](figures/{figures[f'landscape_{case}'].name})", ""]
    return lines


def teams_by_seed(rows: pd.DataFrame, policy: str) -> str:
    """The team ``policy`` flew per training seed in evaluation ``rows``, seeds that flew the same team
    together: ``seeds 0, 2: (9.36 km, 31.3 km/h, 4); seed 1: (10.53 km, 29.2 km/h, 3)``; empty without rows.
    A run picks each seed's baselines around that seed's learned team, so one baseline label may stand for
    several teams."""
    rows = rows[rows["policy"] == policy]
    if "training_seed" not in rows:
        rows = rows.assign(training_seed=0)
    teams: dict[str, list[int]] = {}
    for seed, team in rows.groupby("training_seed", sort=True)[list(TALENT_COLUMNS)].first().iterrows():
        teams.setdefault(team_text(team.to_numpy()), []).append(int(seed))
    return "; ".join(f"seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}: {text}"
                     for text, seeds in teams.items())


SPLIT_TEXT = {
    "test": ("**Instances: the test split.** Every number below is on held-out test instances that no choice of "
             "this project saw (levers, presets and candidates are chosen on the dev split), flown by policies "
             "trained with seeds no selection used."),
    "dev": ("**Instances: the dev split.** The instances every choice of this project (levers, presets, "
            "candidates) is made on: these numbers are for choosing, not claims; `codesign run` reports on the "
            "test split by default."),
    "mixed": "**Instances: mixed splits.** The evaluation holds instances of more than one split: compare nothing.",
}


def split_markdown(split: str) -> list[str]:
    return [SPLIT_TEXT[split], ""]


def attribution_markdown(tables: dict[str, pd.DataFrame]) -> list[str]:
    """The section "What co-design adds": per case, each step's team, completion, lead over nearest-feasible
    on its own team and the co-design minus it (:mod:`codesign_core.reporting.attribution`), then the sentence."""
    if not tables:
        return []
    lines = ["## What co-design adds", "",
             ("Which step put the co-design where it is: talent-infused PPO alone (its checkpoint before the "
              "rounds), the rounds' talent search, or simply good talents? Each row is a learned policy of the "
              "run, over its training seeds; *minus nearest* is its lead over nearest-feasible flying its own "
              "team, *co-design minus it* the final co-design's lead over it (both paired by training seed and "
              "instance, t intervals with the seeds' and the instances' variance), and P(co-design better) "
              "compares training seeds (runs counted as co-design vs it)."), ""]
    for case, table in tables.items():
        shown = pd.DataFrame({
            "step": [STEP_MEANING[step] for step in table["step"]], "policy": table["policy"],
            "seeds": table["seeds"],
            "team (mean over seeds)": [f"({r:.2f} km, {v:.1f} km/h, {c:.3g})"
                                       for r, v, c in table[list(TALENT_COLUMNS)].to_numpy()],
            "completion": table["completion"],
            "minus nearest on its team [95 % CI]": interval_column(table, "minus_nearest", missing="n/a"),
            "co-design minus it [95 % CI]": interval_column(table, "codesign_minus", missing="—"),
            "P(co-design better) [95 % CI] (runs)": [
                "—" if not np.isfinite(p) else f"{p:.2f} [{lo:.2f}, {hi:.2f}] ({int(a)} vs {int(b)})"
                for p, lo, hi, a, b in zip(table["p_codesign_better"], table["p_low"], table["p_high"],
                                           table["runs_codesign"].fillna(0), table["runs_other"].fillna(0))]})
        lines += [f"**{CASE_TITLES[case]}.**", "", markdown_table(shown, {"completion": ".3f"}), "",
                  attribution_sentence(table, case), ""]
    return lines


def headline_markdown(tables: dict[str, tuple[pd.DataFrame, pd.DataFrame]],
                       evaluation: pd.DataFrame | None = None) -> list[str]:
    """The headline (:mod:`codesign_core.reporting.headline`, :func:`headline_tables`): per case, the co-design
    against the greedy rule on its own talents and against the solver per scale, then against each
    fixed-talent baseline; with the run's ``evaluation``, the team each policy flew per training seed."""
    lines = []
    for case, (greedy, against) in tables.items():
        lines += [f"**{CASE_TITLES[case]}.**", ""]
        rows = None if evaluation is None else evaluation[evaluation["case"] == case]
        if rows is not None and (teams := teams_by_seed(rows, CODESIGN)):
            lines += [f"The co-design's learned team: {teams}.", ""]
        if len(greedy):
            shown = pd.DataFrame({
                "scale": [f"{t}/{u}" for t, u in zip(greedy["n_tasks"], greedy["n_uavs"])],
                "seeds": greedy["seeds"], "pairs": greedy["pairs"], "co-design": greedy["codesign"],
                "nearest-feasible on its talents": greedy["nearest"],
                "co-design minus nearest [95 % CI]": interval_column(greedy, "minus_nearest"),
                "nearest-to-OR-Tools gap closed [95 % CI]": [
                    f"{share:+.0%} [{low:+.0%}, {high:+.0%}] ({n} instances)" if np.isfinite(share) else "n/a"
                    for share, low, high, n in zip(greedy["gap_closed"], greedy["gap_closed_low"],
                                                   greedy["gap_closed_high"], greedy["ceiling_instances"])]})
            lines += [markdown_table(shown, {"co-design": ".3f", "nearest-feasible on its talents": ".3f"}), ""]
        if len(against):
            shown = pd.DataFrame({
                "co-design against": against["baseline"], "seeds": against["seeds"], "pairs": against["pairs"],
                "co-design minus it [95 % CI]": interval_column(against, "minus_baseline"),
                "P(co-design better) [95 % CI]": interval_column(against, "p_better", ".2f")})
            if rows is not None:
                shown["its team per training seed"] = [teams_by_seed(rows, b) for b in against["baseline"]]
            lines += [markdown_table(shown), ""]
            if f"baseline-{SAME_TALENTS}" in set(against["baseline"]):
                lines += [(f"`baseline-{SAME_TALENTS}` (the run's control, not in the paper): a fixed-talent training "
                           "at each co-design's own learned talents, trained as the other baselines are. The two fly "
                           "the same team, so the co-design minus it is what learning the talents together with the "
                           "allocation does to the allocation policy."), ""]
    if not lines:
        return []
    return ["## Headline", "",
            ("Does the learned allocation beat the greedy rule, how much of the way to the solver does it go, "
             "and does co-designing the talents beat fixing them? The co-design minus nearest-feasible flying "
             "the co-design's own talents, per scale, paired by training seed and instance (a t interval "
             "with both the seeds' and the instances' variance); the share of the nearest-to-OR-Tools gap it "
             "closes on the instances OR-Tools played; the co-design minus each fixed-talent baseline (scales "
             "pooled) and the probability that a co-design training seed beats a baseline's (training seeds resampled, "
             "scales as strata). A run picks each seed's baselines around that seed's own learned team, so a "
             "baseline's label may stand for several teams: its table says which team each seed flew. The "
             "sections below have the details."), "", *lines]


def interval_column(table: pd.DataFrame, column: str, form: str = "+.3f", low: str | None = None,
               high: str | None = None, missing: str | None = None) -> list[str]:
    """``column`` with its interval (columns ``low`` and ``high``, by default ``<column>_low`` and
    ``<column>_high``), one cell per row of ``table``; ``missing`` (if given) where the value is not finite."""
    lows, highs = table[low or f"{column}_low"], table[high or f"{column}_high"]
    return [missing if missing is not None and not np.isfinite(m) else f"{m:{form}} [{lo:{form}}, {hi:{form}}]"
            for m, lo, hi in zip(table[column], lows, highs)]


def team_markdown(table: pd.DataFrame) -> list[str]:
    """The talents-or-policy table (:func:`codesign_core.reporting.teams.team_comparison`)."""
    if table.empty:
        return []

    shown = pd.DataFrame({
        "team": table["team"], "seeds": table["seeds"], "pairs": table["pairs"],
        "nearest on it": table["nearest"].map("{:.3f}".format),
        "its policy": table["learned"].map("{:.3f}".format),
        "its policy minus nearest [95 % CI]": interval_column(table, "lift", missing=""),
        "co-design's team minus it, nearest flying both [95 % CI]": interval_column(table, "team_difference",
                                                                                     missing=""),
        "co-design minus its policy [95 % CI]": interval_column(table, "policy_difference", missing="")})
    return ["### Talents or policy", "",
            ("Nearest-feasible flies every learned policy's team on the same instances, for every training "
             "seed. The co-design's lead over a baseline (last column) is the lead its talents give the "
             "greedy rule (the team difference) plus its policy's lift over the greedy rule on its own team "
             "minus the baseline's. Paired by training seed and instance; t intervals "
             "with both the seeds' and the instances' variance."), "", markdown_table(shown), ""]


def nested_markdown(table: pd.DataFrame, summary: dict) -> list[str]:
    shown = pd.DataFrame({
        "policy": table["policy"], "kind": table["kind"],
        "talents": [f"{r:.2f} km, {v:.1f} km/h, {c:.0f}" for r, v, c in
                    zip(table["range_km"], table["speed_kmh"], table["capacity"])],
        "completion [95 % CI]": interval_column(table, "mean", ".3f", "ci_low", "ci_high"),
        "training": table["training_wall_s"].map(format_duration),
    })
    low, high = summary["codesign_minus_best_candidate_ci"]
    return ["## Nested co-design (docs/design.md §8)", "",
            (f"{summary['candidates']} fixed-talent trainings on Pareto designs spread over the MRTA front, "
            f"evaluated with the co-design on the same instances at the training scale. Cost ratio "
            f"{summary['cost_ratio']:.1f} (their training time / the co-design's; the paper estimates "
            f"{summary['paper_estimated_cost_ratio']:.0f}). Best candidate: `{summary['best_candidate']}`"
            f"{' (the one nearest the co-designed talents)' if summary['best_is_nearest_candidate'] else ''}; "
            f"co-design minus it: {summary['codesign_minus_best_candidate']:+.3f} [{low:+.3f}, {high:+.3f}]."), "",
            markdown_table(shown), ""]


def ablation_markdown(table: pd.DataFrame, case: str = "mrta") -> list[str]:
    shown = pd.DataFrame({
        "variant": table["variant"], "what it changes": table["description"], "seeds": table["seeds"],
        "IQM [95 % CI]": interval_column(table, "iqm", ".3f", missing=""),
        "mean [95 % CI]": interval_column(table, "mean", ".3f", missing=""),
        "default minus variant [95 % CI]": interval_column(table, "default_minus_variant", low="difference_low",
                                                      high="difference_high", missing=""),
        "P(default > variant) [95 % CI]": interval_column(table, "p_default_better", ".2f", missing=""),
        "variant minus nearest-feasible on its team [95 % CI]": interval_column(table, "minus_nearest", missing="")})
    instances = int(table["pairs"].max() // max(int(table["seeds"].max()), 1))
    title = "## Ablations (docs/ablations.md)" if case == "mrta" else f"## Ablations of the {case.upper()} co-design"
    return [title, "",
            (f"The {case.upper()} co-design retrained with one setting changed, "
             f"{int(table['seeds'].min())} training seed(s) per variant, every variant on the same {instances} "
             "instances of the **dev split** (an ablation is a choice: it never plays the test split) "
             f"({int(table['cells'].iloc[0])} scales). IQM and mean over seeds and scales with stratified-bootstrap "
             "intervals over seeds; *default minus variant* and *minus nearest-feasible* (the greedy rule flying "
             "the variant's own learned talents) are paired by training seed and instance (t intervals with "
             "the seeds' and the instances' variance); P(default > variant) is the probability of improvement "
             "over seeds (rliable)."), "",
            markdown_table(shown), ""]


def baseline_ablation_markdown(table: pd.DataFrame) -> list[str]:
    """Each variant against the run's fixed-talent baselines
    (:func:`codesign_core.learning.ablation.baseline_comparison`)."""
    if table.empty:
        return []
    shown = pd.DataFrame({
        "variant": table["variant"], "baseline": table["baseline"], "seeds": table["seeds"],
        "variant minus baseline [95 % CI]": interval_column(table, "variant_minus_baseline", low="difference_low",
                                                       high="difference_high"),
        "P(variant > baseline) [95 % CI]": interval_column(table, "p_variant_better", ".2f")})
    return [("Every variant against the run's own fixed-talent baselines, each flying its talents, on the "
             "training seeds the run finished them for and the same instances (paired by seed and instance; "
             "P over seeds, rliable)."), "", markdown_table(shown), ""]


def best_of_note(evaluation: pd.DataFrame, case: str) -> list[str]:
    """What a ``@best-of-K`` or ``@aug-S`` row is, when the case has one."""
    policies = list(dict.fromkeys(evaluation.loc[evaluation["case"] == case, "policy"]))
    sampled = [p for p in policies if "@best-of-" in p]
    augmented = [p for p in policies if "@aug-" in p]
    lines = []
    if sampled:
        lines += [(f"`{'`, `'.join(sampled)}`: the policy as a planner, K rollouts per instance and the one with the "
                   "most successes kept (for a trained policy its greedy rollout and K - 1 sampled from its task "
                   "distribution; for Feas-RND K random ones, the compute-matched baseline). Like OR-Tools it sees "
                   "the instance before flying; the rows without the suffix are the policies as they fly, one "
                   "decision at a time."), ""]
    if augmented:
        lines += [(f"`{'`, `'.join(augmented)}`: the policy's greedy plan on S images of each instance under the "
                   "symmetries of the square (rotations and reflections: the same problem, other coordinates), "
                   "the best kept (POMO's augmentation; a planner, with no sampling)."), ""]
    return lines


def cost_markdown(costs: pd.DataFrame) -> str:
    shown = pd.DataFrame({"stage": costs["stage"], "wall time": costs["wall_s"].map(format_duration),
                          "detail": costs["detail"], "paper": costs["paper"]})
    return markdown_table(shown)
