"""A process pool's forwarding of its workers' logs and events reports to the command's server
(orchestration/interruptible_runners.py), not to a second temporary server of its own."""

from __future__ import annotations

from prefect.settings import PREFECT_API_URL, temporary_settings
from prefect.task_runners import ProcessPoolTaskRunner

from orchestration.interruptible_runners import InterruptibleProcessPoolTaskRunner


def test_the_forwarding_thread_sees_the_server_of_the_flow_run_that_entered_the_pool(monkeypatch):
    seen = []
    monkeypatch.setattr(ProcessPoolTaskRunner, "_forward_subprocess_messages",
                        lambda self: seen.append(PREFECT_API_URL.value()))
    command_server = "http://127.0.0.1:9/api"  # no server answers here: the pool runs no task
    pool = InterruptibleProcessPoolTaskRunner(max_workers=1)
    with temporary_settings({PREFECT_API_URL: command_server}), pool:
        pool._message_forwarding_thread.join(timeout=10)
    assert seen == [command_server]
