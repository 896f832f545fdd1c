"""OR-Tools routing reference planner for MRTA-Flood (DESIGN section 8), replayed in the environment.

The plan is a vehicle-routing problem with optional tasks, deadlines and multiple trips:

* tasks are optional (a disjunction with a drop penalty far above any route length), so the search
  maximizes the number of tasks served first and shortens the routes second;
* deadlines are time windows ``[0, tau_i]`` on a time dimension (travel time = distance / speed);
* multiple trips go through *depot reload nodes*: copies of the depot, each usable once by any vehicle,
  that reset the load dimension (capacity) and the range dimension (distance flown since the last
  charge) with the slack trick of OR-Tools' CVRP-with-reload example; a task's range cumul is floored at
  its distance from the depot, so the first leg of every trip is counted (no side constraints, which
  would stall the local search);
* charging: the environment's charge time depends on the energy used, ``50 min x used / R``. Modelling it
  exactly through the time dimension's slack stalls the local search, so each reload copy carries a
  *trip-length budget* B (a few levels, default R/3, 2R/3, R): the trip that ends at that copy may fly at
  most B km (counting the first leg out of the depot), and the copy adds the fixed charge time
  ``50 min x B / R``, an upper bound of the real one.

Approximations (each errs on the safe side, so the plan stays feasible in the environment): charge time
is the budget's, not the energy used; distances and times are rounded up to whole metres and seconds. The
plan is then *replayed* through the environment (:class:`PlanPolicy`), which scores it by exactly the
same rules as every other policy; a UAV that finished its plan while tasks are still allowed to it has to
take one (the environment has no "stay" action): it takes the nearest, and the replay counts such
decisions as plan deviations.

Determinism: the search stops after ``solution_limit`` solutions (single-threaded, so the same instance
gives the same plan on any machine and under any load). ``time_limit_s`` is only a safety cap; a search it
stops depends on the machine's speed, and :class:`Plan` says so (``time_capped``, a column of the
evaluation table).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from codesign_core.env.core import BatchedMRTAFlood, EnvSpec
from codesign_core.env.instance import Instance

METRES_PER_KM = 1000.0
SECONDS_PER_HOUR = 3600.0


@dataclass(frozen=True)
class PlannerConfig:
    """Search budget and reload-node model of the OR-Tools planner."""

    solution_limit: int = 100  # the search budget: deterministic
    time_limit_s: float = 30.0  # safety cap (a capped search is machine-dependent)
    budget_fractions: tuple[float, ...] = (1 / 3, 2 / 3, 1.0)  # trip-length budgets, as fractions of R
    extra_reloads: int = 2  # reload copies per budget beyond the trips the fleet can need
    first_solution: str = "PARALLEL_CHEAPEST_INSERTION"

    def __post_init__(self) -> None:
        if not self.time_limit_s > 0:
            raise ValueError("time_limit_s must be > 0")
        if self.solution_limit < 1:
            raise ValueError("solution_limit must be >= 1")
        if not self.budget_fractions or not all(0 < f <= 1 for f in self.budget_fractions):
            raise ValueError("budget_fractions must lie in (0, 1]")


@dataclass(frozen=True)
class Plan:
    """The planner's answer for one instance."""

    routes: list[list[int]]  # per UAV, the environment actions in order (task j -> j + 1, reload -> 0)
    solutions: int  # solutions the search went through
    time_capped: bool  # stopped by the time cap before the solution limit (machine-dependent)

    @property
    def planned_tasks(self) -> int:
        return sum(1 for route in self.routes for action in route if action > 0)


