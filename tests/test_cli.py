"""The ``codesign`` CLI: help everywhere; the console script itself maps bad input to exit code 2
(the full bad-input matrix is tests/test_bad_input.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from codesign_cli.app import main


@pytest.mark.parametrize("command", [[], ["run"], ["progress"], ["report"], ["evaluate"], ["train"], ["pareto"],
                                     ["render"], ["ui"], ["serve"], ["config"], ["lab"], ["lab", "ablate"],
                                     ["lab", "nested"], ["lab", "compare"]])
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


@pytest.mark.parametrize("error", [RuntimeError, ValueError, KeyError])
def test_an_unexpected_failure_exits_1_with_one_line_and_its_traceback_in_a_log(error, monkeypatch, capsys):
    """A bug inside a command is not the user's bad input, whatever its class (only ``InputError`` is): exit 1,
    one ``error:`` line naming the log that holds the traceback."""
    def broken(*args, **kwargs):
        raise error("an internal bug.")

    monkeypatch.setattr("codesign_cli.watch.resolve_config", broken)
    assert main(["config", "--preset", "smoke"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: unexpected failure: {error.__name__}: ") and "\n" not in err, err
    log = Path(err.split("the traceback: ", 1)[1].split(";", 1)[0])
    assert "Traceback" in log.read_text() and "an internal bug" in log.read_text()
    log.unlink()


def _commands(group, prefix=()):
    """(command path, click command) of every leaf command under ``group``."""
    for name, command in group.commands.items():
        if hasattr(command, "commands"):
            yield from _commands(command, (*prefix, name))
        else:
            yield (*prefix, name), command


def test_one_grammar_across_the_commands():
    """A folder a command reads is positional; one name per kind of option (--scales, --workers, --seed with the
    configuration's default, --force with one meaning); the research tools under `codesign lab`."""
    import typer

    from codesign_cli.app import app

    commands = dict(_commands(typer.main.get_command(app)))
    assert {path[0] for path in commands if len(path) == 1} == {
        "run", "progress", "report", "evaluate", "train", "pareto", "render", "ui", "serve", "config"}
    assert {path for path in commands if len(path) == 2} == {("lab", "ablate"), ("lab", "nested"), ("lab", "compare")}
    forces = set()
    for path, command in commands.items():
        names = {name for param in command.params for name in param.opts}
        assert not names & {"--run", "--scale", "--rollout-workers"}, path
        for param in command.params:
            if "--seed" in param.opts:
                assert param.default is None, path
            if "--force" in param.opts:
                forces.add(param.help)
        if path in {("report",), ("progress",), ("lab", "ablate"), ("lab", "nested")}:
            assert command.params[0].param_type_name == "argument", path
    assert len(forces) == 1, forces
