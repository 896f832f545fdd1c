"""OR-Tools routing reference planner for MRTA-Flood (docs/design.md §8), replayed in the environment.

The plan is a vehicle-routing problem with optional tasks, deadlines and multiple trips, solved by local
search started from the nearest-feasible heuristic's own plan:

* tasks are optional (a disjunction with a drop penalty far above any route length), so the search
  maximizes the number of tasks served first and shortens the routes second (each reload adds a small
  fixed cost, so that unneeded reloads leave the routes);
* deadlines are time windows ``[0, tau_i]`` on a time dimension (travel time = distance / speed);
* multiple trips go through *depot reload nodes*: copies of the depot, each usable once by any vehicle,
  that reset the load dimension (capacity) and the range dimension (distance flown since the last
  charge) with the slack trick of OR-Tools' CVRP-with-reload example; a task's range cumul is floored at
  its distance from the depot, so the first leg of every trip is counted (no side constraints, which
  would stall the local search). The trip a vehicle ends on returns to its end depot and is capped at R,
  its return leg included;
* charging: the environment's charge time depends on the energy used, ``50 min x used / R``. Modelling it
  exactly through the time dimension's slack stalls the local search, so each reload copy carries a
  *trip-length budget* B: the trip that ends at that copy may fly at most B km (first leg out of the depot
  and return leg included), and the copy adds the fixed charge time ``50 min x B / R``, an upper bound of
  the real one. The copies come in ``budget_levels`` levels spaced evenly from ``min_budget_fraction x R``
  to R (``copies_per_level`` each), plus one copy per trip of the seed plan whose budget is that trip's
  own length (so the seed's charges are modelled exactly: the budgets adapt to the talents);
* the seed: the nearest-feasible heuristic is played on the instance in the environment, and its
  per-UAV action lists become the initial routes (``ReadAssignmentFromRoutes``); a seed task that the
  model's rounding makes infeasible (an arrival within milliseconds of its deadline) is left out of the
  seed and counted in :attr:`Plan.seed_dropped`. Guided local search then improves the routes; the best
  solution found is never worse than the seed in the model's objective.

Approximations (each errs on the safe side, so the plan stays feasible in the environment): charge time
is the budget's, not the energy used; distances and times are rounded up to whole millimetres and
milliseconds. The plan is then *replayed* through the environment (:class:`PlanPolicy`), which scores it
by exactly the same rules as every other policy; a UAV that finished its plan while tasks are still allowed
to it has to take one (the environment has no "stay" action): it takes the nearest, and the replay counts
such decisions as plan deviations. Every planned task succeeds in the replay, so the replayed plan serves
at least as many tasks as the seed, i.e. as nearest-feasible. As a safeguard (``keep_better_of_seed``),
the planner replays its own plan once and, should it serve fewer tasks than nearest-feasible (only
possible when :attr:`Plan.seed_dropped` > 0 or the search found nothing), returns nearest-feasible's plan instead
(:attr:`Plan.source` = ``"nearest"``): OR-Tools is then the better of the two, never below the heuristic.

Determinism: the search stops after ``solution_limit`` solutions (single-threaded, no time-limited
sub-search), or as soon as it serves every task reachable at all (the model's reachability bound: no plan
can serve more), so the same instance gives the same plan on any machine and under any load.
``time_limit_s`` is only a safety cap; a search it stops depends on the machine's speed, and :class:`Plan`
says so (``time_capped``, a column of the evaluation table). :attr:`Plan.search_s` is the search's wall
time (machine-dependent, for the timing table, not the results).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass

import numpy as np

from codesign_core.env.core import BatchedMRTAFlood, EnvSpec
from codesign_core.env.instance import Instance
from codesign_core.interruption import recording_interrupts, stop_requested

MM_PER_KM = 1e6
MS_PER_HOUR = 3.6e6


@dataclass(frozen=True)
class PlannerConfig:
    """Search budget and reload-node model of the OR-Tools planner."""

    solution_limit: int = 300  # the search budget: deterministic
    time_limit_s: float = 30.0  # safety cap (a capped search is machine-dependent)
    budget_levels: int = 8  # trip-length budget levels of the reload copies, evenly from min_budget_fraction x R to R
    min_budget_fraction: float = 0.3
    copies_per_level: int = 5  # reload copies per budget level (the seed's trips add their own)
    seed_with_nearest: bool = True  # start the search from nearest-feasible's plan
    keep_better_of_seed: bool = True  # return nearest-feasible's plan should the replayed search plan serve fewer
    reload_cost_m: float = 500.0  # objective cost of one reload, in metres (removes unneeded reloads)
    first_solution: str = "PARALLEL_CHEAPEST_INSERTION"  # only without a seed
    metaheuristic: str = "GUIDED_LOCAL_SEARCH"

    def __post_init__(self) -> None:
        if not self.time_limit_s > 0:
            raise ValueError("time_limit_s must be > 0")
        if self.solution_limit < 1:
            raise ValueError("solution_limit must be >= 1")
        if self.budget_levels < 1 or self.copies_per_level < 0:
            raise ValueError("budget_levels must be >= 1 and copies_per_level >= 0")
        if not 0 < self.min_budget_fraction <= 1:
            raise ValueError("min_budget_fraction must lie in (0, 1]")
        if not self.reload_cost_m >= 0:
            raise ValueError("reload_cost_m must be >= 0")
        if not self.seed_with_nearest and self.copies_per_level == 0:
            raise ValueError("without the nearest-feasible seed the model needs copies_per_level >= 1")

    @property
    def budget_fractions(self) -> tuple[float, ...]:
        """The trip-length budgets of the reload copies, as fractions of R."""
        if self.budget_levels == 1:
            return (1.0,)
        return tuple(float(f) for f in np.linspace(self.min_budget_fraction, 1.0, self.budget_levels))


@dataclass(frozen=True)
class Plan:
    """The planner's answer for one instance."""

    routes: list[list[int]]  # per UAV, the environment actions in order (task j -> j + 1, reload -> 0)
    solutions: int  # solutions the search went through
    time_capped: bool  # stopped by the time cap before the solution limit (machine-dependent)
    search_s: float = 0.0  # wall time of the OR-Tools search (machine-dependent: timing, not results)
    bound_reached: bool = False  # stopped early: every task reachable at all is planned
    seed_tasks: int = -1  # tasks nearest-feasible served on this instance (-1: no seed)
    seed_dropped: int = 0  # seed tasks the model's rounding left out of the initial routes
    source: str = "ortools"  # "nearest": the search plan served fewer than the seed, which is returned instead

    @property
    def planned_tasks(self) -> int:
        return sum(1 for route in self.routes for action in route if action > 0)