def plan_instance(instance: Instance, spec: EnvSpec, talents, config: PlannerConfig = PlannerConfig()) -> Plan:
    """Plan one instance with OR-Tools; see :class:`Plan`."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    range_km, speed_kmh, capacity = float(talents[0]), float(talents[1]), int(talents[2])
    n_tasks, n_uavs = spec.n_tasks, spec.n_uavs
    trips = math.ceil(n_tasks / capacity) + n_uavs + config.extra_reloads
    budgets = [f * range_km for f in config.budget_fractions]
    reload_budget_km = [b for b in budgets for _ in range(trips)]
    n_nodes = 1 + n_tasks + len(reload_budget_km)
    first_reload = 1 + n_tasks

    xy = np.vstack([instance.depot_xy_km[None, :], instance.task_xy_km,
                    np.repeat(instance.depot_xy_km[None, :], len(reload_budget_km), axis=0)])
    dist_m = np.ceil(np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2) * METRES_PER_KM).astype(np.int64)
    travel_s = np.ceil(dist_m / METRES_PER_KM / speed_kmh * SECONDS_PER_HOUR).astype(np.int64)
    charge_s = np.zeros(n_nodes, dtype=np.int64)
    charge_s[first_reload:] = np.ceil(
        spec.charge_time_h * np.asarray(reload_budget_km) / range_km * SECONDS_PER_HOUR
    ).astype(np.int64)
    range_m = int(math.floor(range_km * METRES_PER_KM))
    is_reload = np.zeros(n_nodes, dtype=bool)
    is_reload[first_reload:] = True

    manager = pywrapcp.RoutingIndexManager(n_nodes, n_uavs, 0)
    routing = pywrapcp.RoutingModel(manager)
    node = manager.IndexToNode

    # transits as node-indexed matrices: no Python callback inside the search
    distance_cb = routing.RegisterTransitMatrix(dist_m.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(distance_cb)

    # time: travel + charge at reload nodes; deadlines as windows
    time_cb = routing.RegisterTransitMatrix((travel_s + charge_s[:, None]).tolist())
    horizon_s = int(math.ceil(10 * spec.horizon_h * SECONDS_PER_HOUR))
    routing.AddDimension(time_cb, horizon_s, horizon_s, True, "time")
    time_dim = routing.GetDimensionOrDie("time")
    for task in range(n_tasks):
        index = manager.NodeToIndex(1 + task)
        time_dim.CumulVar(index).SetRange(0, int(math.floor(instance.deadline_h[task] * SECONDS_PER_HOUR)))

    # load: +1 per task, a reload drops it back to 0 through its slack
    demand = np.ones(n_nodes, dtype=np.int64)
    demand[0] = 0
    demand[first_reload:] = -capacity
    load_cb = routing.RegisterUnaryTransitVector(demand.tolist())
    routing.AddDimensionWithVehicleCapacity(load_cb, capacity, [capacity] * n_uavs, True, "load")
    load_dim = routing.GetDimensionOrDie("load")

    # range flown since the last charge; at a reload: <= budget, then reset to 0 through the slack
    reset_m = range_m
    range_cb = routing.RegisterTransitMatrix((dist_m - np.where(is_reload, reset_m, 0)[:, None]).tolist())
    routing.AddDimension(range_cb, reset_m, range_m, True, "range")
    range_dim = routing.GetDimensionOrDie("range")
    for n in range(1, n_nodes):
        index = manager.NodeToIndex(n)
        if is_reload[n]:
            budget_m = int(math.floor(reload_budget_km[n - first_reload] * METRES_PER_KM))
            range_dim.CumulVar(index).SetRange(0, budget_m)
            routing.AddDisjunction([index], 0)
        else:
            load_dim.SlackVar(index).SetValue(0)
            range_dim.SlackVar(index).SetValue(0)
            # Any trip reaching task n has flown at least the leg out of the depot. This floor is what
            # makes the reset exact: right after a reload the search would otherwise let the free slack
            # swallow the first leg (cumul floored at 0 instead of d(depot, n)).
            range_dim.CumulVar(index).SetMin(int(dist_m[0, n]))
    drop_penalty = int(10 * dist_m.max() * n_nodes + 1)
    for task in range(n_tasks):
        routing.AddDisjunction([manager.NodeToIndex(1 + task)], drop_penalty)

    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = getattr(routing_enums_pb2.FirstSolutionStrategy, config.first_solution)
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.solution_limit = config.solution_limit
    params.time_limit.FromMilliseconds(int(config.time_limit_s * 1000))
    start = time.perf_counter()
    solution = routing.SolveWithParameters(params)
    solutions = int(routing.solver().Solutions())
    # the status says SUCCESS whichever limit stopped the search; guided local search never ends by itself
    time_capped = solutions < config.solution_limit and time.perf_counter() - start >= 0.95 * config.time_limit_s
    routes: list[list[int]] = [[] for _ in range(n_uavs)]
    if solution is None:
        return Plan(routes, solutions, time_capped)
    for vehicle in range(n_uavs):
        index = solution.Value(routing.NextVar(routing.Start(vehicle)))
        while not routing.IsEnd(index):
            n = node(index)
            routes[vehicle].append(0 if is_reload[n] else n)
            index = solution.Value(routing.NextVar(index))
    return Plan(routes, solutions, time_capped)


class PlanPolicy:
    """Replays per-episode, per-UAV action lists in the batched core (see the module docstring)."""

    def __init__(self, plans: list[list[list[int]]]):
        self.plans = [[list(route) for route in plan] for plan in plans]
        self.cursor = [[0] * len(plan) for plan in plans]
        self.deviations = np.zeros(len(plans), dtype=np.int64)

    def __call__(self, env: BatchedMRTAFlood) -> np.ndarray:
        actions = np.zeros(env.batch_size, dtype=np.int64)
        for b in np.flatnonzero(~env.done):  # plan bookkeeping is per UAV; the env itself stays batched
            r = int(env.decider[b])
            route, mask = self.plans[b][r], env.mask[b]
            while self.cursor[b][r] < len(route):
                action = route[self.cursor[b][r]]
                self.cursor[b][r] += 1
                if mask[action]:
                    actions[b] = action
                    break
                if action != 0:  # a planned task the environment does not allow (a reload at the depot is no-op)
                    self.deviations[b] += 1
            else:
                if mask[0]:
                    actions[b] = 0  # plan finished: go home
                else:
                    here = env.uav_xy_km[b, r]
                    d = np.linalg.norm(env.instances.task_xy_km[b] - here, axis=1)
                    actions[b] = int(np.argmin(np.where(mask[1:], d, np.inf))) + 1
                    self.deviations[b] += 1
        return actions
