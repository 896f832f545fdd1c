"""The bad-input matrix: every CLI command and the library API, fed values out of range or of the wrong
type, malformed options, broken or foreign files, code-carrying pickles and unusable output paths.

CLI: exit code 2, one line ``error: ...`` naming the problem, no traceback, nothing created or changed
under the test's folder, no code run from a file. API: a specific exception type, a message naming the
problem.
"""

from __future__ import annotations

import io
import os
import pickle
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from codesign_core.config import resolve_config
from flows.cli import main

EXPLOIT_MARKER = Path("/tmp/codesign-bad-input-exploit-marker")


class _Exploit:
    """Unpickling this runs a shell command (what a malicious checkpoint would do)."""

    def __reduce__(self):
        return (os.system, (f"touch {EXPLOIT_MARKER}",))


def _malicious_torch_file(path: Path) -> Path:
    torch.save({"kind": "codesign_checkpoint", "policy": _Exploit()}, path)  # a zip with a code-running pickle
    return path


def _truncated_torch_file(path: Path) -> Path:
    buffer = io.BytesIO()
    torch.save({"kind": "codesign_checkpoint", "policy": {"w": torch.zeros(64, 64)}}, buffer)
    path.write_bytes(buffer.getvalue()[: len(buffer.getvalue()) // 2])
    return path


def _run_folder(tmp: Path, name: str, *, evaluation: bytes | None = None) -> Path:
    folder = tmp / name
    folder.mkdir()
    (folder / "config.yaml").write_text(resolve_config("smoke").to_yaml())
    if evaluation is not None:
        (folder / "evaluation.parquet").write_bytes(evaluation)
    return folder


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _cli_cases(tmp: Path) -> dict[str, tuple[list[str], str]]:
    """name -> (argv, a fragment the one-line message must contain)."""
    out = str(tmp / "out")
    a_file = _write(tmp / "a_file", "x")
    inverted = _write(tmp / "inverted.yaml", "mrta:\n  bounds:\n    arm_length_m: [0.32, 0.20]\n    arm_width_m: [0.26, 0.5]\n"
                      "    motor_power_w: [100, 300]\n    battery_energy_wh: [50, 180]\n"
                      "    propeller_diameter_m: [0.15, 0.3]\n    packages: [2, 7]\n")
    broken = _write(tmp / "broken.yaml", "pareto: [runs: 3\n")
    unknown_key = _write(tmp / "unknown.yaml", "pareto:\n  popsize: 10\n")
    a_list = _write(tmp / "list.yaml", "- pareto\n- runs\n")
    wrong_type = _write(tmp / "wrong_type.yaml", "pareto:\n  runs: many\n")
    no_episodes = _write(tmp / "no_episodes.yaml", "evaluation:\n  episodes: 0\n")
    bad_boundary = _write(tmp / "bad_boundary.json", '{"range_km": {"min": 1')
    foreign_json = _write(tmp / "foreign.json", '{"hello": "world"}')
    random_pt = tmp / "random.pt"
    random_pt.write_bytes(np.random.default_rng(0).bytes(4096))
    malicious_pt = _malicious_torch_file(tmp / "malicious.pt")
    truncated_pt = _truncated_torch_file(tmp / "truncated.pt")
    corrupt_run = tmp / "corrupt_run"
    (corrupt_run / "checkpoints").mkdir(parents=True)
    (corrupt_run / "checkpoints" / "update_000001.pt").write_bytes(b"\x00garbage")
    other_run = _run_folder(tmp, "other_run")
    broken_config_run = tmp / "broken_config_run"
    broken_config_run.mkdir()
    _write(broken_config_run / "config.yaml", "seed: [0\n")
    truncated_table = _run_folder(tmp, "truncated_table", evaluation=b"PAR1\x00\x01\x02")
    from codesign_core.io import write_table

    foreign_table = _run_folder(tmp, "foreign_table")
    write_table(pd.DataFrame({"stage": ["x"], "wall_s": [1.0]}), foreign_table / "evaluation.parquet", "costs")
    unfinished = _run_folder(tmp, "unfinished")
    team = ["--talents", "fixed:9.4,33,3"]
    ev = ["evaluate", "--preset", "smoke", "--out", out, "--executor", "threads"]
    tr = ["train", "--preset", "smoke"]
    return {
        # pareto: numbers, types, config files, output paths
        "pareto: lower bound above upper": (["pareto", "--out", out, "--config", str(inverted)], "arm_length_m"),
        "pareto: zero runs": (["pareto", "--out", out, "--runs", "0"], "pareto.runs"),
        "pareto: negative population": (["pareto", "--out", out, "--pop-size", "-5"], "pareto.pop_size"),
        "pareto: zero generations": (["pareto", "--out", out, "--generations", "0"], "pareto.generations"),
        "pareto: runs not a number": (["pareto", "--out", out, "--runs", "abc"], "--runs"),
        "pareto: unknown case": (["pareto", "--out", out, "--case", "swarm"], "--case"),
        "pareto: broken yaml": (["pareto", "--out", out, "--config", str(broken)], "not valid YAML"),
        "pareto: unknown config key": (["pareto", "--out", out, "--config", str(unknown_key)], "popsize"),
        "pareto: config not a mapping": (["pareto", "--out", out, "--config", str(a_list)], "mapping"),
        "pareto: config value of the wrong type": (["pareto", "--out", out, "--config", str(wrong_type)],
                                                   "pareto.runs"),
        "pareto: missing config file": (["pareto", "--out", out, "--config", str(tmp / "nope.yaml")], "not found"),
        "pareto: out is a file": (["pareto", "--out", str(a_file)], "not a folder"),
        "pareto: out under a file": (["pareto", "--out", str(a_file / "sub")], "is a file"),
        "pareto: out not writable": (["pareto", "--out", "/proc/codesign-test-out"], "not writable"),
        "pareto: negative seed": (["pareto", "--out", out, "--seed", "-1"], "seed"),
        "pareto: ray address without ray": (["pareto", "--out", out, "--executor", "threads", "--ray-address", "x:1"],
                                            "--ray-address"),
        # run
        "run: unknown preset": (["run", "--out", out, "--preset", "huge"], "--preset"),
        "run: invalid value in the config file": (["run", "--out", out, "--config", str(no_episodes)],
                                                  "evaluation.episodes"),
        "run: zero workers": (["run", "--out", out, "--workers", "0"], "execution.workers"),
        "run: folder of another configuration": (["run", "--preset", "smoke", "--out", str(other_run), "--seed", "5"],
                                                 "another configuration (seed differ)"),
        "run: folder with a corrupt config.yaml": (["run", "--preset", "smoke", "--out", str(broken_config_run)],
                                                   "unreadable"),
        # evaluate
        "evaluate: malformed scales": ([*ev, "--policy", "edf", *team, "--scales", "50by5"], "50by5"),
        "evaluate: zero UAVs": ([*ev, "--policy", "edf", *team, "--scales", "50x0"], "50x0"),
        "evaluate: talents missing a value": ([*ev, "--policy", "edf", "--talents", "fixed:9.4,33"], "fixed:9.4,33"),
        "evaluate: negative range": ([*ev, "--policy", "edf", "--talents", "fixed:-1,33,3"], "range"),
        "evaluate: unknown policy": ([*ev, "--policy", "greedy-magic", *team], "greedy-magic"),
        "evaluate: heuristic without talents": ([*ev, "--policy", "edf"], "--talents"),
        "evaluate: random-byte checkpoint": ([*ev, "--policy", str(random_pt)], "random.pt"),
        "evaluate: code-running pickle checkpoint": ([*ev, "--policy", str(malicious_pt)], "malicious.pt"),
        "evaluate: truncated checkpoint": ([*ev, "--policy", str(truncated_pt)], "truncated.pt"),
        "evaluate: scale not a number": ([*ev, "--policy", "edf", *team, "--scales", "fifty"], "fifty"),
        "evaluate: zero episodes": ([*ev, "--policy", "edf", *team, "--episodes", "0"], "evaluation.episodes"),
        "evaluate: talents without prefix": ([*ev, "--policy", "edf", "--talents", "9.4,33,3"], "9.4,33,3"),
        "evaluate: talents not numbers": ([*ev, "--policy", "edf", "--talents", "fixed:far,fast,3"], "far"),
        "evaluate: zero OR-Tools solutions": ([*ev, "--policy", "ortools", *team, "--ortools-solution-limit", "0"],
                                              "ortools_solution_limit"),
        "evaluate: zero OR-Tools time": ([*ev, "--policy", "ortools", *team, "--ortools-time-limit", "0"],
                                         "ortools_time_limit_s"),
        # train
        "train: malformed talents": ([*tr, "--out", out, "--talents", "fixed:9,x,3"], "fixed:9,x,3"),
        "train: zero budget": ([*tr, "--out", out, "--total-decisions", "0"], "total_decisions"),
        "train: missing boundary": ([*tr, "--out", out, "--boundary", str(tmp / "none.json")], "none.json"),
        "train: truncated boundary JSON": ([*tr, "--out", out, "--boundary", str(bad_boundary)], "bad_boundary.json"),
        "train: JSON that is not a boundary": ([*tr, "--out", out, "--boundary", str(foreign_json)], "foreign.json"),
        "train: folder with a corrupt checkpoint": ([*tr, "--out", str(corrupt_run)], "update_000001.pt"),
        "train: rollout workers not dividing the envs": ([*tr, "--out", out, "--rollout", "ray",
                                                          "--rollout-workers", "3"], "--rollout-workers"),
        # report
        "report: missing folder": (["report", str(tmp / "no_run")], "not found"),
        "report: unfinished run": (["report", str(unfinished)], "has not finished"),
        "report: truncated Parquet": (["report", str(truncated_table)], "evaluation.parquet"),
        "report: Parquet of another table": (["report", str(foreign_table)], "is not a 'evaluation' table"),
        # nested
        "nested: not a run folder": (["nested", "--run", str(tmp / "no_run")], "not a run folder"),
        "nested: run without a co-design": (["nested", "--run", str(unfinished)], "no MRTA front"),
        "nested: zero candidates": (["nested", "--run", str(unfinished), "--candidates", "0"], "--candidates"),
        # serve, ui, config
        "serve: invalid cron": (["serve", "--runs-root", str(tmp / "runs"), "--paper-cron", "every sunday"], "cron"),
        "serve: runs root is a file": (["serve", "--runs-root", str(a_file)], "not a folder"),
        "ui: port out of range": (["ui", "--port", "70000"], "--port"),
        "config: unknown config key": (["config", "--config", str(unknown_key)], "popsize"),
    }


def _snapshot(root: Path) -> dict[str, tuple[int, int] | None]:
    """Every path under ``root``; files with size and mtime (a folder's mtime moves with a write probe)."""
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns) if p.is_file() else None
            for p in sorted(root.rglob("*"))}


