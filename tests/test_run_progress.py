"""``codesign progress`` (codesign_core/run_progress.py): where each training of a run folder stands, read
from its files alone."""

from __future__ import annotations

import json
import shutil

import pytest

from codesign_cli.app import main
from codesign_core.config import resolve_config


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    """A smoke run folder whose MRTA seed-0 co-design has finished and nothing else has started."""
    from codesign_core.learning.training import train
    from tests.helpers import BOUNDARY

    cfg = resolve_config("smoke", None, {"split": "dev"})  # a dev run: training seed 0
    run = tmp_path_factory.mktemp("progress") / "run"
    run.mkdir()
    (run / "config.yaml").write_text(cfg.to_yaml())
    settings = cfg.for_case("mrta").training.updated({"self_improvement": {"rounds": 1, "instances": 4, "rollouts": 2}})
    train(settings, run / "mrta" / "seed-0" / "codesign", boundary=BOUNDARY, seed=0)
    return run


def test_progress_reads_each_planned_training_and_counts_the_baselines_not_yet_picked(run_folder, tmp_path):
    from codesign_core.run_progress import run_progress

    run = run_folder
    progress = run_progress(run)  # the run's config plans no rounds: the finished rounds count, not the budget
    codesign, srta = progress.trainings
    assert (codesign.case, codesign.training_seed, codesign.policy) == ("mrta", 0, "codesign")
    assert codesign.updates == codesign.total_updates == 2 and codesign.rounds == 1
    assert codesign.finished and codesign.state == "finished" and codesign.wall_s > 0
    assert codesign.wall_s == codesign.ppo_s + codesign.rounds_s and codesign.phase_left_s is None  # no warm start
    assert codesign.started and not (run / "srta" / "seed-0" / "codesign").exists()  # made when it starts
    assert codesign.talents is not None and codesign.greedy is not None
    assert (srta.case, srta.updates, srta.state) == ("srta", 0, "not started")
    assert progress.unpicked_baselines == 3 and progress.planned == 5 and progress.finished == 1
    assert not progress.evaluated and not progress.reported

    partial = tmp_path / "run"
    shutil.copytree(run, partial)
    folder = partial / "mrta" / "seed-0" / "codesign"
    shutil.copytree(folder, partial / "mrta" / "seed-0" / "baseline-more-capacity-more-speed")
    (folder / "checkpoints" / "update_000002.pt").unlink()  # back at its first PPO update
    progress = run_progress(partial)
    assert [(t.policy, t.state, t.updates) for t in progress.trainings[:2]] == [
        ("codesign", "in PPO", 1), ("baseline-more-capacity-more-speed", "finished", 2)]
    assert progress.unpicked_baselines == 2
    back = progress.trainings[0]  # one of two updates done: one more at the pace of the first
    assert back.ppo_s > 0 and back.phase_left_s == pytest.approx(back.ppo_s)


def test_a_training_in_its_warm_start_or_its_rounds_says_so_and_how_long_its_phase_has_left(tmp_path):
    import math

    from codesign_core.run_folder import RunFolderError
    from codesign_core.run_progress import training_progress

    settings = resolve_config("quick").training  # warm-starts from OR-Tools, then its rounds
    rounds_total = settings.self_improvement.rounds
    folder = tmp_path / "codesign"
    assert training_progress(folder, settings, "mrta", 0).state == "not started"
    folder.mkdir()
    warming = training_progress(folder, settings, "mrta", 0)
    assert (warming.state, warming.warm_start, warming.phase_left_s) == ("in its warm start", "ortools", None)
    (folder / "imitation.json").write_text(json.dumps({"decisions": 10, "wall_s": 30.0}))
    warmed = training_progress(folder, settings, "mrta", 0)
    assert warmed.state == "in PPO" and warmed.warm_start_s == warmed.wall_s == 30.0
    from codesign_core.run_progress import RunProgress, progress_lines

    line = progress_lines(RunProgress(tmp_path, "quick", [warmed], {}, False, False, None))[1]
    assert line == f"  mrta seed 0 codesign: in PPO, PPO 0/100, rounds 0/{rounds_total}; team -; 30.0 s"
    (folder / "imitation.json").write_text("[1, 2]")
    with pytest.raises(RunFolderError, match="not a warm-start record"):
        training_progress(folder, settings, "mrta", 0)
    # past PPO, 4 rounds at 10 s each: the others, at 10 s each, left
    rounds = tmp_path / "rounding"
    (rounds / "checkpoints").mkdir(parents=True)
    last = math.ceil(settings.ppo.total_decisions / settings.ppo.decisions_per_update)
    (rounds / "checkpoints" / f"update_{last:06d}.pt").write_bytes(b"")
    (rounds / "self_improvement.json").write_text(json.dumps([{"round": k, "wall_s": 10.0} for k in range(1, 5)]))
    improving = training_progress(rounds, settings, "mrta", 0)
    assert (improving.state, improving.rounds, improving.phase_left_s) == ("self-improving", 4,
                                                                            10.0 * (rounds_total - 4))


