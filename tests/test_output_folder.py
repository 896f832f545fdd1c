"""Output folders (codesign_core/output_folder.py): one owner command, one writer, nothing overwritten
that codesign did not write or that belongs to another experiment; ``--force`` removes only codesign's
outputs. The CLI cases stop before any flow starts, so they run in-process and fast."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from codesign_cli.app import main
from codesign_core.config import resolve_config
from codesign_core.output_folder import (
    LOCK,
    MANIFEST,
    MARKER,
    OUTPUTS,
    FolderInUseError,
    claim_folder,
    discard_outputs,
    folder_lock,
)
from codesign_core.run_folder import RunFolderError

SMOKE = resolve_config("smoke")


def _snapshot(root: Path) -> dict[str, tuple]:
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None) for p in sorted(root.rglob("*"))}


def _cli_refuses(argv: list[str], fragment: str, capsys, root: Path) -> str:
    before = _snapshot(root)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err, err
    assert fragment in err, err
    assert _snapshot(root) == before, "a refused command changed the folder"
    return err


def _codesign_folder(folder: Path, command: str, arguments: dict | None = None, config=SMOKE,
                     outputs: tuple[str, ...] = ()) -> Path:
    """A folder ``command`` claimed and wrote config.yaml and ``outputs`` (relative paths, text "old") into."""
    with claim_folder(folder, command, config, arguments):
        (folder / "config.yaml").write_text(config.to_yaml())
        for name in outputs:
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_text("old")
    return folder


# ------------------------------------------------------------------ ownership
def test_a_new_folder_is_claimed_and_marked(tmp_path):
    with claim_folder(tmp_path / "new", "pareto", SMOKE, {"case": "mrta"}) as created:
        assert created
    marker = json.loads((tmp_path / "new" / MARKER).read_text())
    assert marker["command"] == "pareto" and marker["arguments"] == {"case": "mrta"}


def test_the_same_command_and_experiment_may_resume(tmp_path):
    folder = _codesign_folder(tmp_path / "p", "pareto", {"case": "mrta"})
    (folder / "pareto.parquet").write_text("x")
    with claim_folder(folder, "pareto", SMOKE, {"case": "mrta"}) as created:
        assert not created
    assert (folder / "pareto.parquet").read_text() == "x"


@pytest.mark.parametrize("arguments, config, fragment", [
    ({"case": "srta"}, SMOKE, "case differ"),
    ({"case": "mrta"}, resolve_config("smoke", overrides={"seed": 7}), "seed"),
])
def test_another_experiment_in_the_same_folder_is_refused(tmp_path, arguments, config, fragment):
    folder = _codesign_folder(tmp_path / "p", "pareto", {"case": "mrta"})
    with pytest.raises(RunFolderError, match=fragment), claim_folder(folder, "pareto", config, arguments):
        pass


def test_another_commands_folder_is_refused(tmp_path):
    folder = _codesign_folder(tmp_path / "t", "train", {"talents": None})
    with pytest.raises(RunFolderError, match="codesign train"), claim_folder(folder, "pareto", SMOKE, {"case": "mrta"}):
        pass


def test_files_codesign_did_not_write_are_refused_even_with_force(tmp_path):
    folder = tmp_path / "mine"
    (folder / "figures").mkdir(parents=True)
    (folder / "report.md").write_text("my notes")
    before = _snapshot(folder)
    for force in (False, True):
        with pytest.raises(RunFolderError, match="did not write"), claim_folder(folder, "run", SMOKE, force=force):
            pass
    assert _snapshot(folder) == before


def test_a_folder_inside_another_commands_folder_is_refused(tmp_path):
    run = _codesign_folder(tmp_path / "run", "run")
    (run / "mrta").mkdir()
    for inner in (run / "mrta", run / "mrta" / "evaluation"):
        with pytest.raises(RunFolderError, match="inside"), claim_folder(inner, "evaluate", SMOKE):
            pass
    with claim_folder(run / "nested", "nested", SMOKE, {"candidates": 2}, inside=run):
        pass


def test_force_removes_only_what_the_command_wrote(tmp_path):
    folder = _codesign_folder(tmp_path / "e", "evaluate", {"policies": ["nearest"]},
                              outputs=("evaluation.parquet", "evaluation_summary.parquet", "completion_50x5.png"))
    with pytest.raises(RunFolderError, match="policies differ"), claim_folder(folder, "evaluate", SMOKE,
                                                                              {"policies": ["edf"]}):
        pass
    with claim_folder(folder, "evaluate", SMOKE, {"policies": ["edf"]}, force=True):
        pass
    assert sorted(p.name for p in folder.iterdir()) == sorted([MARKER, LOCK, MANIFEST])
    assert json.loads((folder / MARKER).read_text())["arguments"] == {"policies": ["edf"]}


def test_force_leaves_a_users_file_inside_the_outputs_and_says_so(tmp_path, capsys):
    """A user's notes inside a run's case folder or a training's checkpoints survive --force."""
    run = _codesign_folder(tmp_path / "run", "run", outputs=("mrta/seed-0/codesign/checkpoints/c.pt",
                                                            "mrta/pareto.parquet", "report.md"))
    (run / "mrta" / "NOTES.md").write_text("mine")
    (run / "mrta" / "seed-0" / "codesign" / "checkpoints" / "NOTES.txt").write_text("mine too")
    with claim_folder(run, "run", SMOKE, force=True):
        pass
    left = sorted(p.relative_to(run).as_posix() for p in run.rglob("*") if p.is_file())
    assert left == sorted([MARKER, LOCK, MANIFEST, "mrta/NOTES.md", "mrta/seed-0/codesign/checkpoints/NOTES.txt"])
    err = capsys.readouterr().err
    assert "removed 4 file(s)" in err and "left 2 file(s) codesign did not write: mrta/NOTES.md" in err


