"""The bad-input matrix: every CLI command and the library API, fed values out of range or of the wrong
type, malformed options, broken or foreign files, code-carrying pickles and unusable output paths;
numbers beyond the documented limits of ``codesign_core/limits.py`` (talents, scales), NaN and infinity
in a config, deeply nested, oversized, FIFO and device inputs, boundary files that decode to garbage,
incomplete checkpoints and zip bombs, report tables that cannot make a report, clashing policy labels,
non-integer actions and seeds.

CLI: exit code 2, one line ``error: ...`` naming the problem, no traceback, nothing created or changed
under the test's folder, no code run from a file. API: a specific exception type, a message naming the
problem.
"""

from __future__ import annotations

import contextlib
import functools
import io
import os
import pickle
import signal
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from codesign_cli.app import main
from codesign_core.config import resolve_config
from codesign_core.run_folder import seed_folder
from tests.helpers import assert_refused, snapshot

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


@functools.lru_cache(maxsize=1)
def _smoke_yaml() -> str:
    return resolve_config("smoke").to_yaml()  # every case builds every folder: resolve once


def _run_folder(tmp: Path, name: str, *, evaluation: bytes | None = None) -> Path:
    folder = tmp / name
    folder.mkdir()
    (folder / "config.yaml").write_text(_smoke_yaml())
    if evaluation is not None:
        (folder / "evaluation.parquet").write_bytes(evaluation)
    return folder


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _huge_file(path: Path) -> Path:
    """A sparse file 1 MiB over the 16 MiB limit on YAML/JSON inputs (no disk space, nothing to read)."""
    from codesign_core.limits import MAX_TEXT_FILE_BYTES

    with open(path, "wb") as handle:
        handle.truncate(MAX_TEXT_FILE_BYTES + 2**20)
    return path


def _fifo(path: Path) -> Path:
    os.mkfifo(path)  # opening it for reading would block until a writer comes: it must never be opened
    return path


def _boundary_json(path: Path, **changes) -> Path:
    """A valid boundary file (the hand-made one of test_pareto_and_boundary) with ``section.key`` changes."""
    import json

    from codesign_core.talents.boundary import TalentBoundary

    data = TalentBoundary(range_min_km=4.0, range_max_km=14.0, speed_quantiles=(0.05, 0.95), speed_degree=1,
                          speed_lower_coef=(30.0, -0.5), speed_upper_coef=(44.0, -1.0),
                          capacity_coef=(12.0, -0.5, 0.0, 0.0, 0.0, 0.0), capacity_r2=1.0, capacity_min=2,
                          capacity_max=7).to_dict()
    for where, value in changes.items():
        section, key = where.split("__")
        data[section][key] = value
    path.write_text(json.dumps(data))  # allow_nan: Infinity / NaN as Python writes them
    return path


@functools.lru_cache(maxsize=1)
def _tiny_network() -> tuple[dict, dict]:
    """(policy state dict, settings) of a tiny network, built once."""
    from codesign_core.config import TrainingConfig
    from codesign_core.policy.network import ActorCritic, PolicyConfig

    settings = TrainingConfig(network={"width": 8, "moments": 1, "hops": 0, "encoder_layers": 1})
    torch.manual_seed(0)
    net = ActorCritic(PolicyConfig.from_network(settings.network))
    return {f"net.{k}": v for k, v in net.state_dict().items()}, settings.model_dump(mode="json")


def _checkpoint_state(**changes) -> dict:
    """The layout training writes, with a real (tiny) network: ``TrainedPolicy`` loads it as it is."""
    policy, settings = _tiny_network()
    state = {"kind": "codesign_checkpoint", "updates": 1, "num_timesteps": 64, "policy": dict(policy),
             "optimizer": {"state": {}, "param_groups": []}, "settings": dict(settings),
             "codesign": False, "pinned_talents": [9.4, 33.0, 3.0], "boundary": {}}
    for key, value in changes.items():
        if value is _DROP:
            del state[key]
        else:
            state[key] = value
    return state


_DROP = object()


