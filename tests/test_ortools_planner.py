"""The OR-Tools reference planner: deterministic plans, feasible in the replay, never below nearest-feasible."""

from __future__ import annotations

import numpy as np
import pytest

from codesign_core.env.core import SUCCESS, BatchedMRTAFlood, EnvSpec
from codesign_core.env.instance import InstanceSpec
from codesign_core.evaluation.harness import evaluate_chunk
from codesign_core.evaluation.ortools_planner import (
    PlannerConfig,
    PlanPolicy,
    nearest_feasible_routes,
    plan_instance,
    replay_successes,
)
from codesign_core.vocabulary import Scale

TALENTS = np.array([10.0, 23.0, 4.0])  # the talents
SEEDS = np.array([101, 102, 103, 104, 105, 106], dtype=np.int64)  # fixed instances


def _instances(n_tasks: int, n_uavs: int, seeds: np.ndarray, talents: np.ndarray = TALENTS):
    spec = EnvSpec(InstanceSpec(n_tasks, n_uavs))
    core = BatchedMRTAFlood(spec, len(seeds))
    core.reset(seeds, talents)
    return spec, core


def test_same_instance_gives_the_same_plan_twice():
    spec, core = _instances(30, 3, SEEDS[:2])
    config = PlannerConfig(solution_limit=60)
    for b in range(2):
        first, second = (plan_instance(core.instances[b], spec, TALENTS, config) for _ in range(2))
        assert first.routes == second.routes
        assert (first.solutions, first.bound_reached, first.source) == (second.solutions, second.bound_reached,
                                                                         second.source)
        assert not first.time_capped and first.search_s >= 0.0


def test_every_planned_task_succeeds_in_the_replay():
    spec, core = _instances(30, 3, SEEDS[:4])
    plans = [plan_instance(core.instances[b], spec, TALENTS, PlannerConfig(solution_limit=60)) for b in range(4)]
    act = PlanPolicy([plan.routes for plan in plans])
    while not core.done.all():
        core.step(act(core))
    for b, plan in enumerate(plans):
        planned = [action - 1 for route in plan.routes for action in route if action > 0]
        assert len(planned) == len(set(planned)) == plan.planned_tasks > 0
        assert (core.task_outcome[b, planned] == SUCCESS).all(), f"a planned task failed in episode {b}"
        assert plan.seed_dropped == 0 and plan.source == "ortools"
    assert (core.n_success <= core.reachability_bound()).all()


def test_nearest_routes_replayed_are_nearest_feasible():
    spec, core = _instances(30, 3, SEEDS[:3])
    nearest = evaluate_chunk("nearest", Scale(30, 3), TALENTS, SEEDS[:3])["n_success"].tolist()
    for b in range(3):
        routes, successes = nearest_feasible_routes(core.instances[b], spec, TALENTS)
        assert successes == nearest[b]
        assert replay_successes(core.instances[b], spec, TALENTS, routes) == nearest[b]


@pytest.mark.parametrize("talents", [TALENTS, np.array([9.45, 32.9, 3.0])])
def test_ortools_is_never_below_nearest_feasible(talents):
    seeds = SEEDS[:5]
    nearest = evaluate_chunk("nearest", Scale(30, 3), talents, seeds)
    ortools = evaluate_chunk("ortools", Scale(30, 3), talents, seeds, planner=PlannerConfig(solution_limit=100))
    assert (ortools["n_success"].to_numpy() >= nearest["n_success"].to_numpy()).all()
    assert ortools["n_success"].sum() > nearest["n_success"].sum()  # a ceiling, not a tie
    assert (ortools["n_success"] >= ortools["planned_tasks"]).all()
    assert not ortools["planner_time_capped"].any()