def test_force_removes_what_a_killed_command_wrote(tmp_path):
    """A command that died before it could list its files (SIGKILL) is accounted for by the next claim."""
    folder = _codesign_folder(tmp_path / "t", "train", {"talents": None})
    manifest = json.loads((folder / MANIFEST).read_text())
    manifest["open_since_ns"] = time.time_ns()  # as a command leaves it while it runs
    (folder / MANIFEST).write_text(json.dumps(manifest))
    (folder / "checkpoints").mkdir()
    (folder / "checkpoints" / "checkpoint_00001.pt").write_text("half a training")
    with claim_folder(folder, "train", SMOKE, {"talents": None}, force=True):
        pass
    assert not (folder / "checkpoints").exists()


def test_force_on_a_run_clears_the_commands_nested_in_it(tmp_path):
    run = _codesign_folder(tmp_path / "run", "run", outputs=("report.md",))
    with claim_folder(run / "nested", "nested", SMOKE, {"candidates": 2}, inside=run):
        (run / "nested" / "nested.parquet").write_text("old")
    (run / "nested" / "mine.txt").write_text("mine")
    with claim_folder(run, "run", SMOKE, force=True):
        pass
    assert sorted(p.name for p in (run / "nested").iterdir()) == sorted([MARKER, LOCK, MANIFEST, "mine.txt"])


def test_discard_outputs_knows_every_commands_outputs(tmp_path):
    """A folder from before manifests: every file of the command's outputs counts as its own."""
    for command, patterns in OUTPUTS.items():
        folder = tmp_path / command
        folder.mkdir()
        for pattern in patterns:
            (folder / pattern.replace("*", "x")).write_text("x")
        (folder / "notes.txt").write_text("mine")
        removed, left = discard_outputs(folder, command)
        assert len(removed) == len(patterns) and left == []
        assert [p.name for p in folder.iterdir()] == ["notes.txt"]


def test_a_folder_from_before_markers_is_adopted(tmp_path):
    folder = tmp_path / "legacy"
    folder.mkdir()
    (folder / "config.yaml").write_text(SMOKE.to_yaml())
    (folder / "pareto.parquet").write_text("x")
    with claim_folder(folder, "pareto", SMOKE, {"case": "mrta"}):
        pass
    assert (folder / MARKER).is_file() and (folder / "pareto.parquet").read_text() == "x"


def test_a_training_may_extend_its_budget_but_not_change_its_seed(tmp_path):
    folder = _codesign_folder(tmp_path / "t", "train", {"talents": [9.0, 30.0, 3.0]})
    longer = resolve_config("smoke", overrides={"training": {"ppo": {"total_decisions": 4096}}})
    with claim_folder(folder, "train", longer, {"talents": [9.0, 30.0, 3.0]}):
        pass
    reseeded = resolve_config("smoke", overrides={"seed": 3})
    with pytest.raises(RunFolderError, match="seed"), claim_folder(folder, "train", reseeded,
                                                                   {"talents": [9.0, 30.0, 3.0]}):
        pass
    # the evaluation settings are not the training's: a preset changing them later does not refuse it
    reevaluated = resolve_config("smoke", overrides={"evaluation": {"augmented_symmetries": 0, "episodes": 3}})
    with claim_folder(folder, "train", reevaluated, {"talents": [9.0, 30.0, 3.0]}):
        pass
    run = _codesign_folder(tmp_path / "r", "run")  # a run evaluates: there they count
    with pytest.raises(RunFolderError, match="evaluation.episodes"), claim_folder(run, "run", reevaluated):
        pass


