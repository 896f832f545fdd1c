"""Services a command talks to, checked before it writes anything: a one-line error instead of a
Prefect traceback or minutes of Ray retries.

* ``PREFECT_API_URL``, when set, must answer ``GET /health``.
* A Ray address (``--ray-address``, ``execution.ray_address``, or ``RAY_ADDRESS`` when a stage may run on
  Ray: ``ray``, or an evaluation's ``auto``, which joins the cluster of ``RAY_ADDRESS``) must accept a TCP
  connection.
* ``codesign ui --port`` must be free on its host.
"""

from __future__ import annotations

import os
import socket

#: seconds each probe waits for an answer
PROBE_TIMEOUT_S = 5.0


class ServiceError(ValueError):
    """A service the command needs does not answer (one-line message)."""


def check_prefect_api(url: str) -> None:
    """Refuse a configured Prefect API that does not answer its health check."""
    import httpx

    try:
        response = httpx.get(url.rstrip("/") + "/health", timeout=PROBE_TIMEOUT_S)
    except (httpx.HTTPError, ValueError) as exc:
        raise ServiceError(f"PREFECT_API_URL={url} does not answer ({type(exc).__name__}); start the server "
                           "(`codesign ui`) or unset PREFECT_API_URL to use a temporary one") from None
    if response.status_code != 200:
        raise ServiceError(f"PREFECT_API_URL={url} is not a Prefect API (GET /health: HTTP {response.status_code})")


def _host_port(address: str) -> tuple[str, int] | None:
    """(host, port) of a Ray address ``host:port`` or ``ray://host:port``; None for ``auto``/``local``."""
    bare = address.removeprefix("ray://")
    if bare in ("auto", "local"):
        return None
    host, sep, port = bare.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ServiceError(f"Ray address '{address}' is not HOST:PORT or ray://HOST:PORT")
    return host.strip("[]"), int(port)


def check_ray_address(address: str) -> None:
    """Refuse a Ray address where nothing accepts a connection (Ray itself would retry for minutes)."""
    target = _host_port(address)
    if target is None:
        return
    try:
        socket.create_connection(target, timeout=PROBE_TIMEOUT_S).close()
    except OSError as exc:
        raise ServiceError(f"no Ray cluster answers at {address} ({exc.strerror or type(exc).__name__}); "
                           "start it or leave out the address to use a local one") from None


def check_services(config, ray_address: str | None = None) -> None:
    """Check every service a command with ``config`` (a RunConfig) and ``ray_address`` would contact."""
    from prefect.settings import PREFECT_API_URL

    if url := os.environ.get("PREFECT_API_URL") or PREFECT_API_URL.value():  # the environment, or a profile
        check_prefect_api(url)
    executors = {config.execution.executor, config.evaluation.executor, config.training.executor}
    uses_ray = bool(executors & {"ray", "auto"})  # auto goes to the cluster of RAY_ADDRESS when it is set
    for address in (ray_address, config.execution.ray_address, os.environ.get("RAY_ADDRESS") if uses_ray else None):
        if address:
            check_ray_address(address)


def check_port_free(host: str, port: int) -> None:
    """Refuse a port something already listens on (a second ``codesign ui`` would print a URL and exit 0)."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise ServiceError(f"--host {host} does not resolve ({exc.strerror})") from None
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(address)
        except OSError as exc:
            raise ServiceError(f"port {port} on {host} is in use ({exc.strerror}); pick another with --port") from None
