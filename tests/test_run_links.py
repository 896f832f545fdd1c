"""Which Prefect server a command reports to, and the line it ends with: a link to its flow run that still works
after the command (orchestration/prefect_api.py).

The commands run in process against the session's Prefect test server; what differs between the cases is only
which server the command believes it has (configured, a running ``codesign ui``, or a temporary one).
"""

from __future__ import annotations

import json
import re
import shlex

import pytest

from codesign_cli.app import main
from orchestration import prefect_api as servers

EVALUATE = ["evaluate", "--preset", "smoke", "--policy", "nearest", "--talents", "fixed:10,23,4", "--scales", "20x2",
            "--episodes", "2", "--executor", "threads"]
PARETO = ["pareto", "--preset", "smoke", "--executor", "threads"]
LINK = re.compile(r"/runs/flow-run/([0-9a-f-]{36})$")


def _last_line(capsys) -> str:
    return capsys.readouterr().out.strip().splitlines()[-1]


def _flow_name(flow_run_id: str) -> str:
    """The name of the flow of a flow run, read back from the server the tests report to."""
    from prefect.client.orchestration import get_client

    with get_client(sync_client=True) as client:
        return client.read_flow(client.read_flow_run(flow_run_id).flow_id).name


def _test_server_ui() -> str:
    from prefect.settings import PREFECT_API_URL

    return PREFECT_API_URL.value().removesuffix("/api")


@pytest.mark.parametrize(("argv", "flow"), [(EVALUATE, "evaluate"), (PARETO, "talent-pareto")])
def test_a_command_on_a_configured_server_ends_with_its_flow_runs_link(prefect_api, tmp_path, capsys, argv, flow):
    assert main([*argv, "--out", str(tmp_path / "out")]) == 0
    line = _last_line(capsys)
    assert line.startswith(f"Prefect UI of this run: {_test_server_ui()}/runs/flow-run/"), line
    assert _flow_name(LINK.search(line).group(1)) == flow  # the command's own (top-level) flow run


def test_after_a_temporary_server_the_line_says_how_to_see_the_run(prefect_api, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(servers, "lasting_server", lambda: None)  # as if no server outlived the command
    for name in servers.DATABASE_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    assert main([*EVALUATE, "--out", str(tmp_path / "out")]) == 0
    line = _last_line(capsys)
    flow_run = LINK.search(line).group(1)
    assert line == ("this run stays in Prefect's database: run `codesign ui` and open "
                    f"http://127.0.0.1:4200/runs/flow-run/{flow_run}")
    assert _flow_name(flow_run) == "evaluate"


def test_the_ui_command_names_the_database_it_must_open(monkeypatch):
    home = "/data/prefect home"
    monkeypatch.setenv("PREFECT_HOME", home)
    for name in servers.DATABASE_VARIABLES[1:]:
        monkeypatch.delenv(name, raising=False)
    assert servers.ui_command() == f"PREFECT_HOME={shlex.quote(home)} codesign ui"
    line = servers.run_link_line(servers.PrefectServer(None), "abc")
    assert f"`PREFECT_HOME={shlex.quote(home)} codesign ui`" in line and line.endswith("4200/runs/flow-run/abc")


def test_a_running_codesign_ui_is_found_and_reported_to(prefect_api, tmp_path, capsys, monkeypatch):
    from urllib.parse import urlsplit

    monkeypatch.setattr(servers, "_configured_ui_url", lambda: None)  # no PREFECT_API_URL: look for a ui
    monkeypatch.setattr(servers, "ui_file", lambda: tmp_path / "home" / servers.UI_FILE_NAME)
    address = urlsplit(_test_server_ui())  # the test server stands in for the ui (it answers /api/health)
    with servers.announced_ui(address.hostname, address.port) as url:
        assert json.loads((tmp_path / "home" / servers.UI_FILE_NAME).read_text())["url"] == url
        assert servers.running_ui() == url
        assert main([*EVALUATE, "--out", str(tmp_path / "out")]) == 0
    line = _last_line(capsys)
    assert line.startswith(f"Prefect UI of this run: {url}/runs/flow-run/"), line
    assert _flow_name(LINK.search(line).group(1)) == "evaluate"
    assert not (tmp_path / "home" / servers.UI_FILE_NAME).exists()  # the ui's announcement ends with it


def test_a_stale_or_foreign_ui_file_is_ignored(tmp_path, monkeypatch):
    import socket

    path = tmp_path / servers.UI_FILE_NAME
    monkeypatch.setattr(servers, "ui_file", lambda: path)
    assert servers.running_ui() is None  # no file
    with socket.socket() as probe:  # a port nothing listens on: a ui that was killed
        probe.bind(("127.0.0.1", 0))
        closed = probe.getsockname()[1]
    for text in (json.dumps({"url": f"http://127.0.0.1:{closed}", "pid": 1}), "{not json", "[1, 2]", ""):
        path.write_text(text)
        assert servers.running_ui() is None, text


def test_a_ui_removes_only_its_own_announcement(tmp_path, monkeypatch):
    path = tmp_path / servers.UI_FILE_NAME
    monkeypatch.setattr(servers, "ui_file", lambda: path)
    with servers.announced_ui("0.0.0.0", 4300) as url:
        assert url == "http://127.0.0.1:4300"  # a wildcard bind is reached on the loopback
        path.write_text(json.dumps({"url": "http://127.0.0.1:4301", "pid": 0}))  # a second ui started since
    assert json.loads(path.read_text())["url"] == "http://127.0.0.1:4301"


def test_codesign_ui_announces_itself_while_its_server_runs(tmp_path, monkeypatch, capsys):
    from codesign_cli import runner as command_runner

    path = tmp_path / servers.UI_FILE_NAME
    monkeypatch.setattr(servers, "ui_file", lambda: path)
    monkeypatch.setattr("orchestration.services.check_port_free", lambda host, port: None)
    seen = {}

    def server(command, env, **options):  # stands in for `prefect server start`
        seen["announced"] = json.loads(path.read_text())["url"]
        seen["command"] = command
        return 0

    monkeypatch.setattr("subprocess.call", server)
    assert command_runner.run_prefect_server("127.0.0.1", 4321) == 0
    assert seen["announced"] == "http://127.0.0.1:4321" and seen["command"][-2:] == ["--port", "4321"]
    assert not path.exists()
    assert "PREFECT_API_URL=http://127.0.0.1:4321/api" in capsys.readouterr().out


def test_a_failed_run_also_says_where_to_look_at_it(prefect_api, tmp_path, capsys, monkeypatch):
    import tasks.evaluate

    def broken(*args, **kwargs):
        raise RuntimeError("an episode failed")

    monkeypatch.setattr(tasks.evaluate, "evaluate_chunk", broken)
    # a seed of its own: no cached chunk of another test's evaluation stands in for the broken one
    assert main([*EVALUATE, "--seed", "91", "--out", str(tmp_path / "out")]) != 0
    err = capsys.readouterr().err
    link = next(line for line in err.splitlines() if LINK.search(line))
    assert link.startswith(f"Prefect UI of this run: {_test_server_ui()}/runs/flow-run/"), err
    assert _flow_name(LINK.search(link).group(1)) == "evaluate"