def nearest_feasible_routes(instance: Instance, spec: EnvSpec, talents) -> tuple[list[list[int]], int]:
    """Play nearest-feasible on ``instance`` in the environment; its per-UAV action lists and successes.

    Replayed with :class:`PlanPolicy`, the routes give the same episode decision for decision.
    """
    from codesign_core.evaluation.heuristics import NearestFeasible

    core = _single_core(instance, spec, talents)
    routes: list[list[int]] = [[] for _ in range(spec.n_uavs)]
    act = NearestFeasible()
    while not core.done.all():
        action = act(core)
        if not core.no_decision[0]:
            routes[int(core.decider[0])].append(int(action[0]))
        core.step(action)
    return routes, int(core.n_success[0])


def replay_successes(instance: Instance, spec: EnvSpec, talents, routes: list[list[int]]) -> int:
    """Tasks completed when ``routes`` are replayed through the environment (:class:`PlanPolicy`)."""
    core = _single_core(instance, spec, talents)
    act = PlanPolicy([routes])
    while not core.done.all():
        core.step(act(core))
    return int(core.n_success[0])


def _single_core(instance: Instance, spec: EnvSpec, talents) -> BatchedMRTAFlood:
    core = BatchedMRTAFlood(spec, 1)
    core.reset(np.array([instance.seed], dtype=np.int64), np.asarray(talents, float))
    generated = core.instances[0]
    if not (np.array_equal(generated.depot_xy_km, instance.depot_xy_km)
            and np.array_equal(generated.task_xy_km, instance.task_xy_km)
            and np.array_equal(generated.deadline_h, instance.deadline_h)):
        raise ValueError(f"instance {instance.seed} is not the generator's instance of that seed at this scale")
    return core


