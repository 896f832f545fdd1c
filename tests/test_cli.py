"""The ``codesign`` CLI: help everywhere; the console script itself maps bad input to exit code 2
(the full bad-input matrix is tests/test_bad_input.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from flows.cli import main


@pytest.mark.parametrize("command", [[], ["pareto"], ["run"], ["evaluate"], ["train"], ["report"], ["nested"],
                                     ["ablate"], ["ui"], ["serve"], ["config"]])
def test_every_command_has_help(command, capsys):
    assert main([*command, "--help"]) == 0
    out = capsys.readouterr().out
    assert "Usage: codesign" in out and "--help" in out


def test_console_script_reports_bad_input_without_traceback(tmp_path):
    exe = Path(sys.executable).with_name("codesign")
    result = subprocess.run([str(exe), "pareto", "--out", str(tmp_path / "o"), "--runs", "0"],
                            capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "Traceback" not in result.stderr
    assert "pareto.runs" in result.stderr
    assert not (tmp_path / "o").exists()


def test_config_command_prints_the_resolved_preset(capsys):
    assert main(["config", "--preset", "paper"]) == 0
    out = capsys.readouterr().out
    assert "pop_size: 120" in out and "generations: 40" in out and "runs: 6" in out


def test_an_unexpected_failure_exits_1_with_one_line_and_its_traceback_in_a_log(monkeypatch, capsys):
    """A bug inside a command is not the user's bad input: exit 1, one ``error:`` line naming the log that holds
    the traceback."""
    def broken(*args, **kwargs):
        raise RuntimeError("an internal bug.")

    monkeypatch.setattr("flows.cli_watch.resolve_config", broken)
    assert main(["config", "--preset", "smoke"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: unexpected failure: RuntimeError: an internal bug") and "\n" not in err, err
    log = Path(err.split("the traceback: ", 1)[1].split(";", 1)[0])
    assert "Traceback" in log.read_text() and "an internal bug" in log.read_text()
    log.unlink()
