"""Data and checks that several test modules share (a test module never imports another test module).

- ``BOUNDARY``, ``HAND_MADE``: talent boundaries with round coefficients, for tests that need one without a front.
- ``make_model``: a small talent-infused PPO on 12 tasks and 2 UAVs.
- ``snapshot``, ``assert_refused``: what a refused command must leave as it was, and how it must say so.
"""

from __future__ import annotations

from pathlib import Path

from codesign_core.policy.network import PolicyConfig
from codesign_core.talents.boundary import TalentBoundary

#: a boundary like the MRTA front's (range 6.7-12.2 km, a speed band falling with range, capacity 13 - 0.9 R)
BOUNDARY = TalentBoundary(
    range_min_km=6.7, range_max_km=12.2, speed_quantiles=(0.05, 0.95), speed_degree=1,
    speed_lower_coef=(40.0, -1.2), speed_upper_coef=(50.0, -1.8),
    capacity_coef=(13.0, -0.9, 0.0, 0.0, 0.0, 0.0), capacity_r2=1.0, capacity_min=2, capacity_max=7,
)

#: a boundary whose equations are checked by hand: Q05(R) = 30 - 0.5 R, Q95(R) = 44 - R, f_S = 12 - 0.5 R
HAND_MADE = TalentBoundary(
    range_min_km=4.0,
    range_max_km=14.0,
    speed_quantiles=(0.05, 0.95),
    speed_degree=1,
    speed_lower_coef=(30.0, -0.5),
    speed_upper_coef=(44.0, -1.0),
    capacity_coef=(12.0, -0.5, 0.0, 0.0, 0.0, 0.0),
    capacity_r2=1.0,
    capacity_min=2,
    capacity_max=7,
    beyond_front_fraction=0.0,
    beyond_front_deep=(0.0, 0.0),
)

#: a narrow network, fast enough for unit tests
SMALL_NETWORK = PolicyConfig(width=32, heads=4)


def make_model(codesign=True, every=False, n_envs=4, seed=0, grouped=True):
    """A talent-infused PPO on 12 tasks and 2 UAVs: co-design against :data:`BOUNDARY` (``codesign``) or pinned to
    (9.4 km, 33 km/h, 3); ``every``: the talent log-prob added at every decision; ``grouped``: the rollout buffer
    that keeps an instance's decisions together."""
    from stable_baselines3 import PPO

    from codesign_core.env.codesign_vec_env import TalentVecEnv
    from codesign_core.env.core import EnvSpec
    from codesign_core.env.instance import InstanceSpec
    from codesign_core.policy.buffer import InstanceRolloutBuffer
    from codesign_core.policy.sb3_policy import TalentInfusedPolicy

    spec = EnvSpec(InstanceSpec(12, 2))
    env = (TalentVecEnv(spec, n_envs, boundary=BOUNDARY, seed=seed) if codesign
           else TalentVecEnv(spec, n_envs, pinned_talents=(9.4, 33.0, 3), seed=seed))
    kwargs = {"policy_config": SMALL_NETWORK, "codesign": codesign, "talent_log_prob_every_decision": every}
    return PPO(TalentInfusedPolicy, env, n_steps=32, batch_size=64, n_epochs=1, gamma=1.0, seed=seed,
               policy_kwargs=kwargs, verbose=0, rollout_buffer_class=InstanceRolloutBuffer if grouped else None)


def snapshot(root: Path) -> dict[str, tuple[int, int] | None]:
    """Every path under ``root``; files with size and mtime (a folder's mtime moves with a write probe)."""
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns) if p.is_file() else None
            for p in sorted(root.rglob("*"))}


def assert_refused(code: int, capsys, fragment: str, root: Path, before: dict) -> None:
    """Exit code 2, one line ``error: ...`` naming the problem, no traceback, nothing under ``root`` changed."""
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err, err
    assert fragment in err, f"the message does not name the problem ({fragment!r}): {err}"
    assert snapshot(root) == before, "something was created or changed"
