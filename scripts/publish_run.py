"""Copy a finished run's report into the repository, stamped with the commit and the machine it ran on.

    python scripts/publish_run.py runs/quick docs/results/quick [--time-log run.time]

Copies ``report.md``, ``report.html``, ``headline.json``, ``run_stages.json``, ``config.yaml``, the figures and
the small result tables (``evaluation.parquet``, ``costs.parquet``, ``morphology.parquet``, ``teams.parquet``,
``generalization.parquet``) and writes ``STAMP.json``: the commit the run's code came from, whether its
checkout was clean, the machine (CPU model, cores, memory), when the run ended, and, given ``--time-log``
(the output of ``/usr/bin/time -v``), its wall time and peak memory. ``make publish`` runs it for the main job.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
from pathlib import Path

COPIED = ("report.md", "report.html", "headline.json", "run_stages.json", "config.yaml", "evaluation.parquet",
          "costs.parquet", "morphology.parquet", "teams.parquet", "generalization.parquet")


def git(*args: str, cwd: Path) -> str:
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, check=True).stdout.strip()


def machine() -> dict:
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor())
    memory_kib = int(re.search(r"MemTotal:\s+(\d+)", Path("/proc/meminfo").read_text())[1])
    return {"cpu": cpu, "cores": os.cpu_count(), "memory_gib": round(memory_kib / 2**20, 1),
            "python": platform.python_version(), "system": platform.platform()}


def timing(log: Path) -> dict:
    """Wall time (s) and peak memory (MiB) from ``/usr/bin/time -v``'s report."""
    text = log.read_text()
    wall = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([\d:.]+)", text)
    peak = re.search(r"Maximum resident set size \(kbytes\): (\d+)", text)
    seconds = 0.0
    if wall:
        for part in wall[1].split(":"):
            seconds = seconds * 60 + float(part)
    return {"wall_s": round(seconds, 1) if wall else None,
            "peak_rss_mib": round(int(peak[1]) / 1024) if peak else None, "measured_with": "/usr/bin/time -v"}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a finished run folder (it holds report.md)")
    parser.add_argument("target", type=Path, help="where the report goes (replaced)")
    parser.add_argument("--time-log", type=Path, help="the output of `/usr/bin/time -v make run`")
    parser.add_argument("--command", default="make run", help="the command that made the run")
    parser.add_argument("--note", default="", help="anything a reader of the stamp must know about the run")
    args = parser.parse_args()
    if not (args.run / "report.md").is_file():
        print(f"error: {args.run} holds no report.md: not a finished run", file=sys.stderr)
        return 2
    stages = json.loads((args.run / "run_stages.json").read_text()) if (args.run / "run_stages.json").is_file() else {}
    code_dir = args.run.resolve()
    while code_dir != code_dir.parent and not (code_dir / ".git").exists():
        code_dir = code_dir.parent  # the checkout the run was made from
    stamp = {"commit": git("rev-parse", "HEAD", cwd=code_dir),
             "clean_checkout": git("status", "--porcelain", "--untracked-files=no", cwd=code_dir) == "",
             "command": args.command, "note": args.note, "run_folder": str(args.run), "machine": machine(),
             "report_written": (args.run / "report.md").stat().st_mtime, "stages": stages}
    if args.time_log is not None:
        stamp["time"] = timing(args.time_log)
    if args.target.exists():
        shutil.rmtree(args.target)
    (args.target / "figures").mkdir(parents=True)
    for name in COPIED:
        if (args.run / name).is_file():
            shutil.copy2(args.run / name, args.target / name)
    for figure in sorted((args.run / "figures").glob("*.png")):
        shutil.copy2(figure, args.target / "figures" / figure.name)
    (args.target / "STAMP.json").write_text(json.dumps(stamp, indent=2) + "\n")
    print(f"published {args.run} into {args.target} (commit {stamp['commit'][:10]})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
