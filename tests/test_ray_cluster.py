"""A real multi-node Ray cluster: the smoke reproduction joins it with ``--ray-address`` and its trainings,
evaluations and NSGA-II runs execute on the cluster's nodes (issue 14 §4; docs/ray.md).

The cluster is a head and one worker node, each with one CPU, started by ``ray.cluster_utils.Cluster`` in
a helper process, bound to 127.0.0.1 (GCS, raylets, dashboard; no Ray Client server) and with token
authentication on. Two things every process of the test needs, found by trying (Ray 2.60):

* ``RAY_AUTH_MODE=token`` and the cluster's ``RAY_AUTH_TOKEN``: a driver given an explicit address never
  turns token authentication on by itself (even with ``~/.ray/auth_token`` present), and without the
  token it fails after about 20 s with "Authentication token is missing or incorrect";
* ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``: without it Ray replaces 127.0.0.1 in an address by the
  machine's own address (``resolve_ip_for_localhost``), where nothing of this cluster listens. The
  variable keeps Ray on the loopback address (its single-machine mode) and changes nothing else here.
  A cluster of several machines uses their real addresses and needs neither this nor the helper.

``RAY_TMPDIR`` keeps the cluster's files (and its ``ray_current_cluster`` file, which a plain
``ray.init()`` elsewhere on the machine would otherwise join) out of ``/tmp/ray``. Every process of the
test carries a tag in its environment; after the cluster is shut down (also when the test fails) any
tagged survivor is killed and reported. The test takes a few minutes: marked slow (`make test-slow`).
"""

from __future__ import annotations

import json
import math
import os
import secrets
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import pytest

from codesign_core.io import read_table
from tests.processes import prefect_home, stop_group, tagged_processes

ROOT = Path(__file__).resolve().parents[1]
TAG = "CODESIGN_RAY_CLUSTER_TEST_TAG"

#: runs in its own process: starts the cluster, prints its addresses, shuts it down when stdin closes
#: (the test ends or dies) or on SIGTERM
CLUSTER = r"""
import json, os, signal, sys
from ray.cluster_utils import Cluster

spec = json.loads(sys.argv[1])
signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
os.makedirs(spec["temp_dir"], exist_ok=True)
loopback = {"node_ip_address": "127.0.0.1", "temp_dir": spec["temp_dir"]}
cluster = Cluster()
try:
    head = cluster.add_node(**loopback, num_cpus=1, include_dashboard=True, dashboard_host="127.0.0.1",
                            dashboard_port=spec["dashboard_port"], ray_client_server_port=None)
    worker = cluster.add_node(**loopback, num_cpus=1)
    print(json.dumps({"address": cluster.address, "dashboard": "http://" + cluster.webui_url,
                      "head": head.node_id, "worker": worker.node_id}), flush=True)
    sys.stdin.read()
finally:
    cluster.shutdown()
"""

#: runs with the cluster's environment: what Ray's state API knows about the cluster, as JSON
STATE = r"""
import json, sys
from ray.util.state import list_actors, list_nodes, list_tasks

address = sys.argv[1]
nodes = [{"node_id": n.node_id, "ip": n.node_ip, "state": n.state, "head": n.is_head_node,
          "cpus": n.resources_total.get("CPU", 0)} for n in list_nodes(address=address, limit=100)]
tasks = [{"name": t.name, "state": t.state, "node_id": t.node_id, "job_id": t.job_id}
         for t in list_tasks(address=address, limit=10_000, raise_on_missing_output=False)]
actors = [{"class": a.class_name, "state": a.state, "node_id": a.node_id}
          for a in list_actors(address=address, limit=10_000, raise_on_missing_output=False)]
print(json.dumps({"nodes": nodes, "tasks": tasks, "actors": actors}))
"""


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _kill_survivors(tag: str, grace_s: float = 15.0) -> list[int]:
    """Wait ``grace_s`` for tagged processes to go, SIGKILL the rest; returns the ones that had to be killed."""
    deadline = time.monotonic() + grace_s
    while (alive := tagged_processes(TAG, tag)) and time.monotonic() < deadline:
        time.sleep(0.5)
    for pid in alive:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return alive