# ------------------------------------------------------------------ one writer
def test_a_second_writer_is_refused_and_named(tmp_path):
    folder = _codesign_folder(tmp_path / "t", "train")
    with claim_folder(folder, "train", SMOKE), pytest.raises(FolderInUseError, match=f"pid {os.getpid()}"), \
            claim_folder(folder, "train", SMOKE):
        pass
    with claim_folder(folder, "train", SMOKE):  # released with its holder
        pass


def test_a_lock_left_by_a_killed_process_does_not_block(tmp_path):
    folder = tmp_path / "f"
    folder.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; from codesign_core.output_folder import folder_lock\n"
        f"with folder_lock({str(folder)!r}):\n    print('held', flush=True); time.sleep(600)")],
        stdout=subprocess.PIPE, text=True, cwd=Path(__file__).resolve().parents[1])
    assert holder.stdout.readline().strip() == "held"
    with pytest.raises(FolderInUseError, match=f"pid {holder.pid}"), folder_lock(folder):
        pass
    holder.send_signal(signal.SIGKILL)
    holder.wait(timeout=30)
    start = time.monotonic()
    with folder_lock(folder):
        assert time.monotonic() - start < 1


# ------------------------------------------------------------------ through the CLI (stops before any flow)
def test_cli_refuses_the_overwrites_a_tester_found(tmp_path, capsys, monkeypatch):
    run = _codesign_folder(tmp_path / "run", "run")
    (run / "mrta" / "evaluation").mkdir(parents=True)
    (run / "mrta" / "pareto.parquet").write_text("front")
    evaluate = ["evaluate", "--preset", "smoke", "--policy", "nearest", "--talents", "fixed:9,30,3"]
    _cli_refuses([*evaluate, "--out", str(run / "mrta" / "evaluation"), "--seed", "7"], "inside", capsys, tmp_path)
    _cli_refuses(["pareto", "--preset", "smoke", "--out", str(run / "mrta")], "inside", capsys, tmp_path)

    monkeypatch.chdir(tmp_path)
    _cli_refuses(["pareto", "--preset", "smoke", "--out", ""], "empty", capsys, tmp_path)

    unrelated = tmp_path / "unrelated"
    unrelated.mkdir()
    (unrelated / "config.yaml").write_text("my: own\n")
    (tmp_path / "link").symlink_to(unrelated)
    _cli_refuses(["pareto", "--preset", "smoke", "--out", str(tmp_path / "link")], "config.yaml", capsys, tmp_path)

    users = tmp_path / "users"
    (users / "figures").mkdir(parents=True)
    (users / "report.md").write_text("mine")
    _cli_refuses(["run", "--preset", "smoke", "--force", "--out", str(users)], "did not write", capsys, tmp_path)

    evaluated = _codesign_folder(tmp_path / "evaluated", "evaluate",
                                 {"policies": ["nearest"], "talents": [9.0, 30.0, 3.0]})
    _cli_refuses([*evaluate, "--out", str(evaluated), "--seed", "7"], "seed", capsys, tmp_path)

    trained = _codesign_folder(tmp_path / "trained", "train", {"talents": [9.0, 30.0, 3.0], "boundary": None})
    _cli_refuses(["train", "--preset", "smoke", "--talents", "fixed:9,30,3", "--seed", "3", "--out", str(trained)],
                 "seed", capsys, tmp_path)
    _cli_refuses(["train", "--preset", "smoke", "--talents", "fixed:9,30,4", "--out", str(trained)],
                 "talents differ", capsys, tmp_path)


def test_cli_refuses_a_folder_another_codesign_process_writes(tmp_path, capsys):
    folder = _codesign_folder(tmp_path / "t", "train", {"talents": [9.0, 30.0, 3.0], "boundary": None})
    with folder_lock(folder):
        err = _cli_refuses(["train", "--preset", "smoke", "--talents", "fixed:9,30,3", "--out", str(folder)],
                           "another codesign process", capsys, tmp_path)
    assert f"pid {os.getpid()}" in err
