"""Where work runs. One place decides how Ray starts: a local cluster sized to the cores, or the cluster an address
names; an evaluation on `auto` runs in process when small, on Ray when large or when a cluster is given."""

from __future__ import annotations

import pytest

from orchestration.ray_cluster import WORKER_ENV, ray_init_arguments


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


# --- evaluation.executor auto: in process for a small evaluation, Ray for a large one or a given cluster -----
def _evaluation(preset: str = "quick", **changes):
    from codesign_core.config import resolve_config

    cfg = resolve_config(preset, overrides={"evaluation": changes})
    return cfg.evaluation, cfg.execution


def test_every_preset_evaluates_on_auto_by_default():
    for preset in ("smoke", "quick", "paper"):
        assert _evaluation(preset)[0].executor == "auto"


def test_auto_keeps_a_small_evaluation_in_process(monkeypatch):
    from orchestration.executors import AUTO_RAY_MIN_WORK_S, estimated_evaluation_work_s, evaluation_executor

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    issue = _evaluation(scales=["50x5"], episodes=20)  # the issue's `evaluate --policy nearest` (well under 1 s)
    assert estimated_evaluation_work_s(issue[0], ["nearest"]) < 1.0
    assert evaluation_executor(*issue, ["nearest"]) == "threads"
    heuristics = _evaluation()  # quick's 3 scales x 100 episodes of the three heuristics
    assert evaluation_executor(*heuristics, ["nearest", "edf", "feas-rnd"]) == "threads"
    smoke = _evaluation("smoke")  # a smoke reproduction's evaluation of one seed: 3 trained policies and the rest
    policies = ["runs/x/codesign", "runs/x/baseline-a", "runs/x/baseline-b", "nearest", "edf", "feas-rnd", "ortools"]
    assert estimated_evaluation_work_s(smoke[0], policies) < AUTO_RAY_MIN_WORK_S
    assert evaluation_executor(*smoke, policies) == "threads"
    # a best-of-K policy costs K rollouts
    single, best = (estimated_evaluation_work_s(heuristics[0], [policy])
                    for policy in ("runs/x/codesign", "runs/x/codesign@best-of-64"))
    assert best == pytest.approx(64 * single * 20 / 100)  # on OR-Tools' 20 instances of quick's 100


def test_evaluations_run_together_are_judged_on_their_summed_work(monkeypatch):
    from codesign_core.config import resolve_config
    from flows.evaluate import EvaluationJob
    from orchestration.executors import AUTO_RAY_MIN_WORK_S, estimated_evaluation_work_s, evaluation_jobs_executor

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    cfg = resolve_config("quick", overrides={"evaluation": {"scales": ["50x5"], "episodes": 40}})
    job = EvaluationJob(cfg=cfg, policies=["runs/x/codesign"], talents=[9.0, 30.0, 3.0], out_dir="out")
    one = estimated_evaluation_work_s(cfg.evaluation, job.policies)
    assert one < AUTO_RAY_MIN_WORK_S
    assert evaluation_jobs_executor([job]) == "threads"
    many = int(AUTO_RAY_MIN_WORK_S // one) + 1  # each small, together worth a cluster
    assert evaluation_jobs_executor([job] * many) == "ray"


def test_auto_sends_a_large_evaluation_or_one_with_a_cluster_to_ray(monkeypatch):
    from orchestration.executors import evaluation_executor

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert evaluation_executor(*_evaluation(), ["nearest", "ortools"]) == "ray"  # OR-Tools: minutes at quick
    trained = [f"runs/quick/mrta/seed-0/{name}" for name in ("codesign", "baseline-a", "baseline-b")]
    assert evaluation_executor(*_evaluation("paper"), trained) == "ray"
    evaluation, execution = _evaluation(scales=["50x5"], episodes=20)
    assert evaluation_executor(evaluation, execution.model_copy(update={"ray_address": "head:6379"}),
                               ["nearest"]) == "ray"
    monkeypatch.setenv("RAY_ADDRESS", "ray://head:10001")
    assert evaluation_executor(evaluation, execution, ["nearest"]) == "ray"


def test_an_explicit_executor_is_kept(monkeypatch):
    from orchestration.executors import evaluation_executor

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    for executor in ("threads", "processes", "ray"):
        small = _evaluation(scales=["50x5"], episodes=20, executor=executor)
        assert evaluation_executor(*small, ["nearest"]) == executor
    assert evaluation_executor(*_evaluation(executor="threads"), ["ortools"]) == "threads"


@pytest.mark.parametrize(("options", "expected"), [
    ([], "threads"), (["--executor", "auto"], "threads"), (["--executor", "ray"], "ray"),
    (["--executor", "processes"], "processes"), (["--ray-address", "127.0.0.1:6379"], "ray"),
    (["--executor", "auto", "--ray-address", "127.0.0.1:6379"], "ray"),
])
def test_the_evaluate_command_runs_where_its_options_say(options, expected, tmp_path, monkeypatch):
    """The small evaluation of the issue: in process by default; an explicit --executor ray still uses Ray."""
    from codesign_cli import runner as command_runner
    from codesign_cli.app import main

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    seen = {}
    monkeypatch.setattr(command_runner, "run_in_folder", lambda cfg, out, command, run, **kw: seen.update(kw))
    argv = ["evaluate", "--policy", "nearest", "--talents", "fixed:10,23,4", "--scales", "50x5", "--episodes", "20",
            "--out", str(tmp_path / "out"), *options]
    assert main(argv) == 0
    assert seen["executor"] == expected


def test_the_evaluation_flow_gets_the_task_runner_of_its_executor(monkeypatch):
    from prefect.task_runners import ThreadPoolTaskRunner
    from prefect_ray.task_runners import RayTaskRunner

    from codesign_core.config import resolve_config
    from flows.evaluate import evaluate_policies
    from orchestration.executors import on_evaluation_executor

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    small = resolve_config("quick", overrides={"evaluation": {"scales": ["50x5"], "episodes": 20}})
    assert isinstance(on_evaluation_executor(evaluate_policies, small, ["nearest"]).task_runner, ThreadPoolTaskRunner)
    large = resolve_config("quick")
    assert isinstance(on_evaluation_executor(evaluate_policies, large, ["ortools"]).task_runner, RayTaskRunner)
