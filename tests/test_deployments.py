"""UI and scheduling: `codesign ui` serves a Prefect server on 127.0.0.1, `codesign serve` registers the
reproduction's deployments, and a triggered smoke deployment runs to completion. Also checks that
deployments/prefect.yaml and docker/ point at things that exist."""

from __future__ import annotations

import inspect
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
import yaml

from tests.processes import prefect_home, stop_group

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _wait(predicate, timeout_s: float, what: str, proc: subprocess.Popen | None = None, log: Path | None = None):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"{what}: process exited with {proc.returncode}:\n{log.read_text()[-3000:] if log else ''}")
        try:
            value = predicate()
        except httpx.HTTPError:
            value = None
        if value:
            return value
        time.sleep(1.0)
    pytest.fail(f"timed out after {timeout_s:.0f} s waiting for {what}:\n{log.read_text()[-3000:] if log else ''}")


@pytest.fixture(scope="module")
def prefect_server(tmp_path_factory):
    """`codesign ui` on a free port, in its own PREFECT_HOME; yields (api_url, env for clients)."""
    home = prefect_home(tmp_path_factory.mktemp("prefect-home"))
    port = _free_port()
    env = {key: value for key, value in os.environ.items() if key not in ("PREFECT_API_URL", "PREFECT_HOME")}
    env |= {"PREFECT_HOME": str(home), "PREFECT_SERVER_ANALYTICS_ENABLED": "false", "PREFECT_LOGGING_LEVEL": "INFO"}
    log = home / "server.log"
    with log.open("w") as sink:
        proc = subprocess.Popen([sys.executable, "-m", "codesign_cli", "ui", "--port", str(port)], cwd=ROOT, env=env,
                                stdout=sink, stderr=subprocess.STDOUT, start_new_session=True)
    api = f"http://127.0.0.1:{port}/api"
    try:
        _wait(lambda: httpx.get(f"{api}/health", timeout=5).status_code == 200, 180, "the Prefect server", proc, log)
        assert f"PREFECT_API_URL={api}" in log.read_text()
        yield api, env | {"PREFECT_API_URL": api}
    finally:
        stop_group(proc, signal.SIGINT, grace_s=20)


def test_ui_listens_on_loopback_only(prefect_server):
    api, _ = prefect_server
    port = int(api.rsplit(":", 1)[1].split("/")[0])
    try:
        addresses = {info[4][0] for info in socket.getaddrinfo(socket.gethostname(), None)}
    except socket.gaierror:  # a host name that does not resolve: check the interfaces' addresses instead
        addresses = set()
    if shutil.which("hostname"):
        addresses |= set(subprocess.run(["hostname", "-I"], capture_output=True, text=True, check=False).stdout.split())
    addresses -= {"127.0.0.1", "::1"}
    for address in addresses:  # another interface of this machine must not answer
        with socket.socket(socket.AF_INET6 if ":" in address else socket.AF_INET) as sock:
            sock.settimeout(2)
            assert sock.connect_ex((address, port)) != 0, f"the UI answers on {address}"


