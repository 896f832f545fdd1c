"""Safe by default: no code runs from a file a user hands over, servers listen on loopback only."""

from __future__ import annotations

import ast
import os
from pathlib import Path

from codesign_cli.app import main

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("codesign_core", "tasks", "flows", "benchmarks")
MARKER = Path("/tmp/codesign-safety-exploit-marker")


def _calls(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            yield node, ast.unparse(node.func)


def test_no_code_loads_a_pickle_or_an_unsafe_yaml_or_an_unrestricted_checkpoint():
    findings = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            tree = ast.parse(path.read_text(), filename=str(path))
            for node in ast.walk(tree):
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    names = [alias.name for alias in node.names] + [getattr(node, "module", None) or ""]
                    if any(name.split(".")[0] in ("pickle", "cloudpickle", "dill", "marshal", "shelve")
                           for name in names):
                        findings.append(f"{path}:{node.lineno} imports a pickle-like module")
            for call, name in _calls(tree):
                where = f"{path.relative_to(ROOT)}:{call.lineno} {name}"
                keywords = {k.arg: ast.unparse(k.value) for k in call.keywords}
                if name in ("eval", "exec") or name.endswith((".loads_pickle", "pickle.load", "pickle.loads")):
                    findings.append(where)
                if name in ("yaml.load", "yaml.load_all", "yaml.unsafe_load", "yaml.full_load"):
                    findings.append(where)
                if name == "torch.load" and keywords.get("weights_only") != "True":
                    findings.append(f"{where} without weights_only=True")
                if name.endswith("read_pickle"):
                    findings.append(where)
    assert not findings, "unsafe loading:\n" + "\n".join(findings)


class _Exploit:
    def __reduce__(self):
        return (os.system, (f"touch {MARKER}",))


def _pickle_record(storage_key: str) -> bytes:
    """A Prefect result record that names the pickle serializer (what Prefect writes by default)."""
    from prefect._internal.result_records import ResultRecord, ResultRecordMetadata
    from prefect.serializers import PickleSerializer

    metadata = ResultRecordMetadata(serializer=PickleSerializer(), storage_key=storage_key)
    return ResultRecord(metadata=metadata, result=_Exploit()).serialize()


def test_planted_pickle_records_are_never_decoded_from_any_store(prefect_api, tmp_path, capsys):
    """Pickle records planted in a command's own result store and in Prefect's shared one
    (PREFECT_HOME/storage), under the very cache keys the command looks up: nothing runs."""
    from prefect.settings import PREFECT_LOCAL_STORAGE_PATH

    MARKER.unlink(missing_ok=True)
    out = tmp_path / "pareto"
    argv = ["pareto", "--preset", "smoke", "--out", str(out), "--seed", "21"]
    assert main(argv) == 0
    front = (out / "pareto.parquet").read_bytes()
    results = out / ".task-results"
    records = sorted(p for p in results.iterdir() if p.is_file())
    assert records and all(b'"codesign-tables"' in p.read_bytes() for p in records), "results must be JSON/Parquet"
    shared = Path(PREFECT_LOCAL_STORAGE_PATH.value())
    shared.mkdir(parents=True, exist_ok=True)
    for record in records:  # every cached result, in both stores, now runs code when decoded
        record.write_bytes(_pickle_record(str(record)))
        (shared / record.name).write_bytes(_pickle_record(str(shared / record.name)))
    capsys.readouterr()
    assert main(argv) == 0  # the same folder: its own store is screened
    assert "were not written by codesign" in capsys.readouterr().err
    assert main([*argv[:3], "--out", str(tmp_path / "again"), "--seed", "21"]) == 0  # a new folder, same keys
    assert not MARKER.exists(), "a planted pickle was decoded"
    assert (out / "pareto.parquet").read_bytes() == front == (tmp_path / "again" / "pareto.parquet").read_bytes()
    assert len(list((out / ".task-results-refused").iterdir())) == len(records)


def test_servers_bind_loopback_by_default():
    from prefect.settings import get_current_settings

    from orchestration.ray_cluster import ray_init_arguments

    assert get_current_settings().server.api.host == "127.0.0.1"  # Prefect's temporary server
    assert ray_init_arguments(2, None)[1]["include_dashboard"] is False
    import typer

    from codesign_cli.app import app

    ui = typer.main.get_command(app).commands["ui"]
    assert next(p for p in ui.params if p.name == "host").default == "127.0.0.1"  # `codesign ui`
