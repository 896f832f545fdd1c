"""Compiled transition kernels of the batched MRTA-Flood core (numba, ``nopython``).

The rules are those of :mod:`codesign_core.env.core` (its docstring states them); these two functions
are their only implementation. They loop over the given episodes inside compiled code, so one call
advances a whole batch, and a single episode (the gymnasium env) pays microseconds, not the fixed cost of
dozens of numpy calls. Arrays are the core's state, updated in place.
"""

from __future__ import annotations

import numpy as np
from numba import njit

UNRESOLVED, SUCCESS, LATE, MISSED = 0, 1, 2, 3
EPS = 1e-9


@njit(cache=True)
def apply_decisions(envs, actions, decider, talents, task_xy, depot_xy, time_h, uav_xy, uav_range, uav_free,
                    uav_at_depot, uav_dest, uav_capacity, uav_pending, task_claimed, first_decision, decisions,
                    charge_time_h):
    """Fly the deciding UAV of each episode in ``envs`` to ``actions`` (0 depot, j + 1 task j)."""
    for k in range(envs.shape[0]):
        b, a = envs[k], actions[k]
        r = decider[b]
        full_range, speed, capacity = talents[b, 0], talents[b, 1], talents[b, 2]
        if a > 0:
            tx, ty = task_xy[b, a - 1, 0], task_xy[b, a - 1, 1]
        else:
            tx, ty = depot_xy[b, 0], depot_xy[b, 1]
        dx, dy = tx - uav_xy[b, r, 0], ty - uav_xy[b, r, 1]
        distance = np.sqrt(dx * dx + dy * dy)
        arrival = time_h[b] + distance / speed
        remaining = max(uav_range[b, r] - distance, 0.0)
        uav_xy[b, r, 0], uav_xy[b, r, 1] = tx, ty
        uav_dest[b, r] = a
        if a > 0:
            uav_at_depot[b, r] = False
            uav_free[b, r] = arrival
            uav_range[b, r] = remaining
            uav_capacity[b, r] -= 1
            uav_pending[b, r] = a - 1
            task_claimed[b, a - 1] = True
        else:  # depot: refill, recharge linearly (charge_time_h from empty to full)
            uav_at_depot[b, r] = True
            uav_free[b, r] = arrival + charge_time_h * (1.0 - remaining / full_range)
            uav_range[b, r] = full_range
            uav_capacity[b, r] = int(capacity)
            uav_pending[b, r] = -1
        first_decision[b] = False
        decisions[b] += 1


@njit(cache=True)
def advance(envs, talents, task_xy, task_depot_km, deadline_h, time_h, decider, uav_xy, uav_range, uav_free,
            uav_at_depot, uav_capacity, uav_retired, uav_pending, task_claimed, task_outcome, task_arrival_h, mask,
            done, allow_late_arrivals):
    """Move each episode in ``envs`` to its next decision or its end; returns a bool array: ended.

    Per episode: the non-retired UAV whose move ends first decides (ties: lowest index); arrivals up to
    that instant are booked (success iff on time), unclaimed tasks past their deadline are missed; the
    episode ends when every task is resolved or no UAV is active; otherwise the decider's mask is built,
    and a decider at the depot with no allowed task retires and the search repeats.
    """
    n_uavs, n_tasks = uav_free.shape[1], task_xy.shape[1]
    ended = np.zeros(envs.shape[0], dtype=np.bool_)
    for k in range(envs.shape[0]):
        b = envs[k]
        while True:
            r, t = -1, np.inf
            for u in range(n_uavs):
                if not uav_retired[b, u] and uav_free[b, u] < t:
                    r, t = u, uav_free[b, u]
            # book arrivals up to t
            for u in range(n_uavs):
                j = uav_pending[b, u]
                if j >= 0 and uav_free[b, u] <= t + EPS:
                    task_outcome[b, j] = SUCCESS if uav_free[b, u] <= deadline_h[b, j] + EPS else LATE
                    task_arrival_h[b, j] = uav_free[b, u]
                    uav_pending[b, u] = -1
            resolved = True
            for j in range(n_tasks):
                if task_outcome[b, j] == UNRESOLVED:
                    if not task_claimed[b, j] and deadline_h[b, j] < t - EPS:
                        task_outcome[b, j] = MISSED
                    else:
                        resolved = False
            if resolved or r < 0:
                ended[k] = True
                done[b] = True
                mask[b, :] = False
                break
            time_h[b] = t
            decider[b] = r
            x, y = uav_xy[b, r, 0], uav_xy[b, r, 1]
            range_left, speed = uav_range[b, r], talents[b, 1]
            has_capacity = uav_capacity[b, r] > 0
            any_task = False
            for j in range(n_tasks):
                ok = has_capacity and task_outcome[b, j] == UNRESOLVED and not task_claimed[b, j]
                if ok:
                    dx, dy = task_xy[b, j, 0] - x, task_xy[b, j, 1] - y
                    distance = np.sqrt(dx * dx + dy * dy)
                    ok = range_left + EPS >= distance + task_depot_km[b, j]
                    if ok and not allow_late_arrivals:
                        ok = t + distance / speed <= deadline_h[b, j] + EPS
                mask[b, j + 1] = ok
                any_task = any_task or ok
            mask[b, 0] = not uav_at_depot[b, r]
            if uav_at_depot[b, r] and not any_task:
                uav_retired[b, r] = True  # nothing can ever become allowed again (no new tasks)
                continue
            break
    return ended
