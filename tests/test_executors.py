"""One place decides how Ray starts: a local cluster sized to the cores, or the cluster an address names."""

from __future__ import annotations

from tasks.ray_cluster import WORKER_ENV, ray_init_arguments


def test_local_cluster_is_sized_and_quiet(monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.setenv("PREFECT_API_URL", "http://127.0.0.1:4200/api")
    address, kwargs = ray_init_arguments(3)
    assert address is None and kwargs["address"] == "local"  # its own cluster, never another process's
    assert kwargs["num_cpus"] == 3 and kwargs["include_dashboard"] is False
    env = kwargs["runtime_env"]["env_vars"]
    assert env["PREFECT_API_URL"] == "http://127.0.0.1:4200/api" and WORKER_ENV.items() <= env.items()


def test_an_address_joins_that_cluster_as_it_is(monkeypatch):
    monkeypatch.setenv("RAY_ADDRESS", "ray://head:10001")
    address, kwargs = ray_init_arguments(2)
    assert address == "ray://head:10001" and "num_cpus" not in kwargs and "include_dashboard" not in kwargs
    assert ray_init_arguments(2, "10.0.0.5:6379")[0] == "10.0.0.5:6379"  # --ray-address wins