@pytest.fixture
def ray_cluster(tmp_path):
    """A two-node Ray cluster on 127.0.0.1 with token authentication: yields its addresses, node ids and
    the environment a client needs; shuts it down and leaves no process of the test behind."""
    tag = uuid.uuid4().hex
    base = Path(tempfile.mkdtemp(prefix="rc-", dir="/tmp"))  # short: Ray's socket paths must stay < 108 bytes
    env = {**os.environ, TAG: tag, "RAY_TMPDIR": str(base), "RAY_AUTH_MODE": "token",
           "RAY_AUTH_TOKEN": secrets.token_hex(32), "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
           "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_ADDRESS", None)
    spec = {"temp_dir": str(base / "ray"), "dashboard_port": _free_port()}
    with open(tmp_path / "cluster.log", "w") as log:  # the helper keeps its own copy of the descriptor
        helper = subprocess.Popen([sys.executable, "-c", CLUSTER, json.dumps(spec)], env=env, stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, stderr=log, text=True, cwd=ROOT, start_new_session=True)
    try:
        # the helper prints one line once both nodes are up (or dies); a start that hangs fails after 300 s
        ready, _, _ = select.select([helper.stdout], [], [], 300)
        line = helper.stdout.readline() if ready else ""
        if not line:
            stop_group(helper, grace_s=30)
            helper.wait(timeout=60)
            pytest.fail(f"the cluster did not start ({helper.returncode}): "
                        f"{(tmp_path / 'cluster.log').read_text()[-3000:]}")
        yield {**json.loads(line), "env": env, "tag": tag}
    finally:
        helper.stdin.close()  # the helper shuts the cluster down
        try:
            helper.wait(timeout=90)
        except subprocess.TimeoutExpired:
            stop_group(helper, grace_s=30)
        survivors = _kill_survivors(tag)
        shutil.rmtree(base, ignore_errors=True)
        assert not survivors, f"processes outlived the cluster and were killed: {survivors}"


def _state(cluster: dict, env: dict | None = None) -> dict | subprocess.CompletedProcess:
    """Ray's state API on the cluster, from a process with ``env`` (default: the cluster's, with the token)."""
    result = subprocess.run([sys.executable, "-c", STATE, cluster["dashboard"]], env=env or cluster["env"],
                            check=False, capture_output=True, text=True, timeout=120, cwd=ROOT)
    if env is not None:
        return result
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads(result.stdout.strip().splitlines()[-1])


