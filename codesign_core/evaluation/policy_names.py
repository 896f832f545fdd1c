"""The names of the policies an evaluation plays: the words of the built-in ones, the ``@best-of-K`` and
``@aug-S`` suffixes, and the table label of a trained policy (its training folder's name).

Apart from :mod:`codesign_core.evaluation.policies` (which builds the policies) so that the trained policy
(:mod:`codesign_core.learning.trained_policy`) can name itself without importing what builds it.
"""

from __future__ import annotations

import re
from pathlib import Path

from codesign_core.env.instance import SQUARE_SYMMETRIES
from codesign_core.errors import InputError
from codesign_core.evaluation.heuristics import HEURISTICS
from codesign_core.learning.checkpoint import PPO_CHECKPOINT

ORTOOLS = "ortools"
#: the policies named by a word, and their kinds
REGISTRY: dict[str, str] = {**dict.fromkeys(HEURISTICS, "heuristic"), ORTOOLS: "planner"}
POLICIES: tuple[str, ...] = tuple(REGISTRY)
MAX_ROLLOUTS = 1024
#: the label suffix of a training's checkpoint from the end of PPO (``codesign-ppo``: talent-infused PPO alone)
PPO_ONLY_SUFFIX = "-ppo"
_SUFFIX = re.compile(r"^(?P<base>.+)@(?:best-of-(?P<k>[0-9]+)|aug-(?P<s>[0-9]+))$")


def split_suffix(policy: str) -> tuple[str, int, int]:
    """(the policy without its suffix, episodes per instance, symmetries): ``@best-of-K`` gives (K, 1),
    ``@aug-S`` (S, S), no suffix (1, 1). K outside 2 .. :data:`MAX_ROLLOUTS` or S outside 2 ..
    :data:`~codesign_core.env.instance.SQUARE_SYMMETRIES` raises ``ValueError``."""
    match = _SUFFIX.match(str(policy))
    if match is None:
        return str(policy), 1, 1
    if match["s"] is not None:
        s = int(match["s"])
        if not 2 <= s <= SQUARE_SYMMETRIES:
            raise InputError(f"policy {policy}: aug-S needs 2 <= S <= {SQUARE_SYMMETRIES}, got {s}")
        return match["base"], s, s
    k = int(match["k"])
    if not 2 <= k <= MAX_ROLLOUTS:
        raise InputError(f"policy {policy}: best-of-K needs 2 <= K <= {MAX_ROLLOUTS}, got {k}")
    return match["base"], k, 1


def split_rollouts(policy: str) -> tuple[str, int]:
    """(the policy without its ``@best-of-K`` or ``@aug-S`` suffix, the episodes it plays per instance)."""
    base, rollouts, _ = split_suffix(policy)
    return base, rollouts


def rollout_suffix(rollouts: int, symmetries: int = 1) -> str:
    if symmetries > 1:
        return f"@aug-{symmetries}"
    return f"@best-of-{rollouts}" if rollouts > 1 else ""


def training_folder_of(path: Path) -> Path:
    """The training folder of a trained policy's path: the folder itself, or a checkpoint's
    (``FOLDER/checkpoints/update_*.pt``, or a file directly in it)."""
    return path if path.is_dir() else path.parent.parent if path.parent.name == "checkpoints" else path.parent


def policy_label(policy: str) -> str:
    """Table label of a policy: its name, or for a checkpoint its training folder's name (with
    :data:`PPO_ONLY_SUFFIX` for the checkpoint a training keeps from the end of PPO, before its rounds).

    A training folder named like a built-in policy (``feas-rnd``, ``edf``, ``nearest``, ``ortools``) raises
    ``ValueError``: its rows would be taken for the heuristic's. A ``@best-of-K`` suffix stays on the label.
    """
    policy, rollouts, symmetries = split_suffix(policy)
    if policy in REGISTRY:
        return policy + rollout_suffix(rollouts, symmetries)
    path = Path(policy)
    label = training_folder_of(path).name or str(path)
    if path.name == PPO_CHECKPOINT:  # the same training at the end of PPO, before its rounds
        label += PPO_ONLY_SUFFIX
    if label in REGISTRY:
        raise InputError(f"policy {policy} would be labelled '{label}' (its training folder's name), like the "
                         f"built-in policy '{label}'; rename the training folder")
    return label + rollout_suffix(rollouts, symmetries)