def test_the_training_left_is_each_unfinished_trainings_pace_less_its_time_so_far_side_by_side(tmp_path):
    from codesign_core.run_progress import RunProgress, TrainingProgress, progress_lines

    def training(case: str, policy: str, updates: int, ppo_s: float) -> TrainingProgress:
        return TrainingProgress(case, 0, policy, updates, 10, 0, 0, None, ppo_s=ppo_s, started=updates > 0)

    finished = [training("mrta", "codesign", 10, 600.0), training("mrta", "baseline-a", 10, 300.0)]
    running = training("mrta", "codesign", 5, 200.0)  # its pace: 400 s more (its PPO alone: 200 s more)
    slow = training("mrta", "codesign", 2, 500.0)  # behind the pace: its PPO's own 2,000 s more count
    srta = training("srta", "codesign", 0, 0.0)  # no SRTA training has finished: the mean of all, 450 s
    progress = RunProgress(tmp_path, "quick", [*finished, running, slow, srta], {"mrta": 2}, False, False, parallel=2)
    assert progress.pace_s("mrta", "baseline") == 300.0 and progress.pace_s("srta", "baseline") == 450.0
    assert progress.training_left_s == pytest.approx((400 + 2000 + 450 + 2 * 300) / 2)
    assert "  training left: about 28.8 min, at the pace of the finished trainings, 2 side by side" in \
        progress_lines(progress)
    one_left = RunProgress(tmp_path, "quick", [*finished, running], {}, False, False, parallel=2)
    assert one_left.training_left_s == pytest.approx(400)  # one training left runs alone
    done = RunProgress(tmp_path, "quick", finished, {}, True, True, parallel=2)
    assert done.training_left_s == 0 and not any("training left" in line for line in progress_lines(done))
    nothing_yet = RunProgress(tmp_path, "quick", [running], {"mrta": 1}, False, False, parallel=2)
    assert nothing_yet.training_left_s is None
    assert "  training left: estimated once a training has finished" in progress_lines(nothing_yet)


def test_the_progress_command_prints_a_line_per_training_and_refuses_what_is_not_a_run(run_folder, tmp_path,
                                                                                          capsys):
    run = run_folder
    assert main(["progress", str(run)]) == 0
    printed = capsys.readouterr().out
    assert "1 of 5 trainings finished" in printed and "mrta seed 0 codesign: finished, PPO 2/2; team" in printed
    assert "srta seed 0 codesign: not started" in printed and "3 baseline training(s) not yet picked" in printed
    assert main(["progress", str(tmp_path)]) == 2
    assert "not a run folder" in capsys.readouterr().err
    broken = tmp_path / "broken"
    shutil.copytree(run, broken)
    (broken / "mrta" / "seed-0" / "codesign" / "self_improvement.json").write_text(json.dumps({"round": 1}))
    assert main(["progress", str(broken)]) == 2
    assert "is not a self-improvement record" in capsys.readouterr().err


def test_progress_says_whether_a_command_writes_the_run_now(run_folder, tmp_path, capsys):
    import os
    import socket
    import subprocess
    import sys

    from codesign_core.output_folder import LOCK, active_writer, folder_lock

    run = tmp_path / "run"
    shutil.copytree(run_folder, run)
    assert active_writer(run) is None  # never locked
    assert main(["progress", str(run)]) == 0
    assert "not running: no command writes this folder now" in capsys.readouterr().out
    with folder_lock(run, "codesign run --preset smoke --out run"):  # as a running command holds it
        assert active_writer(run).startswith(f"pid {os.getpid()} since ")
        assert main(["progress", str(run)]) == 0
        printed = capsys.readouterr().out
        assert f"running: pid {os.getpid()}" in printed and "codesign run --preset smoke" in printed
    ended = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True,
                           check=True)
    holder = {"pid": int(ended.stdout), "host": socket.gethostname(), "since": "2026-01-01 00:00:00",
              "command": "codesign run"}
    (run / LOCK).write_text(json.dumps(holder))  # the lock file a command that has ended leaves behind
    assert active_writer(run) is None
    (run / LOCK).write_text(json.dumps({**holder, "host": "elsewhere"}))
    assert "another host" in active_writer(run)
    (run / LOCK).write_text("{not json")
    assert active_writer(run) is None