@pytest.fixture(scope="module")
def served(prefect_server, tmp_path_factory):
    """`codesign serve` against the module's server; yields (api_url, {deployment name: deployment}, runs root,
    the serve process, its log) once its three deployments are registered."""
    api, env = prefect_server
    folder = tmp_path_factory.mktemp("serve")
    runs, log = folder / "runs", folder / "serve.log"
    with log.open("w") as sink:
        proc = subprocess.Popen([sys.executable, "-m", "codesign_cli", "serve", "--runs-root", str(runs)], cwd=ROOT,
                                env=env, stdout=sink, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        def deployments():
            response = httpx.post(f"{api}/deployments/filter", json={}, timeout=10)
            return {d["name"]: d for d in response.json()} if response.status_code == 200 else None

        found = _wait(lambda: (d := deployments()) and len(d) == 3 and d, 120, "the deployments", proc, log)
        yield api, found, runs, proc, log
    finally:
        stop_group(proc, signal.SIGINT, grace_s=20)


def test_serve_registers_the_reproductions_deployments_with_their_schedules(served):
    _, found, _, _, _ = served
    assert set(found) == {"smoke-on-demand", "quick-on-demand", "paper-weekly"}
    schedules = found["paper-weekly"]["schedules"]
    assert [s["schedule"]["cron"] for s in schedules] == ["0 2 * * 0"]
    assert not found["quick-on-demand"]["schedules"]


# a whole smoke reproduction through the scheduler (60-90 s): `make test-slow`; the default suite runs the same
# flow through the CLI (tests/test_flows.py) and the deployments' registration above
@pytest.mark.slow
def test_a_triggered_smoke_deployment_runs_to_completion(served, tmp_path):
    api, found, runs, proc, log = served
    # in-process executors and the team alone: this test is about scheduling (Ray, the single robot and
    # the whole smoke DAG have tests of their own), and it is faster
    threads = tmp_path / "threads.yaml"
    threads.write_text("cases: [mrta]\nevaluation: {executor: threads}\ntraining: {executor: threads}\n")

    def create_run():  # a loaded server answers 503 for a while: a transient refusal, so ask again
        response = httpx.post(f"{api}/deployments/{found['smoke-on-demand']['id']}/create_flow_run",
                              json={"parameters": {"config_file": str(threads)}}, timeout=10)
        return None if response.status_code == 503 else response

    run = _wait(create_run, 60, "the flow run to be created", proc, log)
    assert run.status_code == 201, run.text
    run_id = run.json()["id"]

    def final_state():
        state = httpx.get(f"{api}/flow_runs/{run_id}", timeout=10).json()["state"]["type"]
        return state if state in ("COMPLETED", "FAILED", "CRASHED", "CANCELLED") else None

    assert _wait(final_state, 540, "the smoke flow run", proc, log) == "COMPLETED", log.read_text()[-4000:]
    out = runs / "smoke-on-demand"
    for name in ("config.yaml", "evaluation.parquet", "morphology.parquet", "costs.parquet", "report.md",
                 "report.html", "mrta/pareto.parquet", "mrta/boundary.json", "figures/completion_mrta.png"):
        assert (out / name).is_file(), name
    assert not (out / "srta").exists()  # the run's configuration came from the triggered run's parameters


def test_prefect_yaml_declares_the_served_deployments():
    from flows import deployments
    from flows.reproduce import reproduce_preset

    spec = yaml.safe_load((ROOT / "deployments" / "prefect.yaml").read_text())
    declared = {d["name"]: d for d in spec["deployments"]}
    assert set(declared) == set(deployments.DEPLOYMENTS)
    parameters = set(inspect.signature(reproduce_preset.fn).parameters)
    for name, (preset, cron, _) in deployments.DEPLOYMENTS.items():
        entry = declared[name]
        module, function = entry["entrypoint"].split(":")
        assert (ROOT / module).is_file() and function == "reproduce_preset"
        assert entry["parameters"]["preset"] == preset and set(entry["parameters"]) <= parameters
        assert [s["cron"] for s in entry.get("schedules", [])] == ([cron] if cron else [])
        assert entry["work_pool"]["name"] == spec["deployments"][0]["work_pool"]["name"]


def test_docker_files_are_consistent_with_the_project():
    compose = yaml.safe_load((ROOT / "docker" / "compose.yaml").read_text())
    services = compose["services"]
    assert set(services) == {"prefect-server", "ray-head", "worker"}
    for service in services.values():
        assert service["build"] == {"context": "..", "dockerfile": "docker/Dockerfile"}
        for port in service.get("ports", []):
            assert port.startswith("127.0.0.1:"), f"{port} is published beyond the loopback interface"
    worker = services["worker"]
    assert worker["environment"]["PREFECT_API_URL"] == "http://prefect-server:4200/api"
    assert worker["environment"]["RAY_ADDRESS"].startswith("ray://ray-head:")
    assert "--pool codesign" in " ".join(worker["entrypoint"])
    assert any(v.endswith(":/opt/codesign/runs") for v in worker["volumes"])
    pool = yaml.safe_load((ROOT / "deployments" / "prefect.yaml").read_text())["deployments"][0]["work_pool"]["name"]
    assert pool == "codesign"

    dockerfile = (ROOT / "docker" / "Dockerfile").read_text().splitlines()
    assert any("torch==2.13.0" in line and "whl/cpu" in line for line in dockerfile)
    for line in dockerfile:
        if line.startswith("COPY "):
            for source in line.split()[1:-1]:
                assert (ROOT / source).exists(), f"Dockerfile copies {source}, which does not exist"
    assert any(line.startswith("USER ") and "root" not in line for line in dockerfile)
    assert services["ray-head"]["volumes"] == worker["volumes"], "Ray tasks must see the worker's run folders"
