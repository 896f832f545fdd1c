"""Services a command talks to, checked before it writes anything: a one-line error instead of a
Prefect traceback or minutes of Ray retries.

* ``PREFECT_API_URL``, when set, must answer ``GET /health``.
* A Ray address (``--ray-address``, ``execution.ray_address``, or ``RAY_ADDRESS`` when a stage may run on
  Ray: ``ray``, or an evaluation's ``auto``, which joins the cluster of ``RAY_ADDRESS``) must accept a TCP
  connection; a cluster on another machine needs a Prefect API off this machine's loopback (its workers
  report their task runs there, docs/ray.md).
* ``codesign ui --port`` must be free on its host.
"""

from __future__ import annotations

import ipaddress
import os
import socket
from urllib.parse import urlsplit

from codesign_core.errors import InputError

#: seconds each probe waits for an answer
PROBE_TIMEOUT_S = 5.0


class ServiceError(InputError):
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
    executors = {config.execution.executor, config.evaluation.executor, config.training.execution.executor}
    uses_ray = bool(executors & {"ray", "auto"})  # auto goes to the cluster of RAY_ADDRESS when it is set
    for address in (ray_address, config.execution.ray_address, os.environ.get("RAY_ADDRESS") if uses_ray else None):
        if address:
            check_ray_address(address)
            check_workers_reach_the_prefect_api(address)


def check_workers_reach_the_prefect_api(address: str) -> None:
    """Refuse a Ray cluster on another machine when the Prefect API its workers would be given is on this
    machine's loopback: a temporary server (it binds 127.0.0.1), or a ``PREFECT_API_URL`` or ``codesign ui``
    on 127.0.0.1. Its workers would fail to report their first task run."""
    target = _host_port(address)
    if target is None or is_loopback(target[0]):
        return
    from prefect.settings import PREFECT_API_URL

    from orchestration.prefect_api import lasting_server

    server = lasting_server()
    api = None if server is None else (server.exported_api or PREFECT_API_URL.value())
    if api is None or is_loopback(urlsplit(api).hostname or ""):
        where = f"at {api}" if api else "on a temporary server at 127.0.0.1"
        raise ServiceError(f"the Ray cluster at {address} is on another machine, whose workers cannot reach this "
                           f"command's Prefect API {where}: serve one on the cluster's network (`codesign ui "
                           "--host ADDRESS`) and export PREFECT_API_URL=http://ADDRESS:4200/api, or address a "
                           "cluster of this machine alone as 127.0.0.1 (docs/ray.md)")


def is_loopback(host: str) -> bool:
    """Whether ``host`` (a name or an address) resolves to this machine's loopback only; a name that does not
    resolve, or a wildcard address (0.0.0.0, ::), is not."""
    try:
        addresses = {info[4][0] for info in socket.getaddrinfo(host, None)}
    except (socket.gaierror, UnicodeError):
        return False
    return bool(addresses) and all(ipaddress.ip_address(a.split("%")[0]).is_loopback for a in addresses)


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