def test_a_run_training_in_its_warm_start_has_its_folder_so_progress_sees_it(tmp_path, monkeypatch):
    """A run's training folder holds nothing until its warm start ends; ``train`` makes it at the start, so
    ``codesign progress`` shows the training in its warm start instead of a baseline not yet picked."""
    from codesign_core.learning import training
    from codesign_core.run_progress import training_progress
    from tests.helpers import BOUNDARY

    seen = []

    def warm_start_cut_short(model, settings, boundary, pinned, seed, out_dir):
        seen.append(training_progress(out_dir, settings, "mrta", 0).state)
        raise RuntimeError("stopped in the warm start")

    monkeypatch.setattr(training, "imitation_warm_start", warm_start_cut_short)
    settings = resolve_config("smoke").training.updated({"imitation": {"decisions": 64}})
    with pytest.raises(RuntimeError, match="warm start"):
        training.train(settings, tmp_path / "run" / "mrta" / "seed-0" / "codesign", boundary=BOUNDARY, seed=0)
    assert seen == ["in its warm start"]


def test_while_a_command_writes_the_run_a_training_it_has_not_resumed_waits_for_a_free_worker(run_folder, tmp_path,
                                                                                                capsys):
    import time

    from codesign_core.learning.checkpoint import TRAINING_STARTED
    from codesign_core.output_folder import folder_lock
    from codesign_core.run_progress import run_progress

    run = tmp_path / "run"
    shutil.copytree(run_folder, run)
    seed_dir = run / "mrta" / "seed-0"
    assert json.loads((seed_dir / "codesign" / TRAINING_STARTED).read_text())["since"] > 0  # train() wrote it
    paused = seed_dir / "baseline-more-capacity-more-speed"
    shutil.copytree(seed_dir / "codesign", paused)
    (paused / "checkpoints" / "update_000002.pt").unlink()  # stopped in PPO by an earlier command
    (seed_dir / "baseline-less-capacity-more-range").mkdir()  # stopped in its warm start, no record of its start
    assert not any(t.waiting for t in run_progress(run).trainings)  # nobody writes the run: paused, not waiting
    time.sleep(0.05)
    with folder_lock(run, "codesign run --preset smoke --out run"):
        progress = run_progress(run)
        waiting = {t.policy: t.waiting for t in progress.trainings if t.case == "mrta"}
        assert waiting == {"codesign": False, "baseline-less-capacity-more-range": False,  # unknown: not claimed
                           "baseline-more-capacity-more-speed": True}
        assert main(["progress", str(run)]) == 0
        printed = capsys.readouterr().out
        assert ("mrta seed 0 baseline-more-capacity-more-speed: waiting for a free worker (in PPO when it stopped), "
                "PPO 1/2") in printed
        (paused / TRAINING_STARTED).write_text(json.dumps({"pid": 1, "host": "h", "since": time.time() + 1}))
        resumed = next(t for t in run_progress(run).trainings if t.policy == paused.name)
        assert resumed.running and not resumed.waiting and resumed.state == "in PPO"
        (paused / TRAINING_STARTED).write_text("{not json")  # says who trains, not what: read as unknown
        assert next(t for t in run_progress(run).trainings if t.policy == paused.name).running is None