def _checkpoint(path: Path, **changes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(_checkpoint_state(**changes), path)
    return path


def _training_folder(folder: Path, history: bytes | None = None) -> Path:
    """A training folder with a loadable checkpoint (and a raw ``training_history.parquet`` if given)."""
    _checkpoint(folder / "checkpoints" / "update_000001.pt")
    if history is not None:
        (folder / "training_history.parquet").write_bytes(history)
    return folder


@functools.lru_cache(maxsize=1)
def _zip_bomb_bytes() -> bytes:
    import zipfile

    buffer, packed = io.BytesIO(), io.BytesIO()
    torch.save({"kind": "codesign_checkpoint", "policy": {"w": torch.zeros(2**21)}}, buffer)
    with zipfile.ZipFile(buffer) as plain, zipfile.ZipFile(packed, "w", zipfile.ZIP_DEFLATED) as bomb:
        for entry in plain.infolist():
            bomb.writestr(entry.filename, plain.read(entry.filename))
    return packed.getvalue()


def _zip_bomb(path: Path) -> Path:
    """A torch checkpoint whose zip entries are deflated: an 8 MiB tensor of zeros packs into ~10 kB.

    torch.load inflates it (a real bomb would hold gigabytes); the loader must refuse it from the sizes
    the zip directory declares, before inflating anything."""
    path.write_bytes(_zip_bomb_bytes())
    return path


def _run_tables(tmp: Path, name: str, evaluation: pd.DataFrame) -> Path:
    """A run folder with config.yaml and the run's three tables (evaluation as given)."""
    from codesign_core.io import write_table

    folder = _run_folder(tmp, name)
    write_table(evaluation, folder / "evaluation.parquet", "evaluation")
    write_table(pd.DataFrame({"case": ["mrta"], "policy": ["codesign"]}), folder / "morphology.parquet", "morphology")
    write_table(pd.DataFrame({"stage": ["evaluate"], "case": ["mrta"], "wall_s": [1.0]}), folder / "costs.parquet",
                "costs")
    return folder


@functools.lru_cache(maxsize=1)
def _table_bomb_bytes(rows: int = 30_000_000) -> bytes:
    """A zstd Parquet file of ``rows`` rows (a few hundred KiB on disk, gigabytes once read), tagged as a
    codesign table so that only its size can refuse it."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrow = pa.table({"completion_rate": pa.array(np.zeros(rows, dtype=np.int8)),
                      "policy": pa.DictionaryArray.from_arrays(pa.array(np.zeros(rows, dtype=np.int8)),
                                                               pa.array(["edf"]))})
    arrow = arrow.replace_schema_metadata({b"codesign_schema_version": b"1", b"codesign_table": b"evaluation"})
    buffer = io.BytesIO()
    pq.write_table(arrow, buffer, compression="zstd", row_group_size=rows)
    return buffer.getvalue()


EVALUATION_ROW = {"case": "mrta", "policy": "edf", "n_tasks": 50, "n_uavs": 5, "episode_seed": 1,
                  "completion_rate": 0.5, "reachability_bound": 40}


def _cli_cases(tmp: Path) -> dict[str, tuple[list[str], str]]:
    """name -> (argv, a fragment the one-line message must contain)."""
    out = str(tmp / "out")
    a_file = _write(tmp / "a_file", "x")
    inverted = _write(tmp / "inverted.yaml", "mrta:\n  bounds:\n    arm_length_m: [0.32, 0.20]\n"
                      "    arm_width_m: [0.26, 0.5]\n    motor_power_w: [100, 300]\n    battery_energy_wh: [50, 180]\n"
                      "    propeller_diameter_m: [0.15, 0.3]\n    packages: [2, 7]\n")
    broken = _write(tmp / "broken.yaml", "pareto: [runs: 3\n")
    unknown_key = _write(tmp / "unknown.yaml", "pareto:\n  popsize: 10\n")
    a_list = _write(tmp / "list.yaml", "- pareto\n- runs\n")
    wrong_type = _write(tmp / "wrong_type.yaml", "pareto:\n  runs: many\n")
    no_episodes = _write(tmp / "no_episodes.yaml", "evaluation:\n  episodes: 0\n")
    srta_unknown = _write(tmp / "srta_unknown.yaml", "srta:\n  training:\n    n_robots: 3\n")
    bad_boundary = _write(tmp / "bad_boundary.json", '{"range_km": {"min": 1')
    foreign_json = _write(tmp / "foreign.json", '{"hello": "world"}')
    random_pt = tmp / "random.pt"
    random_pt.write_bytes(np.random.default_rng(0).bytes(4096))
    malicious_pt = _malicious_torch_file(tmp / "malicious.pt")
    truncated_pt = _truncated_torch_file(tmp / "truncated.pt")
    corrupt_run = tmp / "corrupt_run"
    (corrupt_run / "checkpoints").mkdir(parents=True)
    (corrupt_run / "checkpoints" / "update_000001.pt").write_bytes(b"\x00garbage")
    (corrupt_run / "config.yaml").write_text(resolve_config("smoke").to_yaml())  # a training folder of codesign
    other_run = _run_folder(tmp, "other_run")
    broken_config_run = tmp / "broken_config_run"
    broken_config_run.mkdir()
    _write(broken_config_run / "config.yaml", "seed: [0\n")
    truncated_table = _run_folder(tmp, "truncated_table", evaluation=b"PAR1\x00\x01\x02")
    from codesign_core.io import write_table

    foreign_table = _run_folder(tmp, "foreign_table")
    write_table(pd.DataFrame({"stage": ["x"], "wall_s": [1.0]}), foreign_table / "evaluation.parquet", "costs")
    unfinished = _run_folder(tmp, "unfinished")
    srta_only = _run_folder(tmp, "srta_only")
    (srta_only / "config.yaml").write_text(resolve_config("smoke", overrides={"cases": ["srta"]}).to_yaml())
    no_case = _write(tmp / "no_case.yaml", "cases: []\n")
    team = ["--talents", "fixed:9.4,33,3"]
    ev = ["evaluate", "--preset", "smoke", "--out", out, "--executor", "threads"]
    tr = ["train", "--preset", "smoke"]
    # numbers beyond their documented limits (codesign_core/limits.py), NaN and infinity in a config
    nan_uav = _write(tmp / "nan_uav.yaml", "uav:\n  air_density_kgm3: .nan\n")
    inf_uav = _write(tmp / "inf_uav.yaml", "uav:\n  package_mass_kg: .inf\n")
    inf_ent = _write(tmp / "inf_ent.yaml", "training:\n  ent_coef: .inf\n")
    nan_vf = _write(tmp / "nan_vf.yaml", "training:\n  vf_coef: .nan\n")
    inf_grad = _write(tmp / "inf_grad.yaml", "training:\n  max_grad_norm: .inf\n")
    inf_bound = _write(tmp / "inf_bound.yaml", "mrta:\n  bounds:\n    arm_length_m: [0.2, 0.32]\n"
                       "    arm_width_m: [0.26, 0.5]\n    motor_power_w: [100, .inf]\n"
                       "    battery_energy_wh: [50, 180]\n    propeller_diameter_m: [0.15, 0.3]\n"
                       "    packages: [2, 7]\n")
    huge_scale = _write(tmp / "huge_scale.yaml", "evaluation:\n  scales: [20000x5]\n")
    bad_executor = _write(tmp / "bad_executor.yaml", "evaluation:\n  executor: fast\n")
    one_point_grid = _write(tmp / "one_point_grid.yaml", "evaluation:\n  landscape_points: 1\n")
    # files: deep nesting, devices, FIFOs, files over the size limit
    deep_yaml = _write(tmp / "deep.yaml", "pareto: " + "[" * 1000 + "]" * 1000 + "\n")
    deep_json = _write(tmp / "deep.json", "[" * 100_000 + "]" * 100_000)
    huge_yaml, huge_json = _huge_file(tmp / "huge.yaml"), _huge_file(tmp / "huge.json")
    fifo_yaml, fifo_json = _fifo(tmp / "fifo.yaml"), _fifo(tmp / "fifo.json")
    # boundary files that parse but describe no usable boundary
    inf_range = _boundary_json(tmp / "inf_range.json", range_km__max=float("inf"))
    big_range = _boundary_json(tmp / "big_range.json", range_km__min=1e308, range_km__max=1e308)
    overflow_coef = _boundary_json(tmp / "overflow_coef.json", speed_band__upper_coef=[1e308, 1e308])
    negative_band = _boundary_json(tmp / "negative_band.json", speed_band__lower_coef=[-30.0, 0.5])
    negative_degree = _boundary_json(tmp / "negative_degree.json", speed_band__degree=-1,
                                     speed_band__lower_coef=[], speed_band__upper_coef=[])
    negative_capacity_degree = _boundary_json(tmp / "negative_capacity_degree.json", capacity_surface__degree=-2)
    # checkpoints: fields missing or invalid, a zip bomb, a training folder with a truncated history
    no_settings = _checkpoint(tmp / "no_settings.pt", settings=_DROP)
    no_updates = _checkpoint(tmp / "no_updates.pt", updates=_DROP)
    no_policy = _checkpoint(tmp / "no_policy.pt", policy=_DROP)
    nan_talents = _checkpoint(tmp / "nan_talents.pt", pinned_talents=[9.4, float("nan"), 3.0])
    nan_weights = _checkpoint(tmp / "nan_weights.pt",
                              policy={k: torch.full_like(v, float("nan")) if v.is_floating_point() else v
                                      for k, v in _tiny_network()[0].items()})
    bomb = _zip_bomb(tmp / "bomb.pt")
    truncated_history = _training_folder(tmp / "truncated_history", history=b"PAR1\x15\x04\x15")
    # reports: tables that read but cannot make a report
    empty_evaluation = _run_tables(tmp, "empty_evaluation", pd.DataFrame({k: pd.Series([], dtype=type(v))
                                                                          for k, v in EVALUATION_ROW.items()}))
    no_completion = _run_tables(tmp, "no_completion",
                                pd.DataFrame([{k: v for k, v in EVALUATION_ROW.items() if k != "completion_rate"}]))
    # tables larger than a codesign table may be: refused by their metadata, before a row is read
    bomb_run = _run_folder(tmp, "bomb_run", evaluation=_table_bomb_bytes())
    bomb_evaluation = tmp / "bomb_evaluation"
    bomb_evaluation.mkdir()
    (bomb_evaluation / "evaluation.parquet").write_bytes(_table_bomb_bytes())
    bomb_history = _training_folder(tmp / "bomb_history", history=_table_bomb_bytes())
    marked_training = tmp / "marked_training"  # a folder `codesign train` owns
    marked_training.mkdir()
    (marked_training / ".codesign-folder.json").write_text('{"version": 1, "command": "train", "arguments": {}}')
    no_history = _training_folder(tmp / "no_history")  # checkpoints, and the history removed
    (no_history / "config.yaml").write_text(_smoke_yaml())
    bomb_progress = _run_folder(tmp, "bomb_progress")
    _training_folder(seed_folder(bomb_progress / "mrta", resolve_config("smoke").training_seeds()[0]) / "codesign",
                     history=_table_bomb_bytes())
    # labels: two policies that would share a row label
    twins = [_training_folder(tmp / twin / "codesign") for twin in ("first", "second")]
    edf_folder = _training_folder(tmp / "trained" / "edf")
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
        "run: zero workers": (["run", "--out", out, "--workers", "0"], "'--workers'"),
        "run: unknown key in srta.training": (["run", "--out", out, "--config", str(srta_unknown)],
                                              "srta.training.n_robots"),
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
        "evaluate: unknown executor": ([*ev, "--policy", "edf", *team, "--executor", "fast"], "--executor"),
        "evaluate: unknown executor in the config": ([*ev[:-2], "--policy", "edf", *team, "--config",
                                                      str(bad_executor)], "evaluation.executor"),
        "run: a landscape grid of one point": (["run", "--out", out, "--config", str(one_point_grid)],
                                               "landscape_points 1: one point is no grid"),
        "pareto: auto is an evaluation's executor": (["pareto", "--out", out, "--executor", "auto"], "--executor"),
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
                                                          "--workers", "3"], "--workers must divide"),
        # report
        "report: missing folder": (["report", str(tmp / "no_run")], "not found"),
        "report: unfinished run": (["report", str(unfinished)], "has not finished"),
        "report: truncated Parquet": (["report", str(truncated_table)], "evaluation.parquet"),
        "report: Parquet of another table": (["report", str(foreign_table)], "is not a 'evaluation' table"),
        # nested
        "nested: not a run folder": (["lab", "nested", str(tmp / "no_run")], "not a run folder"),
        "nested: run without a co-design": (["lab", "nested", str(unfinished)], "no MRTA front"),
        "nested: zero candidates": (["lab", "nested", str(unfinished), "--candidates", "0"], "--candidates"),
        # ablate
        "ablate: unknown variant": (["lab", "ablate", str(unfinished), "--variants", "paper-network,gae-0.9"],
                                    "choose from paper-network, talent-logprob-every-decision, gae-0.95"),
        "ablate: one seed": (["lab", "ablate", str(unfinished), "--seeds", "1"], "--seeds"),
        "ablate: run without a boundary": (["lab", "ablate", str(unfinished)], "no MRTA boundary"),
        "ablate: a case the run left out": (["lab", "ablate", str(srta_only)], "reproduced srta only"),
        "nested: a run without the team": (["lab", "nested", str(srta_only)], "no mrta co-design to nest"),
        # cases
        "run: unknown case": (["run", "--out", out, "--case", "vtol"], "--case"),
        "run: a case twice": (["run", "--out", out, "--case", "srta", "--case", "srta"], "named twice"),
        "run: no case in the config": (["run", "--out", out, "--config", str(no_case)], "at least one case"),
        # numbers: talents, UAV constants, PPO coefficients, bounds and scales within their limits
        "evaluate: capacity of 2**63 packages": ([*ev, "--policy", "edf", "--talents", f"fixed:9.4,33,{2**63}"],
                                                 "capacity must be a whole number of packages in [1, 1000]"),
        "evaluate: range beyond 1000 km": ([*ev, "--policy", "edf", "--talents", "fixed:5000,33,3"], "(0, 1000] km"),
        "train: speed beyond 500 km/h": ([*tr, "--out", out, "--talents", "fixed:9.4,900,3"], "(0, 500] km/h"),
        "pareto: NaN UAV constant": (["pareto", "--out", out, "--config", str(nan_uav)], "uav.air_density_kgm3"),
        "run: infinite UAV constant": (["run", "--out", out, "--config", str(inf_uav)], "uav.package_mass_kg"),
        "train: infinite ent_coef": ([*tr, "--out", out, "--config", str(inf_ent)], "training.ppo.ent_coef"),
        "train: NaN vf_coef": ([*tr, "--out", out, "--config", str(nan_vf)], "training.ppo.vf_coef"),
        "train: infinite max_grad_norm": ([*tr, "--out", out, "--config", str(inf_grad)], "training.ppo.max_grad_norm"),
        "pareto: infinite morphology bound": (["pareto", "--out", out, "--config", str(inf_bound)],
                                              "mrta.bounds.motor_power_w"),
        "evaluate: 10**8 tasks in a scale": ([*ev, "--policy", "edf", *team, "--scales", "100000000x5"],
                                             "1,000 tasks"),
        "evaluate: one task over the scale limit": ([*ev, "--policy", "edf", *team, "--scales", "50x5,1001x100"],
                                                    "'1001x100' is too large"),
        "evaluate: 10,000 tasks (a chunk would need 130 GiB)": ([*ev, "--policy", "nearest", *team, "--scales",
                                                                 "10000x1000"], "at most 1,000 tasks"),
        "render: scale over the limit": (["render", "--policy", "nearest", *team, "--versus", "edf", "--scales",
                                          "2000x5", "--out", str(tmp / "fly.gif")], "'2000x5' is too large"),
        "evaluate: 5000 UAVs in a scale": ([*ev, "--policy", "edf", *team, "--scales", "50x5000"], "1,000 UAVs"),
        "run: too many tasks in the config's scales": (["run", "--out", out, "--config", str(huge_scale)],
                                                        "evaluation.scales"),
        # files: nesting, size, type
        "pareto: deeply nested YAML config": (["pareto", "--out", out, "--config", str(deep_yaml)], "nested"),
        "train: deeply nested JSON boundary": ([*tr, "--out", out, "--boundary", str(deep_json)], "nested"),
        "pareto: /dev/zero as config": (["pareto", "--out", out, "--config", "/dev/zero"], "not a regular file"),
        "train: /dev/zero as boundary": ([*tr, "--out", out, "--boundary", "/dev/zero"], "not a regular file"),
        "config: config over 16 MiB": (["config", "--config", str(huge_yaml)], "too large"),
        "train: boundary over 16 MiB": ([*tr, "--out", out, "--boundary", str(huge_json)], "too large"),
        "pareto: FIFO as config": (["pareto", "--out", out, "--config", str(fifo_yaml)], "FIFO"),
        "train: FIFO as boundary": ([*tr, "--out", out, "--boundary", str(fifo_json)], "FIFO"),
        "evaluate: FIFO as checkpoint": ([*ev, "--policy", str(fifo_json)], "fifo.json"),
        # boundary files
        "train: boundary with an infinite range bound": ([*tr, "--out", out, "--boundary", str(inf_range)],
                                                         "range_km.max"),
        "train: boundary with 1e308 range bounds": ([*tr, "--out", out, "--boundary", str(big_range)], "range_km.min"),
        "train: boundary whose speed band overflows": ([*tr, "--out", out, "--boundary", str(overflow_coef)],
                                                       "speed_band.upper_coef"),
        "train: boundary with a negative speed band": ([*tr, "--out", out, "--boundary", str(negative_band)],
                                                       "speed_band.lower_coef"),
        "train: boundary of negative degree": ([*tr, "--out", out, "--boundary", str(negative_degree)],
                                               "speed_band.degree"),
        "train: boundary of negative capacity degree": ([*tr, "--out", out, "--boundary",
                                                         str(negative_capacity_degree)], "capacity_surface.degree"),
        # checkpoints
        "evaluate: checkpoint without settings": ([*ev, "--policy", str(no_settings)], "missing 'settings'"),
        "evaluate: checkpoint without updates": ([*ev, "--policy", str(no_updates)], "missing 'updates'"),
        "evaluate: checkpoint without policy": ([*ev, "--policy", str(no_policy)], "missing 'policy'"),
        "evaluate: checkpoint with NaN talents": ([*ev, "--policy", str(nan_talents)], "pinned_talents"),
        "evaluate: checkpoint with NaN weights": ([*ev, "--policy", str(nan_weights)], "NaN"),
        "evaluate: zip-bomb checkpoint": ([*ev, "--policy", str(bomb)], "unpacks to"),
        "evaluate: training folder with a truncated history": ([*ev, "--policy", str(truncated_history)],
                                                               "training_history.parquet"),
        # reports: every table checked before anything is written
        "report: empty evaluation table": (["report", str(empty_evaluation)], "is empty"),
        "report: evaluation table without completion_rate": (["report", str(no_completion)], "completion_rate"),
        # labels
        "evaluate: two training folders named codesign": ([*ev, *[a for t in twins for a in ("--policy", str(t))]],
                                                          "share the label 'codesign'"),
        "evaluate: training folder named like the edf heuristic": ([*ev, "--policy", "edf", "--policy",
                                                                    str(edf_folder)], "built-in policy 'edf'"),
        "report: a 30M-row evaluation table": (["report", str(bomb_run)], "30,000,000 rows"),
        "compare: a 30M-row evaluation table": (["lab", "compare", f"a={bomb_evaluation}", f"b={bomb_evaluation}"],
                                                "30,000,000 rows"),
        "progress: a 30M-row training history": (["progress", str(bomb_progress)], "30,000,000 rows"),
        "evaluate: a training folder with a 30M-row history": ([*ev, "--policy", str(bomb_history)],
                                                              "30,000,000 rows"),
        # paths the file system cannot take, and places a command may not write
        "pareto: a name over 255 bytes": (["pareto", "--out", str(tmp / ("n" * 256))], "more than the 255"),
        "run: a path over PATH_MAX": (["run", "--out", str(tmp / "/".join(["d" * 200] * 21))], "more than the 4,095"),
        "train: a config path over 255 bytes": ([*tr, "--out", out, "--config", str(tmp / ("c" * 300))],
                                                "File name too long"),
        "render: --out under /proc": (["render", "--policy", "nearest", *team, "--out", "/proc/o.gif"],
                                      "not writable"),
        "render: --out inside a training folder": (["render", "--policy", "nearest", *team, "--out",
                                                    str(marked_training / "fly.gif")], "`codesign train`"),
        "render: --out a folder": (["render", "--policy", "nearest", *team, "--out", str(tmp)], "is a folder"),
        "train: a resumed folder whose history was removed": ([*tr, "--out", str(no_history), "--talents",
                                                               "fixed:9,30,3"], "no training_history.parquet"),
        # an empty path (an unset shell variable) is never the current folder
        "run: empty --out": (["run", "--preset", "smoke", "--out", ""], "'--out': is empty"),
        "pareto: empty --out": (["pareto", "--preset", "smoke", "--out", ""], "'--out': is empty"),
        "train: empty --out": ([*tr, "--out", ""], "'--out': is empty"),
        "evaluate: empty --out": ([*ev[:3], "--out", "", "--policy", "edf", *team], "'--out': is empty"),
        "render: empty --out": (["render", "--policy", "nearest", *team, "--out", ""], "'--out': is empty"),
        "report: empty run folder": (["report", ""], "is empty"),
        "progress: empty run folder": (["progress", ""], "is empty"),
        "nested: empty run folder": (["lab", "nested", ""], "is empty"),
        "ablate: empty run folder": (["lab", "ablate", ""], "is empty"),
        "pareto: empty --config": (["pareto", "--out", out, "--config", ""], "'--config': is empty"),
        "compare: empty evaluation folder": (["lab", "compare", "a=", "b=x"], "NAME=FOLDER"),
        "compare: an empty folder in a group": (["lab", "compare", f"a=,{tmp}", f"b={tmp}"], "is empty"),
        # serve, ui, config
        "serve: invalid cron": (["serve", "--runs-root", str(tmp / "runs"), "--paper-cron", "every sunday"], "cron"),
        "serve: runs root is a file": (["serve", "--runs-root", str(a_file)], "not a folder"),
        "ui: port out of range": (["ui", "--port", "70000"], "--port"),
        "config: unknown config key": (["config", "--config", str(unknown_key)], "popsize"),
    }


#: configuration files of the wrong shape or type, each (file text, what the message names): every command that
#: reads --config refuses each the same way
TYPED_CONFIG_FILES = {
    "a section that is null": ("training: null\n", "training: must be a mapping"),
    "a section that is a list": ("training: []\n", "training: must be a mapping"),
    "a nested section that is a string": ("mrta:\n  bounds: wide\n", "mrta.bounds: must be a mapping"),
    "a bool as the seed": ("seed: true\n", "seed: Input should be a valid integer"),
    "a string as a whole number": ("training:\n  total_decisions: '2048'\n", "training.ppo.total_decisions"),
    "a float as a whole number": ("training:\n  total_decisions: 2048.5\n", "training.ppo.total_decisions"),
    "a string as a number": ("training:\n  learning_rate: '3e-4'\n", "training.ppo.learning_rate"),
    "a string in a bound": ("mrta:\n  bounds:\n    arm_length_m: ['0.1', 0.3]\n", "mrta.bounds.arm_length_m.0"),
    "a date as the seed": ("seed: 2024-01-01\n", "seed: Input should be a valid integer"),
    "a binary tag": ("preset: !!binary aGVsbG8=\n", "uses a YAML tag codesign does not read"),
    "a set tag": ("seed: !!set {1: null}\n", "uses a YAML tag codesign does not read"),
    "a timestamp tag": ("seed: !!timestamp 2024-01-01\n", "uses a YAML tag codesign does not read"),
    "a python tag": ("seed: !!python/object/apply:os.system ['true']\n", "uses a YAML tag codesign does not read"),
}
CONFIG_READERS = {
    "train": lambda out, config: ["train", "--preset", "smoke", "--out", out, "--config", config],
    "run": lambda out, config: ["run", "--preset", "smoke", "--out", out, "--config", config],
    "evaluate": lambda out, config: ["evaluate", "--preset", "smoke", "--out", out, "--config", config,
                                     "--policy", "edf", "--talents", "fixed:9.4,33,3"],
    "pareto": lambda out, config: ["pareto", "--preset", "smoke", "--out", out, "--config", config],
    "config": lambda out, config: ["config", "--preset", "smoke", "--config", config],
}


@pytest.mark.parametrize("command", list(CONFIG_READERS))
@pytest.mark.parametrize("case", list(TYPED_CONFIG_FILES))
def test_every_command_refuses_a_mistyped_config_file_alike(case, command, tmp_path, capsys):
    text, fragment = TYPED_CONFIG_FILES[case]
    config = _write(tmp_path / "config.yaml", text)
    before = snapshot(tmp_path)
    code = main(CONFIG_READERS[command](str(tmp_path / "out"), str(config)))
    assert_refused(code, capsys, fragment, tmp_path, before)


def test_a_table_bomb_is_refused_in_bounded_memory(tmp_path):
    """``codesign report`` on a run whose evaluation is a 30M-row bomb: exit 2, and the command's peak memory
    stays that of a bare command (the rows are never materialized; read whole, they take gigabytes)."""
    import subprocess
    import sys

    run = _run_folder(tmp_path, "run", evaluation=_table_bomb_bytes())
    measure = ("import resource, subprocess, sys; code = subprocess.run(sys.argv[1:]).returncode; "
               "print(code, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    done = subprocess.run([sys.executable, "-c", measure, sys.executable, "-m", "codesign_cli", "report", str(run)],
                          check=True, capture_output=True, text=True, timeout=120)
    code, peak_kib = (int(v) for v in done.stdout.split())
    assert code == 2 and "30,000,000 rows" in done.stderr, done.stderr
    assert peak_kib < 1024 * 1024, f"peak {peak_kib / 1024:.0f} MiB"


@pytest.mark.slow
def test_a_command_without_room_to_write_ends_on_one_error_line(tmp_path):
    """Under a 512 KiB file-size limit (``ulimit -f``) Prefect's database cannot be written: the executable
    exits 1 and its last line is the ``error:`` line, naming the limit (Prefect's and Ray's exit handlers,
    which print on the way out, run before it)."""
    import resource
    import subprocess
    import sys

    def small_files() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (512 * 1024, resource.RLIM_INFINITY))

    # the server that cannot write its database never answers: give up on it after 30 s
    env = {**os.environ, "PREFECT_HOME": str(tmp_path / "home"),
           "PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS": "30"}
    env.pop("PREFECT_API_URL", None)
    done = subprocess.run([str(Path(sys.executable).with_name("codesign")), "pareto", "--preset", "smoke", "--out",
                           str(tmp_path / "p")], env=env, preexec_fn=small_files, capture_output=True, text=True,
                          timeout=400, check=False)
    last = done.stderr.strip().splitlines()[-1]
    assert done.returncode == 1 and last.startswith("error: ") and "ulimit -f" in last, done.stderr[-2000:]
    assert not done.stdout.strip() or "error" not in done.stdout


def test_strings_as_boundary_coefficients_are_refused(tmp_path, capsys):
    for where in ("speed_band__lower_coef", "capacity_surface__coef"):
        boundary = _boundary_json(tmp_path / f"{where}.json", **{where: ["30", -0.5]})
        before = snapshot(tmp_path)
        code = main(["train", "--preset", "smoke", "--out", str(tmp_path / "out"), "--boundary", str(boundary)])
        assert_refused(code, capsys, where.replace("__", ".") + ".0: Input should be a valid number", tmp_path,
                        before)


@contextlib.contextmanager
def _time_limit(seconds: int):
    """Fail (TimeoutError) instead of hanging when the block runs longer than ``seconds`` (SIGALRM)."""
    def expired(signum, frame):
        raise TimeoutError(f"the command did not return within {seconds} s (blocked on a FIFO or device?)")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@functools.lru_cache(maxsize=1)
def _shared_cases() -> tuple[Path, dict[str, tuple[list[str], str]]]:
    """The cases' files, made once for the session (every case is refused without writing anything, which each
    test checks, so they share one folder), and the cases."""
    import atexit
    import shutil
    import tempfile

    root = Path(tempfile.mkdtemp(prefix="codesign-bad-input-"))
    atexit.register(shutil.rmtree, root, ignore_errors=True)
    return root, _cli_cases(root)


CLI_CASES = list(_shared_cases()[1])



@pytest.mark.parametrize("case", CLI_CASES)
def test_cli_bad_input(case, capsys):
    EXPLOIT_MARKER.unlink(missing_ok=True)
    root, cases = _shared_cases()
    argv, fragment = cases[case]
    before = snapshot(root)
    with _time_limit(60):  # a command that opened a FIFO (or read /dev/zero) would block here forever
        code = main(argv)
    assert_refused(code, capsys, fragment, root, before)
    assert not EXPLOIT_MARKER.exists(), "code from a file was executed"


def test_the_matrix_is_large_enough():
    assert len(CLI_CASES) >= 90 and len(API_CASES) >= 50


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
    from codesign_core.talents.boundary import TalentBoundary

    TalentBoundary.load(_write(tmp / "b.json", '{"range_km": '))


def _api_checkpoint_malicious(tmp: Path):
    from codesign_core.learning.checkpoint import load_checkpoint

    load_checkpoint(_malicious_torch_file(tmp / "m.pt"))


def _api_checkpoint_plain_pickle(tmp: Path):
    from codesign_core.learning.trained_policy import TrainedPolicy

    (tmp / "p.pt").write_bytes(pickle.dumps(_Exploit()))
    TrainedPolicy(tmp / "p.pt")


def _api_config_invalid(tmp: Path):
    resolve_config("smoke", overrides={"training": {"ppo": {"n_envs": 0}}})


def _api_config_unknown_preset(tmp: Path):
    resolve_config("enormous")


def _api_scales(tmp: Path):
    from codesign_core.vocabulary import parse_scales

    parse_scales("50x5,100")


def _api_talents(tmp: Path):
    from codesign_core.vocabulary import parse_talents

    parse_talents("fixed:9,33,0")


def _api_env_talents(tmp: Path):
    import gymnasium as gym

    import codesign_core  # noqa: F401  (registers the environment)

    gym.make("MRTAFlood-v0", n_tasks=10, n_uavs=2, talents={"range_km": -3.0, "speed_kmh": 30.0, "capacity": 3})


def _api_finalize_bad_target(tmp: Path):
    from codesign_core.talents.finalization import finalize_morphology
    from codesign_core.talents.uav_model import MRTA_BOUNDS

    finalize_morphology(np.array([9.0, np.nan, 3.0]), MRTA_BOUNDS)


def _api_report_missing(tmp: Path):
    from codesign_core.reporting.report import build_report

    build_report(tmp / "nothing")


def _api_run_folder_other_config(tmp: Path):
    from codesign_core.run_folder import check_run_folder

    (tmp / "config.yaml").write_text(resolve_config("smoke").to_yaml())
    check_run_folder(tmp, resolve_config("quick"))


def _env(**kwargs):
    import gymnasium as gym

    import codesign_core  # noqa: F401  (registers the environment)

    return gym.make("MRTAFlood-v0", **{"n_tasks": 10, "n_uavs": 2,
                                       "talents": {"range_km": 9.4, "speed_kmh": 33.0, "capacity": 3}, **kwargs})


def _api_env_step(action):
    def call(tmp: Path):
        env = _env()
        env.reset(seed=0)
        env.step(action)

    return call


def _api_env_huge_capacity(tmp: Path):
    _env(talents={"range_km": 9.4, "speed_kmh": 33.0, "capacity": 2**63})


def _api_env_too_many_tasks(tmp: Path):
    _env(n_tasks=20_000)


def _api_scale_one_task_over(tmp: Path):
    from codesign_core.vocabulary import Scale

    Scale(1_001, 5)


def _api_evaluate_chunk(seeds, seed=0):
    def call(tmp: Path):
        from codesign_core.evaluation.harness import evaluate_chunk
        from codesign_core.vocabulary import Scale

        evaluate_chunk("nearest", Scale(10, 2), np.array([9.4, 33.0, 3.0]), seeds, seed=seed)

    return call


def _api_evaluate_chunk_huge_capacity(tmp: Path):
    from codesign_core.evaluation.harness import evaluate_chunk
    from codesign_core.vocabulary import Scale

    evaluate_chunk("nearest", Scale(10, 2), np.array([9.4, 33.0, float(2**63)]), [0])


def _api_talents_huge_capacity(tmp: Path):
    from codesign_core.vocabulary import parse_talents

    parse_talents(f"fixed:9.4,33,{2**63}")


def _api_scales_huge(tmp: Path):
    from codesign_core.vocabulary import parse_scales

    parse_scales("50x5,100000000x5")


def _api_config(overrides):
    return lambda tmp: resolve_config("smoke", overrides=overrides)


def _api_boundary(**changes):
    def call(tmp: Path):
        from codesign_core.talents.boundary import TalentBoundary

        TalentBoundary.load(_boundary_json(tmp / "b.json", **changes))

    return call


def _api_yaml_nested(tmp: Path):
    from codesign_core.config import read_yaml_file

    read_yaml_file(_write(tmp / "c.yaml", "pareto: " + "[" * 100 + "]" * 100 + "\n"))  # parses; too deep to accept


def _api_yaml_self_reference(tmp: Path):
    from codesign_core.config import read_yaml_file

    read_yaml_file(_write(tmp / "c.yaml", "uav: &loop\n  - *loop\n"))  # a list that holds itself


def _api_yaml_alias_bomb(tmp: Path):
    from codesign_core.config import read_yaml_file

    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 10)]  # 9**10 values
    read_yaml_file(_write(tmp / "c.yaml", "\n".join(lines) + "\n"))


def _api_json_fifo(tmp: Path):
    from codesign_core.io import read_json_file

    with _time_limit(30):
        read_json_file(_fifo(tmp / "f.json"))


def _api_checkpoint(**changes):
    def call(tmp: Path):
        from codesign_core.learning.checkpoint import load_checkpoint

        load_checkpoint(_checkpoint(tmp / "c.pt", **changes))

    return call


def _api_checkpoint_zip_bomb(tmp: Path):
    from codesign_core.learning.checkpoint import load_checkpoint

    load_checkpoint(_zip_bomb(tmp / "c.pt"))


def _api_checkpoint_truncated_history(tmp: Path):
    from codesign_core.learning.checkpoint import latest_checkpoint, load_checkpoint

    folder = _training_folder(tmp / "run", history=b"PAR1\x15\x04")
    load_checkpoint(latest_checkpoint(folder))  # what a resume does first


def _api_labels_twins(tmp: Path):
    from codesign_core.evaluation.policies import check_policy_labels

    check_policy_labels(["edf", str(_training_folder(tmp / "a" / "codesign")),
                         str(_training_folder(tmp / "b" / "codesign"))])


def _api_trained_policy_named_edf(tmp: Path):
    from codesign_core.learning.trained_policy import TrainedPolicy

    TrainedPolicy(_training_folder(tmp / "edf"))


def _api_report_empty_evaluation(tmp: Path):
    from codesign_core.reporting.report import build_report

    columns = {k: pd.Series([], dtype=type(v)) for k, v in EVALUATION_ROW.items()}
    build_report(_run_tables(tmp, "run", pd.DataFrame(columns)))


def _api_report_history_without_column(tmp: Path):
    from codesign_core.reporting.report import write_report
    from codesign_core.reporting.run_results import RunResults

    row = pd.DataFrame([EVALUATION_ROW])
    front = pd.DataFrame({"range_km": [9.0], "speed_kmh": [33.0], "capacity": [3]})
    history = pd.DataFrame({"decisions": [64], "wall_s": [1.0]})  # lacks the talent columns
    run = RunResults(tmp, {}, {"mrta": front}, {}, {"mrta": {(0, "codesign"): history}}, row,
                     pd.DataFrame({"case": ["mrta"], "policy": ["edf"]}),
                     pd.DataFrame({"stage": ["x"], "case": ["mrta"], "wall_s": [1.0]}), ["mrta"])
    try:
        write_report(run)
    finally:
        assert not any(tmp.iterdir()), "write_report wrote something before refusing"


def _errors():
    from codesign_core.config import ConfigError
    from codesign_core.io import CorruptFileError
    from codesign_core.reporting.run_results import ReportInputError
    from codesign_core.run_folder import RunFolderError

    return ConfigError, CorruptFileError, ReportInputError, RunFolderError


API_CASES = {
    "read_table: truncated Parquet": (_api_read_table_truncated, "CorruptFileError", "t.parquet"),
    "read_table: random bytes": (_api_read_table_random, "CorruptFileError", "t.parquet"),
    "TalentBoundary.load: truncated JSON": (_api_boundary_truncated, "CorruptFileError", "b.json"),
    "load_checkpoint: code-running pickle": (_api_checkpoint_malicious, "CorruptFileError", "m.pt"),
    "TrainedPolicy: plain pickle": (_api_checkpoint_plain_pickle, "CorruptFileError", "p.pt"),
    "resolve_config: invalid value": (_api_config_invalid, "ConfigError", "training.ppo.n_envs"),
    "resolve_config: unknown preset": (_api_config_unknown_preset, "ConfigError", "enormous"),
    "parse_scales: malformed": (_api_scales, "ValueError", "100"),
    "parse_talents: zero capacity": (_api_talents, "ValueError", "capacity"),
    "MRTAFlood-v0: negative range": (_api_env_talents, "ValueError", "range"),
    "finalize_morphology: NaN target": (_api_finalize_bad_target, "ValueError", "finite"),
    "build_report: missing folder": (_api_report_missing, "ReportInputError", "nothing"),
    "check_run_folder: other configuration": (_api_run_folder_other_config, "RunFolderError", "differ"),
    # numbers
    "parse_talents: capacity 2**63": (_api_talents_huge_capacity, "ValueError", "[1, 1000]"),
    "parse_scales: 10**8 tasks": (_api_scales_huge, "ValueError", "1,000 tasks"),
    "MRTAFlood-v0: capacity 2**63": (_api_env_huge_capacity, "ValueError", "capacity"),
    "MRTAFlood-v0: 20,000 tasks": (_api_env_too_many_tasks, "ValueError", "tasks"),
    "Scale: 1,001 tasks": (_api_scale_one_task_over, "ValueError", "[1, 1,000], got 1001"),
    "resolve_config: 2000 tasks in a scale": (_api_config({"evaluation": {"scales": ["2000x200"]}}), "ConfigError",
                                              "1,000 tasks"),
    "resolve_config: a chunk too large for memory at 1000 tasks": (
        _api_config({"evaluation": {"scales": ["50x5", "1000x100"], "chunk_size": 100}}), "ConfigError",
        "use a chunk_size of at most 76"),
    "evaluate_chunk: capacity 2**63": (_api_evaluate_chunk_huge_capacity, "ValueError", "capacity"),
    "resolve_config: NaN UAV constant": (_api_config({"uav": {"air_density_kgm3": float("nan")}}), "ConfigError",
                                         "uav.air_density_kgm3"),
    "resolve_config: negative UAV constant": (_api_config({"uav": {"figure_of_merit": -0.5}}), "ConfigError",
                                              "figure_of_merit"),
    "resolve_config: infinite ent_coef": (_api_config({"training": {"ppo": {"ent_coef": float("inf")}}}), "ConfigError",
                                          "training.ppo.ent_coef"),
    "resolve_config: infinite OR-Tools cap": (_api_config({"evaluation": {"ortools_time_limit_s": float("inf")}}),
                                              "ConfigError", "evaluation.ortools_time_limit_s"),
    "resolve_config: NaN speed quantile": (_api_config({"boundary": {"speed_quantiles": [float("nan"), 0.9]}}),
                                           "ConfigError", "boundary.speed_quantiles"),
    "resolve_config: 5000 UAVs in a scale": (_api_config({"evaluation": {"scales": ["50x5000"]}}), "ConfigError",
                                             "1,000 UAVs"),
    # gymnasium actions, evaluation seeds: integers only
    "MRTAFlood-v0.step: 2.7": (_api_env_step(2.7), "ValueError", "integer"),
    "MRTAFlood-v0.step: '3'": (_api_env_step("3"), "ValueError", "integer"),
    "MRTAFlood-v0.step: inf": (_api_env_step(float("inf")), "ValueError", "integer"),
    "MRTAFlood-v0.step: True": (_api_env_step(True), "ValueError", "integer"),
    "MRTAFlood-v0.step: 0-d float array": (_api_env_step(np.array(3.0)), "ValueError", "integer"),
    "evaluate_chunk: float seeds": (_api_evaluate_chunk([1.5, 2.0]), "ValueError", "seeds must be integers"),
    "evaluate_chunk: string seeds": (_api_evaluate_chunk(["1"]), "ValueError", "seeds must be integers"),
    "evaluate_chunk: bool seeds": (_api_evaluate_chunk([True]), "ValueError", "seeds must be integers"),
    "evaluate_chunk: float policy seed": (_api_evaluate_chunk([1], seed=0.5), "ValueError", "seed must be"),
    # files
    "read_yaml_file: 100 levels deep": (_api_yaml_nested, "ConfigError", "nested more than 64 levels"),
    "read_yaml_file: self-referencing anchor": (_api_yaml_self_reference, "ConfigError", "nested more than 64"),
    "read_yaml_file: alias bomb": (_api_yaml_alias_bomb, "ConfigError", "more than 1,000,000 values"),
    "read_json_file: FIFO": (_api_json_fifo, "CorruptFileError", "FIFO"),
    "TalentBoundary.load: infinite range": (_api_boundary(range_km__max=float("inf")), "CorruptFileError",
                                            "range_km.max"),
    "TalentBoundary.load: negative speed band": (_api_boundary(speed_band__upper_coef=[-44.0, 1.0]),
                                                 "CorruptFileError", "speed_band.upper_coef"),
    "TalentBoundary.load: negative degree": (_api_boundary(speed_band__degree=-1, speed_band__lower_coef=[],
                                                           speed_band__upper_coef=[]), "CorruptFileError",
                                             "speed_band.degree"),
    "TalentBoundary.load: infinite capacity bound": (_api_boundary(capacity_surface__max=float("inf")),
                                                     "CorruptFileError", "capacity_surface.max"),
    "TalentBoundary.load: capacity above 1000": (_api_boundary(capacity_surface__max=10**6), "CorruptFileError",
                                                 "capacity_surface.min/max"),
    "load_checkpoint: no updates": (_api_checkpoint(updates=_DROP), "CorruptFileError", "missing 'updates'"),
    "load_checkpoint: no settings, no policy": (_api_checkpoint(settings=_DROP, policy=_DROP), "CorruptFileError",
                                                "missing 'policy', 'settings'"),
    "load_checkpoint: invalid settings": (_api_checkpoint(settings={"network": {"width": 0}}), "CorruptFileError",
                                          "settings"),
    "load_checkpoint: NaN talents": (_api_checkpoint(pinned_talents=[float("nan"), 33.0, 3.0]), "CorruptFileError",
                                     "pinned_talents"),
    "load_checkpoint: co-design without boundary": (_api_checkpoint(codesign=True), "CorruptFileError", "boundary"),
    "load_checkpoint: zip bomb": (_api_checkpoint_zip_bomb, "CorruptFileError", "unpacks to"),
    "load_checkpoint: truncated training history": (_api_checkpoint_truncated_history, "CorruptFileError",
                                                    "training_history.parquet"),
    # labels, reports
    "check_policy_labels: two folders named codesign": (_api_labels_twins, "ValueError", "share the label 'codesign'"),
    "TrainedPolicy: folder named edf": (_api_trained_policy_named_edf, "ValueError", "built-in policy 'edf'"),
    "build_report: empty evaluation table": (_api_report_empty_evaluation, "ReportInputError", "is empty"),
    "write_report: history without talent columns": (_api_report_history_without_column, "ReportInputError",
                                                     "talent_range_km"),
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


def test_values_at_the_limits_and_integer_types_are_still_accepted(tmp_path):
    """The refusals above are not over-eager: limits are inclusive, numpy integers are integers."""
    from codesign_core.evaluation.harness import evaluate_chunk
    from codesign_core.learning.checkpoint import load_checkpoint
    from codesign_core.limits import MAX_CAPACITY, MAX_RANGE_KM, MAX_SPEED_KMH, MAX_TASKS, MAX_UAVS
    from codesign_core.vocabulary import Scale, parse_scales, parse_talents

    assert parse_talents(f"fixed:{MAX_RANGE_KM:g},{MAX_SPEED_KMH:g},{MAX_CAPACITY}").tolist() == [1000.0, 500.0, 1000.0]
    assert parse_scales(f"{MAX_TASKS}x{MAX_UAVS}") == [Scale(1_000, 1_000)]
    env = _env()
    obs, _ = env.reset(seed=0)
    for as_type in (np.int64, lambda a: np.array(a, dtype=np.int32)):  # numpy scalar, 0-d integer array
        obs, _, terminated, _, _ = env.step(as_type(np.flatnonzero(obs["mask"])[0]))
        assert not terminated
    rows = evaluate_chunk("nearest", Scale(10, 2), np.array([9.4, 33.0, 3.0]), np.array([3, 4], dtype=np.uint32),
                          seed=np.int64(1))
    assert rows["episode_seed"].tolist() == [3, 4]
    assert load_checkpoint(_checkpoint(tmp_path / "ok.pt"))["updates"] == 1


# ------------------------------------------------------------------------------------------------ places and services
def _closed_port() -> int:
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]  # nothing listens once the probe is closed


def _place_and_service_cases(tmp: Path, monkeypatch) -> dict[str, tuple[list[str], str]]:
    """Cases that need a place or a service set up around the command (argv, fragment)."""
    import socket
    import tempfile

    loop = tmp / "loop"
    loop.symlink_to(loop)
    dangling = tmp / "dangling"
    dangling.symlink_to(tmp / "nowhere")
    finished = _run_tables(tmp, "finished_run", pd.DataFrame([EVALUATION_ROW]))
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    busy_port = listener.getsockname()[1]
    real_temporary_directory = tempfile.TemporaryDirectory

    def write_probe(**kwargs):  # the run folder behaves as on a read-only mount (root may write anywhere)
        if "finished_run" in str(kwargs.get("dir")):
            raise OSError(30, "Read-only file system")
        return real_temporary_directory(**kwargs)

    monkeypatch.setattr("codesign_core.output_folder.tempfile.TemporaryDirectory", write_probe)
    pareto = ["pareto", "--preset", "smoke", "--executor", "threads"]
    return {
        "pareto: --out a symlink loop": ([*pareto, "--out", str(loop)], "symlink loop"),
        "pareto: --out a dangling symlink": ([*pareto, "--out", str(dangling)], "dangling symlink"),
        "pareto: --out under a dangling symlink": ([*pareto, "--out", str(dangling / "sub")], "dangling symlink"),
        "report: read-only run folder": (["report", str(finished)], "Read-only file system"),
        "run: --ray-address nobody answers": (["run", "--preset", "smoke", "--out", str(tmp / "out"),
                                               "--ray-address", f"127.0.0.1:{_closed_port()}"], "no Ray cluster"),
        "run: --ray-address not host:port": (["run", "--preset", "smoke", "--out", str(tmp / "out"),
                                              "--ray-address", "nohost"], "HOST:PORT"),
        "run: --ray-address on another machine, no Prefect API it reaches": (
            ["run", "--preset", "smoke", "--out", str(tmp / "out"), "--ray-address", "10.255.255.1:6379"],
            "cannot reach this command's Prefect API on a temporary server"),
        "ui: port already in use": (["ui", "--port", str(busy_port)], "in use"),
        "pareto: PREFECT_API_URL at a closed port": ([*pareto, "--out", str(tmp / "out")], "does not answer"),
    }, listener


PLACE_AND_SERVICE_CASES = ["pareto: --out a symlink loop", "pareto: --out a dangling symlink",
                           "pareto: --out under a dangling symlink", "report: read-only run folder",
                           "run: --ray-address nobody answers", "run: --ray-address not host:port",
                           "run: --ray-address on another machine, no Prefect API it reaches",
                           "ui: port already in use", "pareto: PREFECT_API_URL at a closed port"]


@pytest.mark.parametrize("case", PLACE_AND_SERVICE_CASES)
def test_cli_refuses_unusable_places_and_silent_services(case, tmp_path, capsys, monkeypatch):
    import time

    cases, listener = _place_and_service_cases(tmp_path, monkeypatch)
    argv, fragment = cases[case]
    if "PREFECT_API_URL" in case:
        monkeypatch.setenv("PREFECT_API_URL", f"http://127.0.0.1:{_closed_port()}/api")
    if "another machine" in case:  # a cluster there would answer: only the Prefect API is missing
        monkeypatch.setattr("orchestration.services.check_ray_address", lambda address: None)
    before = snapshot(tmp_path)
    start = time.monotonic()
    with listener, _time_limit(60):
        code = main(argv)
    assert_refused(code, capsys, fragment, tmp_path, before)
    assert time.monotonic() - start < 30, "a service that does not answer must be refused quickly"
