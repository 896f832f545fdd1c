"""The ``codesign`` CLI: help everywhere, bad input -> one line + exit code 2, nothing left behind."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from flows.cli import main

GOOD_BOUNDS = """
mrta:
  bounds:
    arm_length_m: [{lo}, {hi}]
    arm_width_m: [0.26, 0.5]
    motor_power_w: [100, 300]
    battery_energy_wh: [50, 180]
    propeller_diameter_m: [0.15, 0.3]
    packages: [2, 7]
"""


@pytest.mark.parametrize("command", [[], ["pareto"], ["run"], ["evaluate"], ["config"]])
def test_every_command_has_help(command, capsys):
    assert main([*command, "--help"]) == 0
    out = capsys.readouterr().out
    assert "Usage: codesign" in out and "--help" in out


def _bad_inputs(tmp: Path) -> dict[str, list[str]]:
    inverted = tmp / "inverted.yaml"
    inverted.write_text(GOOD_BOUNDS.format(lo=0.32, hi=0.20))
    broken = tmp / "broken.yaml"
    broken.write_text("pareto: [runs: 3\n")
    unknown_key = tmp / "unknown.yaml"
    unknown_key.write_text("pareto:\n  popsize: 10\n")
    a_file = tmp / "a_file"
    a_file.write_text("x")
    out = str(tmp / "out")
    return {
        "lower bound above upper": ["pareto", "--out", out, "--config", str(inverted)],
        "zero runs": ["pareto", "--out", out, "--runs", "0"],
        "negative population": ["pareto", "--out", out, "--pop-size", "-5"],
        "zero generations": ["pareto", "--out", out, "--generations", "0"],
        "non-number": ["pareto", "--out", out, "--runs", "abc"],
        "unknown case": ["pareto", "--out", out, "--case", "swarm"],
        "unknown preset": ["run", "--out", out, "--preset", "huge"],
        "broken yaml": ["pareto", "--out", out, "--config", str(broken)],
        "unknown config key": ["pareto", "--out", out, "--config", str(unknown_key)],
        "missing config": ["pareto", "--out", out, "--config", str(tmp / "nope.yaml")],
        "out is a file": ["pareto", "--out", str(a_file)],
        "out under a file": ["pareto", "--out", str(a_file / "sub")],
        "out not writable": ["pareto", "--out", "/proc/codesign-test-out"],
        "negative seed": ["pareto", "--out", out, "--seed", "-1"],
        "ray address without ray": ["pareto", "--out", out, "--executor", "threads", "--ray-address", "x:1"],
    }


@pytest.mark.parametrize("case", list(_bad_inputs(Path("/tmp")).keys()))
def test_bad_input_exits_2_with_one_line_and_leaves_nothing(case, tmp_path, capsys):
    argv = _bad_inputs(tmp_path)[case]
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before, "something was left behind"


def test_console_script_reports_bad_input_without_traceback(tmp_path):
    exe = Path(sys.executable).with_name("codesign")
    result = subprocess.run([str(exe), "pareto", "--out", str(tmp_path / "o"), "--runs", "0"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "Traceback" not in result.stderr
    assert "pareto.runs" in result.stderr
    assert not (tmp_path / "o").exists()


def test_config_command_prints_the_resolved_preset(capsys):
    assert main(["config", "--preset", "paper"]) == 0
    out = capsys.readouterr().out
    assert "pop_size: 120" in out and "generations: 40" in out and "runs: 6" in out