def test_progress_reads_a_training_folder_as_its_one_training_and_refuses_another_commands(run_folder, tmp_path,
                                                                                           capsys):
    """A ``codesign train`` folder (its marker says so) is one training, not a run planning fifteen; a folder of
    another command is refused in a line."""
    from codesign_core.output_folder import LOCK, MARKER, folder_lock

    trained = tmp_path / "trained"
    shutil.copytree(run_folder / "mrta" / "seed-0" / "codesign", trained)
    shutil.copy(run_folder / "config.yaml", trained / "config.yaml")
    marker = {"command": "train", "arguments": {"talents": [9.5, 30.5, 4.0], "boundary": None}, "version": 1}
    (trained / MARKER).write_text(json.dumps(marker))
    (trained / "checkpoints" / "update_000002.pt").unlink()  # stopped in PPO
    assert main(["progress", str(trained)]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0] == (f"{trained} (codesign train, smoke preset, seed 0, fixed talents 9.50 km, 30.5 km/h, 4, "
                          "a team)")
    assert printed[1].startswith("  in PPO, PPO 1/2; team ")
    assert printed[2].startswith("  not running: no command trains it now") and len(printed) == 3
    with folder_lock(trained, "codesign train --out trained"):
        assert main(["progress", str(trained)]) == 0
        assert "  running: pid " in capsys.readouterr().out
    (trained / LOCK).unlink()  # its holder (this process) lives on: as if the command had ended
    (trained / MARKER).write_text(json.dumps({**marker, "arguments": {"talents": None, "boundary": None}}))
    shutil.copy(run_folder / "mrta" / "seed-0" / "codesign" / "checkpoints" / "update_000002.pt",
                trained / "checkpoints")
    assert main(["progress", str(trained)]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert "seed 0, co-design, a team)" in printed[0] and printed[1].startswith("  finished, PPO 2/2; team ")
    assert len(printed) == 2  # a finished training needs no command
    evaluated = tmp_path / "evaluated"
    evaluated.mkdir()
    (evaluated / MARKER).write_text(json.dumps({"command": "evaluate", "arguments": {}, "version": 1}))
    assert main(["progress", str(evaluated)]) == 2
    assert "holds the outputs of `codesign evaluate`" in capsys.readouterr().err


def test_progress_reads_an_ablation_and_a_nested_folder_as_their_planned_trainings(run_folder, tmp_path, capsys):
    """``codesign lab ablate``'s folder plans each variant for each seed (the default's reused from the run where the
    run trained that seed); ``codesign lab nested``'s plans its candidates."""
    from codesign_core.output_folder import MARKER

    run = tmp_path / "run"
    shutil.copytree(run_folder, run)
    trained = run / "mrta" / "seed-0" / "codesign"
    ablations = run / "ablations"
    ablations.mkdir()
    shutil.copy(run / "config.yaml", ablations / "config.yaml")
    (ablations / MARKER).write_text(json.dumps(
        {"command": "ablate", "arguments": {"variants": ["paper-network"], "seeds": [0, 1]}, "version": 1}))
    shutil.copytree(trained, ablations / "paper-network" / "seed-0" / "paper-network")
    assert main(["progress", str(ablations)]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0] == f"{ablations} (codesign lab ablate, smoke preset): 2 of 4 trainings finished"
    assert printed[1].startswith("  mrta seed 0 codesign: finished, PPO 2/2")  # the run's own, reused
    assert printed[2] == "  mrta seed 1 codesign: not started"  # a seed the run lacks: the ablation trains it
    assert printed[3].startswith("  mrta seed 0 paper-network: finished, PPO 2/2")
    assert printed[4] == "  mrta seed 1 paper-network: not started"
    assert "  evaluation: not yet written; comparison: not yet written" in printed
    assert "give its `codesign lab ablate` command again" in printed[-1]
    assert main(["progress", str(run)]) == 0
    last = capsys.readouterr().out.splitlines()[-1]
    assert last == f"  ablations: its own trainings, `codesign progress {ablations}`"

    nested = run / "nested"
    nested.mkdir()
    shutil.copy(run / "config.yaml", nested / "config.yaml")
    (nested / MARKER).write_text(json.dumps({"command": "nested", "arguments": {"candidates": 2}, "version": 1}))
    shutil.copytree(trained, nested / "candidate-0")
    assert main(["progress", str(nested)]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0] == f"{nested} (codesign lab nested, smoke preset): 1 of 2 trainings finished"
    assert printed[1].startswith("  mrta seed 0 candidate-0: finished") and printed[2] == (
        "  mrta seed 0 candidate-1: not started")
    assert printed[3].startswith("  training left: about ")  # at the finished candidate's pace
    (nested / MARKER).write_text(json.dumps({"command": "nested", "arguments": {}, "version": 1}))
    assert main(["progress", str(nested)]) == 2
    assert "names no candidates" in capsys.readouterr().err
