"""How Ray starts, for the task runners (``orchestration/executors.py``) and the rollout actors
(``orchestration/ray_rollouts.py``) alike."""

from __future__ import annotations

import os

#: environment every worker gets: one BLAS/OpenMP thread (oversubscription on 2 cores is catastrophic)
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def ray_init_arguments(workers: int, ray_address: str | None = None) -> tuple[str | None, dict]:
    """The one place that decides how Ray starts: ``(address, ray.init keyword arguments)``.

    An address (``--ray-address``, else the ``RAY_ADDRESS`` environment variable) joins that cluster as
    it is (``(address, kwargs)``). Without one (``(None, kwargs)``), a local cluster of this command's own
    is started (``kwargs["address"] == "local"``; plain ``ray.init()`` would join a cluster that another
    process on this machine started, and lose it when that process ends), sized to ``workers`` CPUs,
    without the dashboard and with a small object store (results are small tables). Every Ray worker gets
    one BLAS thread and this process's ``PREFECT_*`` settings, so all of them report to the same Prefect API.
    """
    address = ray_address or os.environ.get("RAY_ADDRESS") or None
    env = {**WORKER_ENV, **{k: v for k, v in os.environ.items() if k.startswith("PREFECT_")}}
    kwargs: dict = {"runtime_env": {"env_vars": env}}
    if address is None:  # "local" goes in the keywords, so that Prefect's runner logs "Creating a local Ray instance"
        kwargs |= {"address": "local", "num_cpus": workers, "include_dashboard": False,
                   "object_store_memory": 200 * 1024**2}
    return address, kwargs