def _run_files(out: Path) -> list[Path]:
    """Every file a smoke run writes (tests/test_flows.py checks their contents on threads)."""
    files = [Path(name) for name in ("config.yaml", "evaluation.parquet", "morphology.parquet", "costs.parquet",
                                     "generalization.parquet", "report.md", "report.html")]
    for case in ("mrta", "srta"):
        files += [Path(case, name) for name in ("pareto.parquet", "boundary.json", "pareto_front.png")]
        files += [Path("figures", f"{kind}_{case}.png")
                  for kind in ("pareto", "training", "training_compared", "completion")]
        files.append(Path("figures", f"episode_{case}.gif"))
        seed = Path(case, "seed-0")
        files += [seed / "evaluation" / name for name in ("evaluation.parquet", "evaluation_timing.parquet",
                                                           "evaluation_summary.parquet")]
        files += [seed / "evaluation" / f"completion_{n}x{1 if case == 'srta' else n // 10}.png"
                  for n in (50, 100, 150)]
        trainings = sorted(p.name for p in (out / seed).glob("baseline-*"))
        assert trainings, f"no baseline was trained for {case}"
        for training in ("codesign", *trainings):
            files += [seed / training / name for name in ("training_history.parquet", "training_history.png")]
            assert list((out / seed / training / "checkpoints").glob("*.pt")), f"{seed / training}: no checkpoint"
    return files


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_smoke_run_on_a_two_node_ray_cluster(ray_cluster, tmp_path):
    cluster, out = ray_cluster, tmp_path / "run"
    before = _state(cluster)
    assert {(n["node_id"], n["state"], n["ip"]) for n in before["nodes"]} == {
        (cluster["head"], "ALIVE", "127.0.0.1"), (cluster["worker"], "ALIVE", "127.0.0.1")}
    tokenless = {k: v for k, v in cluster["env"].items() if k not in ("RAY_AUTH_MODE", "RAY_AUTH_TOKEN")}
    refused = _state(cluster, {**tokenless, "HOME": str(tmp_path)})  # no token, nor a ~/.ray/auth_token
    assert refused.returncode != 0 and "AuthenticationError" in refused.stderr, "the cluster answers without a token"

    env = {**cluster["env"], "PREFECT_HOME": str(prefect_home(tmp_path / "prefect-home"))}
    env.pop("PREFECT_API_URL", None)  # the command starts (and stops) its own temporary Prefect server
    argv = [sys.executable, "-m", "codesign_cli", "run", "--preset", "smoke", "--out", str(out),
            "--ray-address", cluster["address"]]
    with open(tmp_path / "run.log", "w") as log:
        command = subprocess.Popen(argv, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT,
                                   start_new_session=True)
    try:
        code = command.wait(timeout=1200)
    finally:
        stop_group(command, grace_s=60)
    assert code == 0, (tmp_path / "run.log").read_text()[-4000:]

    # the run folder is complete
    missing = [str(f) for f in _run_files(out) if not (out / f).is_file() or (out / f).stat().st_size == 0]
    assert not missing, f"missing from the run folder: {missing}"
    evaluation = read_table(out / "evaluation.parquet", "evaluation")
    assert set(evaluation["case"]) == {"mrta", "srta"}
    assert "<table>" in (out / "report.html").read_text()

    # ... and its work ran on the cluster's two nodes
    state = _state(cluster)
    nodes = {cluster["head"], cluster["worker"]}
    assert {n["node_id"] for n in state["nodes"] if n["state"] == "ALIVE"} == nodes
    finished: dict[str, list[str]] = {}
    for task in state["tasks"]:
        if task["state"] == "FINISHED":
            finished.setdefault(task["name"], []).append(task["node_id"])
    trainings = len(list(out.glob("*/seed-0/codesign"))) + len(list(out.glob("*/seed-0/baseline-*")))
    assert len(finished.get("train-policy", [])) == trainings
    chunk = 3  # smoke: evaluation.chunk_size
    generalization = read_table(out / "generalization.parquet", "generalization")  # smoke: 200x20, on Ray too
    teams = read_table(out / "teams.parquet", "teams")  # nearest-feasible flying each baseline's talents
    chunks = sum(math.ceil(n / chunk) for table, by in ((evaluation, []), (generalization, []), (teams, ["talents_of"]))
                 for n in table.groupby(["case", "training_seed", *by, "policy", "n_tasks"]).size())
    assert len(finished.get("evaluate-chunk", [])) == chunks
    assert len(finished.get("nsga2-run", [])) == 2 * 6  # --ray-address puts the NSGA-II runs on Ray too
    used = {name: set(where) for name, where in finished.items()}
    per_node = {name: {role: where.count(cluster[role]) for role in ("head", "worker")}
                for name, where in sorted(finished.items())}
    print(f"finished Ray tasks per node: {per_node}")
    assert set().union(*used.values()) <= nodes
    assert used["train-policy"] | used["evaluate-chunk"] == nodes, f"work ran on {used}, not on both nodes"
    assert not [t for t in state["tasks"] if t["state"] == "FAILED"], "a task failed on the cluster"
    assert not state["actors"]  # in-process rollouts (the default): no actor
