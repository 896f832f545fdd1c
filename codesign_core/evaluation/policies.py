"""The policies an evaluation plays, resolved once from what the user names, and made from one registry.

A user names a policy by a word (a heuristic rule or the OR-Tools planner) or by the path of a
checkpoint or training folder. :func:`resolve_policy` turns that text into a :class:`PolicySpec` (its
kind, name, table label and, for a trained policy, the checkpoint's digest and whether it co-designed its
talents), refusing unknown names and unusable files before any work. :func:`build_actor` makes the
playing object from a spec (as RL4CO makes environments and policies from their registry names), the
same for the evaluation harness and for the episode animations.

Kinds (:data:`POLICY_KINDS`), written to the evaluation table's ``policy_kind`` column so that readers
(the report) never guess a policy's kind from its label:

* ``heuristic``: a rule of :data:`codesign_core.evaluation.heuristics.HEURISTICS` (flies the team's talents);
* ``planner``: OR-Tools (:mod:`codesign_core.evaluation.ortools_planner`), the solver ceiling;
* ``codesign``: a trained policy that learned its talents (flies them);
* ``fixed-talent``: a trained policy with pinned talents, a baseline of the paper (flies them).

Best of K rollouts: ``NAME@best-of-K`` plays K rollouts of every instance and keeps the one that completes
the most tasks, the "sampling" decoding of the learned-routing literature (Kool et al. 2019; POMO, Kwon et
al. 2020). The instance is known before the episode, as it is to OR-Tools, so this is a planner built on the
policy, at K times its inference cost. For a trained policy rollout 0 is its greedy (arg-max) decision
sequence and the others sample its task distribution, so the best of K is never below the policy alone; for
Feas-RND all K are random (the compute-matched baseline). The deterministic rules and OR-Tools have no
second rollout and refuse the suffix. Its label keeps the suffix (``codesign@best-of-64``) and its kind is
the base policy's.

Instance augmentation: ``NAME@aug-S`` (a trained policy, 2 <= S <= 8) plays its greedy decision sequence on
the instance's images under the first S symmetries of the square
(:func:`~codesign_core.env.instance.apply_square_symmetry`) and keeps the best, POMO's "x8 augmentation".
An image is the same problem (every distance kept) read through other coordinates, so the S greedy plans
differ; a planner like best-of-K, at S times the policy's cost and with no sampling. The rules read only
distances, which a symmetry keeps, so they refuse the suffix.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from codesign_core.errors import InputError
from codesign_core.evaluation.heuristics import make_heuristic
from codesign_core.evaluation.ortools_planner import PlannerConfig
from codesign_core.evaluation.policy_names import (  # noqa: F401 - re-exported: the names of the policies
    MAX_ROLLOUTS,
    ORTOOLS,
    POLICIES,
    PPO_ONLY_SUFFIX,
    REGISTRY,
    policy_label,
    rollout_suffix,
    split_rollouts,
    split_suffix,
    training_folder_of,
)

POLICY_KINDS: tuple[str, ...] = ("heuristic", "planner", "codesign", "fixed-talent")
LEARNED_KINDS: tuple[str, ...] = ("codesign", "fixed-talent")
#: the heuristics that draw at random: the only rules a best-of-K suffix applies to
STOCHASTIC_HEURISTICS: tuple[str, ...] = ("feas-rnd",)


def plays_planner_instances(kind: str, rollouts: int) -> bool:
    """Whether a policy of ``kind`` played as best of ``rollouts`` is a planner: OR-Tools, or any best-of-K
    policy. Planners play only the first ``evaluation.ortools_episodes`` instances of a scale, and are
    compared with each other there."""
    return kind == "planner" or rollouts > 1


@dataclass(frozen=True)
class PolicySpec:
    """A resolved policy. ``name``: the word, or the path as given; ``label``: its evaluation-table label
    (the word, or the training folder's name); ``fingerprint``: SHA-256 of a trained policy's checkpoint
    (part of cache keys), empty for the others; ``rollouts``: the episodes it plays per instance (K of a
    ``@best-of-K`` policy, S of an ``@aug-S`` one), else 1; ``symmetries``: S of an ``@aug-S`` policy, else 1;
    ``loaded``: the trained policy loaded while resolving it (reused by :func:`build_actor`, so a
    checkpoint is read once; not part of the spec's identity)."""

    kind: str
    name: str
    label: str
    fingerprint: str = ""
    rollouts: int = 1
    loaded: Any = field(default=None, compare=False, repr=False)
    symmetries: int = 1

    @property
    def learned(self) -> bool:
        return self.kind in LEARNED_KINDS


def resolve_policy(policy: str | PolicySpec, fingerprint: bool = True) -> PolicySpec:
    """The :class:`PolicySpec` of a policy word or checkpoint path (a spec is returned as it is).

    An unknown word that is no existing path raises ``ValueError`` listing the words; a corrupt or foreign
    checkpoint raises :class:`~codesign_core.io.CorruptFileError` (loaded now, before any work). With
    ``fingerprint=False`` the checkpoint's digest is left empty (a caller that only plays it). A
    ``@best-of-K`` suffix on a deterministic rule or on OR-Tools raises ``ValueError``."""
    if isinstance(policy, PolicySpec):
        return policy
    text = str(policy)
    base, rollouts, symmetries = split_suffix(text)
    suffix = rollout_suffix(rollouts, symmetries)
    if base in REGISTRY:
        if symmetries > 1:
            raise InputError(f"policy {text}: '{base}' reads only distances and deadlines, which a symmetry keeps, "
                             "so every image gives it the same plan (aug-S applies to trained policies)")
        if rollouts > 1 and base not in STOCHASTIC_HEURISTICS:
            raise InputError(f"policy {text}: '{base}' is deterministic, so its best of {rollouts} rollouts is its one "
                             f"rollout (best-of-K applies to trained policies and {', '.join(STOCHASTIC_HEURISTICS)})")
        return PolicySpec(REGISTRY[base], base, base + suffix, rollouts=rollouts)
    if not Path(base).exists():
        raise InputError(f"unknown policy '{text}' (choose from {', '.join(POLICIES)}, or a checkpoint path, "
                         "either with an optional @best-of-K suffix, or a checkpoint path with @aug-S)")
    from codesign_core.learning.trained_policy import TrainedPolicy, checkpoint_fingerprint

    trained = TrainedPolicy(base)
    return PolicySpec("codesign" if trained.codesign else "fixed-talent", base, trained.label + suffix,
                      checkpoint_fingerprint(base) if fingerprint else "", rollouts, trained, symmetries)


def check_policy_labels(policies: Sequence[str]) -> list[str]:
    """The table labels of ``policies`` (names and checkpoint paths), refusing two policies that would
    share a label: e.g. two training folders both named ``codesign`` (their rows would be merged).
    The same string twice counts once. Raises ``ValueError`` naming both policies."""
    seen: dict[str, str] = {}
    for policy in dict.fromkeys(str(p) for p in policies):
        label = policy_label(policy)
        if label in seen:
            raise InputError(f"policies {seen[label]} and {policy} would share the label '{label}' in the "
                             "evaluation table; give their training folders different names")
        seen[label] = policy
    return list(seen)


@dataclass
class Actor:
    """What plays: ``act(core) -> actions`` (B,), the team's ``talents`` (3,) it flies, and, for the
    planner, one plan per instance (``plans``; None for the other kinds)."""

    act: Callable
    talents: np.ndarray
    plans: list | None = None


def build_actor(spec: PolicySpec, env_spec, talents, instances: Sequence, *, seed: int = 0,
                planner: PlannerConfig = PlannerConfig(), device: str = "cpu") -> Actor:
    """Make the player of ``spec`` for episodes on ``instances`` (the core's, one per episode) of
    ``env_spec`` (an :class:`~codesign_core.env.core.EnvSpec`). A trained policy flies its own talents
    (``talents`` is ignored); the others fly ``talents`` (3,) = (range km, speed km/h, capacity), checked
    by :func:`codesign_core.limits.check_talents`. ``seed`` seeds a stochastic rule (Feas-RND) and a trained
    policy's sampled rollouts (``spec.rollouts`` > 1: the episodes hold each instance's rollouts
    consecutively); ``device`` is where a trained policy infers (``auto``, ``cpu``, ``cuda``)."""
    from codesign_core.limits import check_talents

    if spec.learned:
        from codesign_core.learning.trained_policy import TrainedPolicy

        trained = (spec.loaded if spec.loaded is not None else TrainedPolicy(spec.name)).to(device)
        trained.set_rollouts(spec.rollouts // spec.symmetries, seed)  # each image's rollouts share its encoding
        return Actor(trained, check_talents(np.asarray(trained.talents, dtype=float)))
    if talents is None:
        raise InputError(f"policy '{spec.name}' needs talents (range_km, speed_kmh, capacity), e.g. fixed:9.4,33,3")
    talents = check_talents(np.asarray(talents, dtype=float))
    if talents.shape != (3,):
        raise InputError(f"talents must be (range_km, speed_kmh, capacity), got shape {talents.shape}")
    if spec.kind == "planner":
        from codesign_core.evaluation.ortools_planner import PlanPolicy, plan_instance

        plans = [plan_instance(instance, env_spec, talents, planner) for instance in instances]
        return Actor(PlanPolicy([plan.routes for plan in plans]), talents, plans)
    return Actor(make_heuristic(spec.name, seed), talents)