class _Model:
    """Integer data of the routing model over the base nodes (0 depot, 1..N tasks)."""

    def __init__(self, instance: Instance, spec: EnvSpec, talents):
        self.range_km, self.speed_kmh, self.capacity = float(talents[0]), float(talents[1]), int(talents[2])
        xy = np.vstack([instance.depot_xy_km[None, :], instance.task_xy_km])
        self.dist_mm = np.ceil(np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2) * MM_PER_KM).astype(np.int64)
        self.travel_ms = np.ceil(self.dist_mm / MM_PER_KM / self.speed_kmh * MS_PER_HOUR).astype(np.int64)
        self.range_mm = math.floor(self.range_km * MM_PER_KM)
        self.deadline_ms = np.floor(np.asarray(instance.deadline_h) * MS_PER_HOUR).astype(np.int64)
        self.charge_h = spec.charge_time_h

    def charge_ms(self, budget_mm) -> np.ndarray:
        """Charge time after a trip of ``budget_mm``: rounded up, against R rounded down."""
        return np.ceil(self.charge_h * np.asarray(budget_mm, float) / self.range_mm * MS_PER_HOUR).astype(np.int64)

    def trip_mm(self, trip: list[int]) -> int:
        nodes = [0, *trip, 0]
        return int(sum(self.dist_mm[a, b] for a, b in itertools.pairwise(nodes)))

    def reachable(self) -> int:
        """Tasks a vehicle can serve straight from the depot at t = 0 and return: no plan serves more."""
        d = self.dist_mm[0, 1:]
        return int(((2 * d <= self.range_mm) & (self.travel_ms[0, 1:] <= self.deadline_ms)).sum())

    def repair(self, route: list[int]) -> tuple[list[list[int]], int]:
        """Split an action list into trips (task nodes) and leave out the tasks the model rejects:
        a trip longer than R (its last task goes), then a task past its deadline with the seed's own
        charges (that task goes), until none is left. Returns (trips, tasks left out)."""
        trips, current = [], []
        for action in route:
            if action == 0:
                if current:
                    trips.append(current)
                current = []
            else:
                current.append(action)
        if current:
            trips.append(current)
        dropped = 0
        changed = True
        while changed:
            changed = False
            t = 0
            for trip in trips:
                length = self.trip_mm(trip)
                if length > self.range_mm:
                    trip.pop()
                    dropped, changed = dropped + 1, True
                    break
                previous = 0
                for task in trip:
                    t += int(self.travel_ms[previous, task])
                    if t > self.deadline_ms[task - 1]:
                        trip.remove(task)
                        dropped, changed = dropped + 1, True
                        break
                    previous = task
                if changed:
                    break
                t += int(self.travel_ms[previous, 0] + self.charge_ms(length))
            trips = [trip for trip in trips if trip]
        return trips, dropped


