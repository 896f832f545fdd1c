"""The Prefect UI, checked in a real browser: `codesign ui`, the smoke reproduction reporting to it, and the
reproduce flow run's pages in headless Chromium (slow; `make test-ui` installs Debian's chromium and runs it).

What a user would look at: the reproduce run's page (its task graph: the screenshot), its subflow runs, and
in each subflow's "Task Runs" tab the task runs of the graph: the six NSGA-II runs of each case, every
training, and every evaluation chunk. The expected names and counts come from the server's API; the test
checks that the browser shows them. ``CODESIGN_UI_SCREENSHOT=PATH`` also keeps the graph's screenshot there
(docs/figures/ui_reproduce.png was made so).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from tests.browser import HeadlessChromium, chromium_path
from tests.processes import prefect_home, stop_group

pytestmark = pytest.mark.slow

CODESIGN = str(Path(sys.executable).with_name("codesign"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _post(api: str, path: str, body: dict) -> list[dict]:
    request = urllib.request.Request(f"{api}{path}", data=json.dumps(body).encode(), method="POST",
                                     headers={"content-type": "application/json"})
    with urllib.request.urlopen(request, timeout=30) as response:
        return json.load(response)


def _get(api: str, path: str) -> dict:
    with urllib.request.urlopen(f"{api}{path}", timeout=30) as response:
        return json.load(response)


@pytest.fixture
def ui_server(tmp_path):
    """`codesign ui` on a free port with a database of its own; yields (environment, API URL, UI URL)."""
    port = _free_port()
    env = {**os.environ, "PREFECT_HOME": str(prefect_home(tmp_path / "prefect-home"))}
    env.pop("PREFECT_API_URL", None)
    log = (tmp_path / "ui.log").open("w")
    server = subprocess.Popen([CODESIGN, "ui", "--port", str(port)], env=env, stdout=log, stderr=subprocess.STDOUT,
                              start_new_session=True)
    api, ui = f"http://127.0.0.1:{port}/api", f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                with urllib.request.urlopen(f"{api}/health", timeout=5):
                    break
            except OSError:
                if server.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"`codesign ui` did not come up: {(tmp_path / 'ui.log').read_text()[-2000:]}")
                time.sleep(1)
        yield {**env, "PREFECT_API_URL": api}, api, ui
    finally:
        stop_group(server, signal.SIGINT)  # the command's own Ctrl-C path
        log.close()


def _subflows(api: str, parent_id: str) -> list[tuple[str, dict]]:
    """(flow name, flow run) of the subflow runs of a flow run, oldest first."""
    runs = _post(api, "/flow_runs/filter", {"flow_runs": {"parent_flow_run_id": {"any_": [parent_id]}},
                                            "sort": "START_TIME_ASC"})
    return [(_get(api, f"/flows/{run['flow_id']}")["name"], run) for run in runs]


def _task_run_names(api: str, flow_run_id: str) -> list[str]:
    runs = _post(api, "/task_runs/filter", {"flow_runs": {"id": {"any_": [flow_run_id]}}, "limit": 200})
    return [run["name"] for run in runs]


def test_the_ui_shows_the_smoke_reproductions_task_graph_in_a_browser(ui_server, tmp_path):
    assert chromium_path() is not None, "chromium is not installed: `make test-ui` installs Debian's chromium"
    env, api, ui = ui_server
    result = subprocess.run([CODESIGN, "run", "--preset", "smoke", "--out", str(tmp_path / "run")], env=env,
                            capture_output=True, text=True, timeout=900, check=False)
    assert result.returncode == 0, result.stderr[-3000:]

    [reproduce] = _post(api, "/flow_runs/filter", {"flows": {"name": {"any_": ["reproduce"]}}})
    assert reproduce["state_type"] == "COMPLETED"
    subflows = _subflows(api, reproduce["id"])
    names = [name for name, _ in subflows]
    assert names.count("talent-pareto") == 2 and names.count("evaluate-seeds") == 1 and "train-policies" in names

    with HeadlessChromium() as browser:
        browser.navigate(f"{ui}/runs/flow-run/{reproduce['id']}")
        browser.wait_for_text(reproduce["name"], "Completed", "Subflow Runs")
        # the task graph is drawn on a canvas after the page's text is there: a drawn page, not a blank one
        deadline = time.monotonic() + 30
        while (shot := browser.screenshot(tmp_path / "ui_reproduce.png")).stat().st_size <= 20_000:
            assert time.monotonic() < deadline, "the flow run's page stayed blank for 30 s"
            time.sleep(0.5)
        if keep := os.environ.get("CODESIGN_UI_SCREENSHOT"):
            shutil.copyfile(shot, keep)
        browser.click_text("Subflow Runs")
        browser.wait_for_text(*{run["name"] for _, run in subflows})

        for flow_name, run in subflows:
            tasks = _task_run_names(api, run["id"])
            browser.navigate(f"{ui}/runs/flow-run/{run['id']}")
            browser.wait_for_text(run["name"], "Task Runs")
            browser.click_text("Task Runs")
            # the tab's header counts every task run of the subflow; the list shows them (first page)
            text = browser.wait_for_text(f"{len(tasks)} Task runs")
            if flow_name == "talent-pareto":
                nsga2 = sorted(name for name in tasks if name.startswith("nsga2-"))
                assert len(nsga2) == 6
                text = browser.wait_for_text(*nsga2)
            elif flow_name == "train-policies":
                trainings = [name for name in tasks if name.startswith("train-")]
                assert any(name.endswith("-codesign") for name in trainings)
                text = browser.wait_for_text(*trainings[:10])
            elif flow_name == "evaluate-seeds":  # every seed of both cases, one pool of chunks
                chunks = [name for name in tasks if "-chunk" in name]
                assert chunks
                text = browser.wait_for_text(chunks[0])
            assert "Failed" not in text.split("Task runs", 1)[-1].split("Newest to Oldest", 1)[-1]