CLI_CASES = list(_cli_cases(Path(__import__("tempfile").mkdtemp(prefix="codesign-case-names-"))))


@pytest.mark.parametrize("case", CLI_CASES)
def test_cli_bad_input(case, tmp_path, capsys):
    EXPLOIT_MARKER.unlink(missing_ok=True)
    argv, fragment = _cli_cases(tmp_path)[case]
    before = _snapshot(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err, err
    assert fragment in err, f"the message does not name the problem ({fragment!r}): {err}"
    assert _snapshot(tmp_path) == before, "something was created or changed"
    assert not EXPLOIT_MARKER.exists(), "code from a file was executed"


def test_the_matrix_is_large_enough():
    assert len(CLI_CASES) >= 30 and len(API_CASES) >= 10


# ------------------------------------------------------------------------------------------------ API
def _api_read_table_truncated(tmp: Path):
    from codesign_core.io import read_table

    (tmp / "t.parquet").write_bytes(b"PAR1garbage")
    read_table(tmp / "t.parquet", "evaluation")


def _api_read_table_random(tmp: Path):
    from codesign_core.io import read_table

    (tmp / "t.parquet").write_bytes(np.random.default_rng(1).bytes(1000))
    read_table(tmp / "t.parquet", "evaluation")


def _api_boundary_truncated(tmp: Path):
    from codesign_core.boundary import TalentBoundary

    TalentBoundary.load(_write(tmp / "b.json", '{"range_km": '))


def _api_checkpoint_malicious(tmp: Path):
    from codesign_core.training import load_checkpoint

    load_checkpoint(_malicious_torch_file(tmp / "m.pt"))


def _api_checkpoint_plain_pickle(tmp: Path):
    from codesign_core.trained_policy import TrainedPolicy

    (tmp / "p.pt").write_bytes(pickle.dumps(_Exploit()))
    TrainedPolicy(tmp / "p.pt")


def _api_config_invalid(tmp: Path):
    resolve_config("smoke", overrides={"training": {"n_envs": 0}})


def _api_config_unknown_preset(tmp: Path):
    resolve_config("enormous")


def _api_scales(tmp: Path):
    from codesign_core.evaluation import parse_scales

    parse_scales("50x5,100")


def _api_talents(tmp: Path):
    from codesign_core.evaluation import parse_talents

    parse_talents("fixed:9,33,0")


def _api_env_talents(tmp: Path):
    import gymnasium as gym

    import codesign_core  # noqa: F401  (registers the environment)

    gym.make("MRTAFlood-v0", n_tasks=10, n_uavs=2, talents={"range_km": -3.0, "speed_kmh": 30.0, "capacity": 3})


def _api_finalize_bad_target(tmp: Path):
    from codesign_core.finalization import finalize_morphology
    from codesign_core.uav_model import MRTA_BOUNDS

    finalize_morphology(np.array([9.0, np.nan, 3.0]), MRTA_BOUNDS)


def _api_report_missing(tmp: Path):
    from codesign_core.report import build_report

    build_report(tmp / "nothing")


def _api_run_folder_other_config(tmp: Path):
    from codesign_core.run_folder import check_run_folder

    (tmp / "config.yaml").write_text(resolve_config("smoke").to_yaml())
    check_run_folder(tmp, resolve_config("quick"))


def _errors():
    from codesign_core.config import ConfigError
    from codesign_core.io import CorruptFileError
    from codesign_core.report import ReportInputError
    from codesign_core.run_folder import RunFolderError

    return ConfigError, CorruptFileError, ReportInputError, RunFolderError


API_CASES = {
    "read_table: truncated Parquet": (_api_read_table_truncated, "CorruptFileError", "t.parquet"),
    "read_table: random bytes": (_api_read_table_random, "CorruptFileError", "t.parquet"),
    "TalentBoundary.load: truncated JSON": (_api_boundary_truncated, "CorruptFileError", "b.json"),
    "load_checkpoint: code-running pickle": (_api_checkpoint_malicious, "CorruptFileError", "m.pt"),
    "TrainedPolicy: plain pickle": (_api_checkpoint_plain_pickle, "CorruptFileError", "p.pt"),
    "resolve_config: invalid value": (_api_config_invalid, "ConfigError", "training.n_envs"),
    "resolve_config: unknown preset": (_api_config_unknown_preset, "ConfigError", "enormous"),
    "parse_scales: malformed": (_api_scales, "ValueError", "100"),
    "parse_talents: zero capacity": (_api_talents, "ValueError", "capacity"),
    "MRTAFlood-v0: negative range": (_api_env_talents, "ValueError", "range"),
    "finalize_morphology: NaN target": (_api_finalize_bad_target, "ValueError", "finite"),
    "build_report: missing folder": (_api_report_missing, "ReportInputError", "nothing"),
    "check_run_folder: other configuration": (_api_run_folder_other_config, "RunFolderError", "differ"),
}


@pytest.mark.parametrize("case", list(API_CASES))
def test_api_bad_input(case, tmp_path):
    EXPLOIT_MARKER.unlink(missing_ok=True)
    call, error_name, fragment = API_CASES[case]
    errors = {cls.__name__: cls for cls in _errors()} | {"ValueError": ValueError}
    with pytest.raises(errors[error_name]) as caught:
        call(tmp_path)
    message = str(caught.value)
    assert fragment in message and "\n" not in message, message
    assert not EXPLOIT_MARKER.exists(), "code from a file was executed"