def test_search_stops_at_the_reachability_bound_and_flags_the_time_cap():
    spec, core = _instances(30, 3, SEEDS)
    bound = core.reachability_bound()
    plans = [plan_instance(core.instances[b], spec, TALENTS, PlannerConfig(solution_limit=100))
             for b in range(len(SEEDS))]
    assert any(plan.bound_reached for plan in plans), "no search stopped at the bound (its callback failed?)"
    for b, plan in enumerate(plans):
        if plan.bound_reached:  # stopped early: nothing is left to gain, whatever the budget
            assert plan.planned_tasks == bound[b] and plan.solutions < 100 and not plan.time_capped
    open_ = [b for b, plan in enumerate(plans) if not plan.bound_reached]
    assert open_, "every fixed instance reached its bound: pick harder instances for the time-cap check"
    capped = plan_instance(core.instances[open_[0]], spec, TALENTS,
                           PlannerConfig(solution_limit=10**6, time_limit_s=0.3))
    assert capped.time_capped and not capped.bound_reached  # stopped by the cap: flagged as machine-dependent


def test_planner_config_validation():
    for bad in [{"solution_limit": 0}, {"time_limit_s": 0}, {"budget_levels": 0}, {"min_budget_fraction": 0},
                {"min_budget_fraction": 1.5}, {"reload_cost_m": -1},
                {"seed_with_nearest": False, "copies_per_level": 0}]:
        with pytest.raises(ValueError):
            PlannerConfig(**bad)
    fractions = PlannerConfig().budget_fractions
    assert len(fractions) == 8 and fractions[0] == pytest.approx(0.3) and fractions[-1] == 1.0


def test_tasks_farther_than_the_range_are_left_out_not_a_solver_failure():
    """A short range puts some tasks beyond reach of any trip; the model drops them and still plans the rest."""
    short = np.array([5.0, 30.0, 3.0])
    spec, core = _instances(20, 2, SEEDS[:3], short)
    for b in range(3):
        instance = core.instances[b]
        far = np.linalg.norm(instance.task_xy_km - instance.depot_xy_km, axis=1) > short[0]
        plan = plan_instance(instance, spec, short, PlannerConfig(solution_limit=30))
        planned = {action - 1 for route in plan.routes for action in route if action > 0}
        assert not planned & set(np.flatnonzero(far))
        assert replay_successes(instance, spec, short, plan.routes) >= plan.seed_tasks
    assert any((np.linalg.norm(core.instances[b].task_xy_km - core.instances[b].depot_xy_km, axis=1)
                > short[0]).any() for b in range(3))  # the case this test is about occurs


def test_plans_free_their_routing_models():
    """A routing model must not outlive its plan (a callback holding the model is a cycle through C++ that
    Python never collects: about 6 MB per 50-task instance, without bound in a long-lived worker)."""
    import psutil

    from codesign_core.env.instance import episode_seeds

    process, seeds = psutil.Process(), episode_seeds(0, 50, 4, "dev")

    def plan_chunk() -> int:
        evaluate_chunk("ortools", Scale(50, 5), np.array([8.9, 32.3, 4.0]), seeds,
                       planner=PlannerConfig(solution_limit=30, time_limit_s=30.0))
        return process.memory_info().rss

    first = plan_chunk()
    last = [plan_chunk() for _ in range(6)][-1]
    assert last - first < 40 * 2**20, f"resident memory grew by {(last - first) / 2**20:.0f} MiB over 6 chunks"


def test_ctrl_c_during_the_search_stops_it_and_is_raised_after_it():
    """OR-Tools swallows the KeyboardInterrupt that Ctrl-C's handler raises in the search's callback; the planner
    records it (codesign_core.interruption), stops the search at its next solution and raises it afterwards."""
    import os
    import signal
    import threading
    import time

    spec, core = _instances(150, 15, SEEDS[:1])
    config = PlannerConfig(solution_limit=100_000, time_limit_s=60.0)
    # Python's own Ctrl-C handler, whatever an earlier test in this process left installed (in one full run the
    # signal raised nothing here and the search ran to its time limit; the cause is not known)
    earlier = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        timer = threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT))
        start = time.perf_counter()
        timer.start()
        with pytest.raises(KeyboardInterrupt):
            plan_instance(core.instances[0], spec, TALENTS, config)
        timer.join()
        assert time.perf_counter() - start < 15.0, "the search ran on after Ctrl-C"
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler it wrapped, back in place
        # and a search after it is not interrupted
        assert plan_instance(core.instances[0], spec, TALENTS, PlannerConfig(solution_limit=5)).solutions >= 1
    finally:
        signal.signal(signal.SIGINT, earlier)
