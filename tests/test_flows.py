"""The Prefect flows end to end (smoke budget), through the CLI."""

from __future__ import annotations

import json

import pytest
import yaml

from codesign_cli.app import main
from codesign_core.env.instance import instance_split
from codesign_core.io import read_table
from codesign_core.talents.boundary import TalentBoundary
from codesign_core.talents.pareto import PARETO_COLUMNS


def _check_case_folder(folder, expected_runs):
    pareto = read_table(folder / "pareto.parquet", table="pareto")
    assert list(pareto.columns) == list(PARETO_COLUMNS) and len(pareto) > 0
    assert set(pareto["run"]) <= set(range(expected_runs))
    boundary = TalentBoundary.load(folder / "boundary.json")
    assert boundary.n_pareto_points == len(pareto)
    assert (folder / "pareto_front.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return pareto


def test_pareto_command_writes_outputs_and_resolved_config(prefect_api, tmp_path):
    out = tmp_path / "pareto"
    assert main(["pareto", "--preset", "smoke", "--out", str(out), "--runs", "3", "--seed", "4"]) == 0
    pareto = _check_case_folder(out, expected_runs=3)
    config = yaml.safe_load((out / "config.yaml").read_text())
    assert config["pareto"]["runs"] == 3 and config["seed"] == 4 and config["preset"] == "smoke"
    # same inputs -> same results (the rerun is served from Prefect's cache)
    again = tmp_path / "again"
    assert main(["pareto", "--preset", "smoke", "--out", str(again), "--runs", "3", "--seed", "4"]) == 0
    assert read_table(again / "pareto.parquet", table="pareto").equals(pareto)
    assert (again / "boundary.json").read_text() == (out / "boundary.json").read_text()
    assert "capacity_envelope" not in json.loads((out / "boundary.json").read_text())  # the paper's surface
    # the front-envelope decoder: the same front, its points in the boundary, every one decoded exactly
    envelope_yaml = tmp_path / "envelope.yaml"
    envelope_yaml.write_text("mrta: {capacity_model: front_envelope}\n")
    envelope = tmp_path / "envelope"
    assert main(["pareto", "--preset", "smoke", "--out", str(envelope), "--runs", "3", "--seed", "4",
                 "--config", str(envelope_yaml)]) == 0
    assert read_table(envelope / "pareto.parquet", table="pareto").equals(pareto)
    boundary = TalentBoundary.load(envelope / "boundary.json")
    assert len(boundary.capacity_envelope) == len(pareto)
    assert (boundary.decoded_capacity(pareto["range_km"].to_numpy(), pareto["speed_kmh"].to_numpy())
            == pareto["capacity"].to_numpy()).all()


def test_run_command_reproduces_both_cases_end_to_end(prefect_api, tmp_path, monkeypatch, capsys):
    from codesign_core.io import read_table as read

    out = tmp_path / "run"
    control = _control_config(tmp_path)
    assert main(["run", "--preset", "smoke", "--out", str(out), "--config", str(control)]) == 0
    printed = capsys.readouterr().out  # the report's headline, in the console too
    assert "MRTA co-design minus nearest-feasible on its talents: 50/5" in printed
    assert printed.count("co-design minus baseline-") == 5 and "P(co-design better)" in printed
    assert "evaluated on the test split" in printed and "SRTA: the best completion is" in printed
    assert "estimated time: about" in printed and "time per stage:" in printed and "  trainings: " in printed
    from codesign_core.reporting.headline import headline_lines, read_headline  # printed from the stored headline
    assert all(line in printed for line in headline_lines(read_headline(out)))
    mrta = _check_case_folder(out / "mrta", expected_runs=6)
    srta = _check_case_folder(out / "srta", expected_runs=6)
    assert srta["capacity"].max() > mrta["capacity"].max()  # SRTA bounds are 3.5x wider
    assert (out / "config.yaml").is_file()
    evaluation = read(out / "evaluation.parquet", "evaluation")
    assert set(evaluation["case"]) == {"mrta", "srta"}
    assert (evaluation.loc[evaluation["case"] == "srta", "n_uavs"] == 1).all()
    # a run reports on the test split, flown by trainings with the test runs' own seeds (1000 and up)
    assert (evaluation["training_seed"] == 1000).all() and (out / "mrta" / "seed-1000" / "codesign").is_dir()
    assert set(instance_split(evaluation["episode_seed"].to_numpy())) == {"test"}
    assert "**Instances: the test split.**" in (out / "report.md").read_text()
    kinds = evaluation.drop_duplicates("policy").set_index("policy")["policy_kind"]
    assert kinds["codesign"] == "codesign" and kinds["ortools"] == "planner" and kinds["nearest"] == "heuristic"
    assert (kinds[[p for p in kinds.index if p.startswith("baseline-")]] == "fixed-talent").all()
    _check_the_same_talents_control(evaluation, (out / "report.md").read_text())
    # one animation per case, embedded in the report: co-design and nearest-feasible side by side
    from PIL import Image

    report = (out / "report.md").read_text()
    for case in ("mrta", "srta"):
        with Image.open(out / "figures" / f"episode_{case}.gif") as gif:
            assert gif.n_frames == 20 and gif.size == (960, 512)
        assert f"](figures/episode_{case}.gif)" in report
    # the single robot plays the team's instances: same task count, same digests
    digests = (evaluation[evaluation["policy"] == "codesign"]
               .groupby(["case", "n_tasks"])["instance_digest"].apply(tuple))
    assert all(digests["mrta", n] == digests["srta", n] for n in evaluation["n_tasks"].unique())
    for case in ("mrta", "srta"):
        policies = set(evaluation.loc[evaluation["case"] == case, "policy"])
        assert {"codesign", "nearest", "edf", "feas-rnd", "ortools", "codesign@best-of-4",
                "feas-rnd@best-of-4", "codesign@aug-8"} <= policies
        assert any(p.startswith("baseline-") for p in policies)
        rows = evaluation[evaluation["case"] == case].pivot_table(
            index=["training_seed", "episode_seed"], columns="policy", values="n_success")
        best = rows["codesign@best-of-4"].dropna()  # played on OR-Tools' instances only
        assert best.index.equals(rows["ortools"].dropna().index)
        assert (best >= rows.loc[best.index, "codesign"]).all(), "the best of 4 includes the greedy rollout"
        augmented = rows["codesign@aug-8"].dropna()  # symmetry 0 is the instance itself
        assert augmented.index.equals(best.index) and (augmented >= rows.loc[best.index, "codesign"]).all()
        # every policy plays the same instances
        seeds = evaluation[evaluation["case"] == case].groupby("policy")["episode_seed"].apply(tuple)
        assert seeds.nunique() == 1
    _check_teams(read(out / "teams.parquet", "teams"), evaluation, (out / "report.md").read_text())
    for case in ("mrta", "srta"):  # the greedy rule over an 11 x 11 grid of the boundary, every scale
        landscape = read(out / case / "landscape.parquet", "landscape")
        assert len(landscape) == 121 * 3 and landscape["completion"].between(0, 1).all()
        assert set(landscape["n_uavs"]) == ({1} if case == "srta" else {5, 10, 15})
        assert (out / "figures" / f"landscape_{case}.png").is_file()
    morphology = read(out / "morphology.parquet", "morphology")
    assert {"codesign"} <= set(morphology["policy"]) and morphology["feasible"].all()
    assert (morphology["capacity"] == morphology["target_capacity"]).all()
    costs = read(out / "costs.parquet", "costs")
    assert {"talent-pareto", "train", "evaluate", "finalize-morphology"} <= set(costs["stage"])
    assert (costs["finished_unix_s"] - costs["started_unix_s"] - costs["wall_s"]).abs().max() < 1e-3
    assert "`codesign@best-of-4`, `feas-rnd@best-of-4`: the policy as a planner" in report
    assert "`codesign@aug-8`: the policy's greedy plan on S images" in report
    report = (out / "report.md").read_text()
    for heading in ("Talent Pareto front", "Task completion on unseen instances", "Designs (paper Table 2)",
                    "Compute cost (paper section 4.G)", "Over training seeds", "Single robot against the team"):
        assert report.count(heading) >= 1, heading
    assert "≈ 0.90" in report  # the paper's number beside ours
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert ({f"{kind}_{case}.png" for kind in ("pareto", "training", "completion") for case in ("mrta", "srta")}
            <= set(figures))
    assert "<table>" in (out / "report.html").read_text()
    _check_report_published_as_artifacts()
    _check_rerun_resumes_without_recomputing(out, tmp_path, evaluation, monkeypatch)
    _check_report_rebuilds_from_tables(out)
    _check_other_configuration_is_refused(out, tmp_path, capsys, control)


# the default suite runs both cases at once (above); `make test-slow` also grows a folder from one case to both
@pytest.mark.slow
def test_a_run_of_one_case_then_of_both_keeps_the_first_cases_trainings(prefect_api, tmp_path, capsys):
    out = tmp_path / "run"
    control = _control_config(tmp_path)
    single = _check_a_run_of_one_case(out, capsys, control)
    assert main(["run", "--preset", "smoke", "--out", str(out), "--config", str(control)]) == 0
    assert {p: p.stat().st_mtime_ns for p in (out / "srta").rglob("checkpoints/*.pt")} == single  # not retrained
    assert set(read_table(out / "evaluation.parquet", "evaluation")["case"]) == {"mrta", "srta"}
    assert main(["progress", str(out)]) == 0
    assert "7 of 7 trainings finished" in capsys.readouterr().out


def _control_config(tmp_path):
    """The end-to-end run's configuration: the single robot also trains the controls at its co-design's talents
    and at the sequential designer's."""
    path = tmp_path / "control.yaml"
    path.write_text("srta: {same_talents_baseline: true, sequential_baseline: true}\n")
    return path


def _check_the_same_talents_control(evaluation, report):
    """``srta.same_talents_baseline``: the single robot's baselines include one flying the co-design's own
    learned talents, evaluated and reported as a baseline is, and explained in the headline; the team has none."""
    for case, expected in (("srta", True), ("mrta", False)):
        rows = evaluation[evaluation["case"] == case]
        assert ("baseline-same-talents" in set(rows["policy"])) is expected
    rows = evaluation[evaluation["case"] == "srta"].drop_duplicates("policy").set_index("policy")
    talents = ["range_km", "speed_kmh", "capacity"]
    flown = rows.loc["baseline-same-talents", talents].to_numpy(dtype=float)
    assert flown == pytest.approx(rows.loc["codesign", talents].to_numpy(dtype=float))
    assert "`baseline-same-talents` (the run's control, not in the paper)" in report
    # the sequential designer's team: picked before any training, the same for every seed, on the front or the grid
    sequential = rows.loc["baseline-sequential", talents].to_numpy(dtype=float)
    assert "## What co-design adds" in report and "| baseline-sequential" in report
    assert sequential[2] == int(sequential[2]) and "baseline-sequential" not in set(
        evaluation.loc[evaluation["case"] == "mrta", "policy"])


def _check_a_run_of_one_case(out, capsys, config):
    """``codesign run --case srta``: the single robot's stages only, a report of it alone, progress that counts
    its trainings only, and ``ablate`` refusing the case it left out. The same folder may then gain the team
    (the caller's run of both cases: what it checks holds for a folder that grew). Returns the single robot's
    checkpoints' modification times."""
    assert main(["run", "--preset", "smoke", "--case", "srta", "--out", str(out), "--config", str(config)]) == 0
    assert (out / "srta" / "seed-1000" / "codesign").is_dir() and not (out / "mrta").exists()
    assert set(read_table(out / "evaluation.parquet", "evaluation")["case"]) == {"srta"}
    assert set(read_table(out / "costs.parquet", "costs")["case"]) == {"srta"}
    report = (out / "report.md").read_text()
    assert "## Single-robot task allocation (SRTA)" in report and "Multi-robot task allocation" not in report
    assert "the run reproduces SRTA only" in report
    capsys.readouterr()
    assert main(["progress", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "4 of 4 trainings finished" in printed and "mrta" not in printed
    assert main(["lab", "ablate", str(out), "--case", "mrta"]) == 2
    assert "reproduced srta only: it has no mrta co-design to ablate" in capsys.readouterr().err
    return {p: p.stat().st_mtime_ns for p in (out / "srta").rglob("checkpoints/*.pt")}


def _check_teams(teams, evaluation, report):
    """Nearest-feasible flies every baseline's talents, on the instances of the evaluation, for each seed."""
    assert set(teams["policy"]) == {"nearest"}
    for case in ("mrta", "srta"):
        rows = evaluation[evaluation["case"] == case]
        baselines = sorted(p for p in set(rows["policy"]) if p.startswith("baseline-"))
        assert sorted(set(teams.loc[teams["case"] == case, "talents_of"])) == baselines
        for baseline in baselines:
            flown = teams[(teams["case"] == case) & (teams["talents_of"] == baseline)]
            learned = rows[rows["policy"] == baseline]
            assert flown[["training_seed", "n_tasks", "episode_seed"]].reset_index(drop=True).equals(
                learned[["training_seed", "n_tasks", "episode_seed"]].reset_index(drop=True))
            assert (flown[["range_km", "speed_kmh", "capacity"]].to_numpy()
                    == learned[["range_km", "speed_kmh", "capacity"]].to_numpy()).all()
    assert report.count("### Talents or policy") == 2 and report.count("### Talent landscape") == 2
    # the headline pairs each case's co-design with the greedy rule and with every fixed-talent baseline
    headline = report.split("## Headline", 1)[1].split("\n## ", 1)[0]
    assert "co-design minus nearest" in headline and headline.count("| baseline-") == 5


def _check_report_published_as_artifacts():
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import ArtifactFilter, ArtifactFilterKey

    keys = ["codesign-report", "completion-mrta", "completion-srta", "designs-mrta", "designs-srta", "compute-costs"]
    with get_client(sync_client=True) as client:
        found = client.read_artifacts(artifact_filter=ArtifactFilter(key=ArtifactFilterKey(any_=keys)))
    assert {artifact.key for artifact in found} == set(keys)
    report = next(artifact for artifact in found if artifact.key == "codesign-report")
    assert "Task completion on unseen instances" in report.data


def _forbid(monkeypatch, target: str):
    def refuse(*args, **kwargs):
        raise AssertionError(f"{target} ran again on a finished run folder")

    monkeypatch.setattr(target, refuse)


def _check_rerun_resumes_without_recomputing(out, tmp_path, evaluation, monkeypatch):
    """The same command again (here in-process, on threads) reuses every finished stage, even with the run
    folder moved and named by a relative path: no cache key holds where the folder is."""
    moved = tmp_path / "moved-run"
    out.rename(moved)
    checkpoints = {p.relative_to(moved): p.stat().st_mtime_ns for p in moved.rglob("checkpoints/*.pt")}
    for target in ("tasks.pareto.run_nsga2", "tasks.evaluate.evaluate_chunk", "tasks.reproduce.finalize_morphology",
                   "codesign_core.evaluation.landscape.evaluate_chunk",
                   "stable_baselines3.PPO.train", "stable_baselines3.PPO.collect_rollouts",
                   # nor are its figures, tables and animations drawn again (tasks/unchanged_outputs.py)
                   "tasks.pareto.plot_talent_front", "tasks.evaluate.plot_completion_boxes",
                   "codesign_core.reporting.render.render_side_by_side"):
        _forbid(monkeypatch, target)
    in_process = tmp_path / "threads.yaml"  # where work runs may change between the runs; results may not
    in_process.write_text("evaluation: {executor: threads}\ntraining: {executor: threads}\n"
                          "srta: {same_talents_baseline: true, sequential_baseline: true}\n")
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--preset", "smoke", "--out", moved.name, "--config", str(in_process)]) == 0
    assert read_table(moved / "evaluation.parquet", "evaluation").equals(evaluation)
    assert {p.relative_to(moved): p.stat().st_mtime_ns for p in moved.rglob("checkpoints/*.pt")} == checkpoints
    monkeypatch.undo()
    moved.rename(out)


def _check_report_rebuilds_from_tables(out):
    (out / "report.md").unlink()
    for figure in (out / "figures").glob("*.png"):
        figure.unlink()
    assert main(["report", str(out)]) == 0
    assert "Task completion on unseen instances" in (out / "report.md").read_text()
    assert (out / "figures" / "completion_srta.png").is_file()


def _check_other_configuration_is_refused(out, tmp_path, capsys, config):
    capsys.readouterr()
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    assert main(["run", "--preset", "smoke", "--out", str(out), "--seed", "5", "--config", str(config)]) == 2
    err = capsys.readouterr().err
    assert "another configuration (seed differ)" in err and "--force" in err and "\n" not in err.strip()
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()} == before


def test_ortools_may_play_only_the_first_instances_of_each_scale(prefect_api, tmp_path):
    from codesign_core.config import resolve_config
    from flows.evaluate import evaluate_policies

    cfg = resolve_config("smoke", overrides={"evaluation": {"scales": ["20x2"], "episodes": 5, "chunk_size": 2,
                                                            "ortools_episodes": 3, "executor": "threads"}})
    paths = evaluate_policies(cfg, ["nearest", "ortools"], [9.0, 30.0, 3.0], str(tmp_path))
    table = read_table(paths["evaluation"], "evaluation")
    nearest, ortools = (table[table["policy"] == name]["episode_seed"].tolist() for name in ("nearest", "ortools"))
    assert len(nearest) == 5 and ortools == nearest[:3]

