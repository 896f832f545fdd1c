"""A Ray cluster on another machine needs a Prefect API its workers can reach (orchestration/services.py)."""

from __future__ import annotations

import pytest

from orchestration.prefect_api import PrefectServer
from orchestration.services import ServiceError, check_workers_reach_the_prefect_api


@pytest.mark.parametrize("api, refused", [
    (None, True),  # a temporary server: 127.0.0.1
    ("http://127.0.0.1:4200/api", True),
    ("http://localhost:4200/api", True),
    ("http://10.0.0.1:4200/api", False),
])
def test_a_remote_cluster_is_refused_a_prefect_api_on_the_loopback(monkeypatch, api, refused):
    server = None if api is None else PrefectServer(api.removesuffix("/api"), exported_api=api)
    monkeypatch.setattr("orchestration.prefect_api.lasting_server", lambda: server)
    if refused:
        with pytest.raises(ServiceError, match="cannot reach this command's Prefect API"):
            check_workers_reach_the_prefect_api("10.0.0.2:6379")
    else:
        check_workers_reach_the_prefect_api("ray://10.0.0.2:10001")


@pytest.mark.parametrize("address", ["127.0.0.1:6379", "localhost:6379", "auto", "local"])
def test_a_cluster_on_this_machine_may_use_a_temporary_server(monkeypatch, address):
    monkeypatch.setattr("orchestration.prefect_api.lasting_server", lambda: None)
    check_workers_reach_the_prefect_api(address)