def plan_instance(instance: Instance, spec: EnvSpec, talents, config: PlannerConfig = PlannerConfig()) -> Plan:
    """Plan one instance with OR-Tools; see :class:`Plan`."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    model = _Model(instance, spec, talents)
    n_tasks, n_uavs, capacity = spec.n_tasks, spec.n_uavs, model.capacity

    seed_trips: list[list[list[int]]] = []
    seed_routes, seed_tasks, seed_dropped = None, -1, 0
    if config.seed_with_nearest:
        seed_routes, seed_tasks = nearest_feasible_routes(instance, spec, talents)
        for route in seed_routes:
            trips, dropped = model.repair(route)
            seed_trips.append(trips)
            seed_dropped += dropped
    # reload copies: budget levels, then one per seed trip that ends with a reload (the last trip ends at the end depot)
    budgets_mm = [math.floor(f * model.range_km * MM_PER_KM)
                  for f in config.budget_fractions for _ in range(config.copies_per_level)]
    first_seed_copy = len(budgets_mm)
    budgets_mm += [model.trip_mm(trip) for trips in seed_trips for trip in trips[:-1]]
    n_reloads = len(budgets_mm)
    first_reload = 1 + n_tasks
    n_nodes = first_reload + n_reloads

    base = np.concatenate([np.arange(first_reload), np.zeros(n_reloads, dtype=np.int64)])
    dist_mm = model.dist_mm[base][:, base]
    travel_ms = model.travel_ms[base][:, base]
    charge_ms = np.zeros(n_nodes, dtype=np.int64)
    charge_ms[first_reload:] = model.charge_ms(budgets_mm)
    is_reload = np.zeros(n_nodes, dtype=bool)
    is_reload[first_reload:] = True

    manager = pywrapcp.RoutingIndexManager(n_nodes, n_uavs, 0)
    routing = pywrapcp.RoutingModel(manager)
    node = manager.IndexToNode

    # transits as node-indexed matrices: no Python callback inside the search
    cost = dist_mm.copy()
    cost[:, first_reload:] += round(config.reload_cost_m * 1000)
    routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitMatrix(cost.tolist()))

    # time: travel + charge at reload nodes; deadlines as windows
    time_cb = routing.RegisterTransitMatrix((travel_ms + charge_ms[:, None]).tolist())
    horizon_ms = math.ceil(10 * spec.horizon_h * MS_PER_HOUR)
    routing.AddDimension(time_cb, horizon_ms, horizon_ms, True, "time")
    time_dim = routing.GetDimensionOrDie("time")
    for task in range(n_tasks):
        time_dim.CumulVar(manager.NodeToIndex(1 + task)).SetRange(0, int(model.deadline_ms[task]))

    # load: +1 per task, a reload drops it back to 0 through its slack
    demand = np.ones(n_nodes, dtype=np.int64)
    demand[0] = 0
    demand[first_reload:] = -capacity
    load_cb = routing.RegisterUnaryTransitVector(demand.tolist())
    routing.AddDimensionWithVehicleCapacity(load_cb, capacity, [capacity] * n_uavs, True, "load")
    load_dim = routing.GetDimensionOrDie("load")

    # range flown since the last charge; at a reload: <= budget, then reset to 0 through the slack
    range_mm = model.range_mm
    range_cb = routing.RegisterTransitMatrix((dist_mm - np.where(is_reload, range_mm, 0)[:, None]).tolist())
    routing.AddDimension(range_cb, range_mm, range_mm, True, "range")
    range_dim = routing.GetDimensionOrDie("range")
    for n in range(1, n_nodes):
        index = manager.NodeToIndex(n)
        if is_reload[n]:
            range_dim.CumulVar(index).SetRange(0, budgets_mm[n - first_reload])
            routing.AddDisjunction([index], 0)
        else:
            load_dim.SlackVar(index).SetValue(0)
            range_dim.SlackVar(index).SetValue(0)
            # Any trip reaching task n has flown at least the leg out of the depot. This floor is what
            # makes the reset exact: right after a reload the search would otherwise let the free slack
            # swallow the first leg (cumul floored at 0 instead of d(depot, n)).
            if dist_mm[0, n] <= range_mm:
                range_dim.CumulVar(index).SetMin(int(dist_mm[0, n]))
            else:  # farther from the depot than the range: no trip reaches it (the floor would be infeasible)
                routing.ActiveVar(index).SetValue(0)
    drop_penalty = int(10 * cost.max() * n_nodes + 1)
    for task in range(n_tasks):
        routing.AddDisjunction([manager.NodeToIndex(1 + task)], drop_penalty)

    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = getattr(routing_enums_pb2.FirstSolutionStrategy, config.first_solution)
    params.local_search_metaheuristic = getattr(routing_enums_pb2.LocalSearchMetaheuristic, config.metaheuristic)
    params.solution_limit = config.solution_limit
    params.time_limit.FromMilliseconds(int(config.time_limit_s * 1000))
    params.lns_time_limit.FromMilliseconds(int(config.time_limit_s * 1000))  # no sub-search stopped by time

    # stop as soon as every reachable task is served: no plan can do better (deterministic: cost only)
    most_drops_optimal = n_tasks - model.reachable()
    bound_reached = []
    # The callback must not hold `routing`: the model keeps the callback alive, so a callback holding the
    # model is a cycle through C++ that Python never collects, and every plan's model would leak (about
    # 6 MB per 50-task instance, without bound in a long-lived evaluation worker). The cost variable exists
    # only once the model is closed (before that CostVar() is None), so it is filled in just before the search.
    cost_var, solver = [], routing.solver()

    def at_solution() -> None:
        # OR-Tools swallows an exception raised here: nothing below may raise, and an interrupt's exception
        # (raised here by its handler) is recorded and stops the search (codesign_core.interruption)
        if stop_requested():
            solver.FinishCurrentSearch()
        elif cost_var[0].Value() // drop_penalty <= most_drops_optimal:
            bound_reached.append(True)
            solver.FinishCurrentSearch()

    routing.AddAtSolutionCallback(at_solution)
    start = time.perf_counter()
    initial = None
    if seed_routes is not None:
        copy = iter(range(first_reload + first_seed_copy, n_nodes))
        initial_routes = []
        for trips in seed_trips:
            nodes = []
            for k, trip in enumerate(trips):
                nodes += trip
                if k < len(trips) - 1:
                    nodes.append(next(copy))
            initial_routes.append([manager.NodeToIndex(n) for n in nodes])
        # closes the model; None cannot happen after the repair (the search would start from a first solution)
        initial = routing.ReadAssignmentFromRoutes(initial_routes, True)
    else:
        routing.CloseModelWithParameters(params)  # what the search would do first
    cost_var.append(routing.CostVar())
    with recording_interrupts():  # Ctrl-C or SIGTERM during the search: raised once it has stopped
        if initial is None:
            solution = routing.SolveWithParameters(params)
        else:
            solution = routing.SolveFromAssignmentWithParameters(initial, params)
    search_s = time.perf_counter() - start
    solutions = int(routing.solver().Solutions())
    # the status says SUCCESS whichever limit stopped the search; guided local search never ends by itself
    time_capped = (not bound_reached and solutions < config.solution_limit
                   and search_s >= 0.95 * config.time_limit_s)
    routes: list[list[int]] = [[] for _ in range(n_uavs)]
    if solution is not None:
        for vehicle in range(n_uavs):
            index = solution.Value(routing.NextVar(routing.Start(vehicle)))
            while not routing.IsEnd(index):
                n = node(index)
                routes[vehicle].append(0 if is_reload[n] else n)
                index = solution.Value(routing.NextVar(index))
    source = "ortools"
    if (seed_routes is not None and config.keep_better_of_seed
            and replay_successes(instance, spec, talents, routes) < seed_tasks):
        routes, source = [list(route) for route in seed_routes], "nearest"
    return Plan(routes, solutions, time_capped, search_s, bool(bound_reached), seed_tasks, seed_dropped, source)


class PlanPolicy:
    """Replays per-episode, per-UAV action lists in the batched core (see the module docstring)."""

    def __init__(self, plans: list[list[list[int]]]):
        self.plans = [[list(route) for route in plan] for plan in plans]
        self.cursor = [[0] * len(plan) for plan in plans]
        self.deviations = np.zeros(len(plans), dtype=np.int64)

    def set_plan(self, episode: int, routes: list[list[int]]) -> None:
        """Replace batch entry ``episode``'s plan (a new episode started there), cursors at the start."""
        self.plans[episode] = [list(route) for route in routes]
        self.cursor[episode] = [0] * len(routes)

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
