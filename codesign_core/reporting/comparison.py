"""Compare policies that were trained and evaluated apart: groups of ``codesign evaluate`` folders.

A probe trains a variant with ``codesign train --seed S`` and evaluates it with ``codesign evaluate`` on the
same instances (the same ``--seed``, scales and episodes) as the policies it is compared with, one
evaluation folder per training seed. :func:`read_evaluated_policy` reads such a folder (its one trained
policy, nearest-feasible flying that policy's talents, and OR-Tools where it played), and
:func:`compare_groups` gives the report's own statistics (:mod:`codesign_core.reporting.headline`) for
groups of them:

* per group and scale, the group minus nearest-feasible flying each seed's own talents, paired on
  (training seed, instance), and the share of the nearest-to-OR-Tools gap it closes on the instances
  OR-Tools played (:func:`~codesign_core.reporting.headline.greedy_and_ceiling`);
* the reference group (the first) minus each other group, paired on the (training seed, instance) pairs both
  played, with P(a reference seed beats a seed of the other) over training seeds
  (:func:`~codesign_core.reporting.headline.against_baselines`), scales pooled and per scale.

Completion rates are shares of an instance's tasks (0-1).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from codesign_core.errors import InputError
from codesign_core.evaluation.policies import LEARNED_KINDS, split_suffix, training_folder_of
from codesign_core.io import CorruptFileError, read_json_file, read_table, read_yaml_file
from codesign_core.learning.ablation import NEAREST
from codesign_core.reporting.headline import BASELINE_COLUMNS, GREEDY_COLUMNS, against_baselines, greedy_and_ceiling
from codesign_core.reporting.tables import ceiling_table

#: the solver ceiling's label in an evaluation table
ORTOOLS = "ortools"
#: the columns that name one instance: the same instance has the same digest in every folder
INSTANCE_KEYS: tuple[str, ...] = ("n_tasks", "n_uavs", "episode_seed")
#: columns of :func:`compare_groups`' first table: a group's rows of ``greedy_and_ceiling``
AGAINST_NEAREST_COLUMNS: tuple[str, ...] = ("group", *GREEDY_COLUMNS)
#: columns of :func:`compare_groups`' second table (``scale``: ``TASKSxUAVS``, or ``all`` for the scales pooled)
AGAINST_REFERENCE_COLUMNS: tuple[str, ...] = ("reference", "scale", *BASELINE_COLUMNS)

_SEED_FOLDER = re.compile(r"^seed-(\d+)$")


@dataclass(frozen=True)
class EvaluatedPolicy:
    """One trained policy's rows in one evaluation folder.

    ``rows``: the evaluation table's rows of the policy (``label``), of nearest-feasible and of OR-Tools
    (both fly the policy's talents), with a ``training_seed`` column."""

    folder: Path
    label: str
    training_seed: int
    rows: pd.DataFrame

    @property
    def case(self) -> str:
        """``srta`` where every scale has one UAV, else ``mrta``."""
        return "srta" if (self.rows["n_uavs"] == 1).all() else "mrta"


def _config_seed(path: Path) -> int | None:
    """The master ``seed`` of a training folder's config.yaml, read alone: a configuration written by another
    version of codesign, which this one may no longer accept whole, still names its seed."""
    if not path.is_file():
        return None
    try:
        data = read_yaml_file(path, "configuration")
    except CorruptFileError:
        return None
    seed = data.get("seed") if isinstance(data, dict) else None
    return seed if isinstance(seed, int) and not isinstance(seed, bool) else None


def _training_seed(folder: Path, label: str) -> int:
    """The training seed of the policy labelled ``label`` in evaluation ``folder``: from the training folder
    ``codesign evaluate`` was given (its config.yaml's ``seed``, written by ``codesign train``, or a run's
    ``seed-<s>`` folder above it). ``ValueError`` when neither tells."""
    marker = folder / ".codesign-folder.json"
    policies = read_json_file(marker, "folder marker").get("arguments", {}).get("policies", []) \
        if marker.is_file() else []
    for policy in policies:
        training = training_folder_of(Path(split_suffix(str(policy))[0]))
        if training.name != split_suffix(label)[0]:
            continue
        match = _SEED_FOLDER.match(training.parent.name)
        if match:
            return int(match.group(1))
        seed = _config_seed(training / "config.yaml")
        if seed is not None:
            return seed
    raise InputError(f"{folder}: cannot tell which training seed its policy '{label}' was trained with (its "
                     "training folder is gone or not a `codesign train` folder); give it as FOLDER@SEED")


def read_evaluated_policy(folder: Path | str, training_seed: int | None = None) -> EvaluatedPolicy:
    """The trained policy of an evaluation folder (``codesign evaluate --out FOLDER``), its nearest-feasible
    and OR-Tools rows. ``training_seed``: the seed the policy was trained with (default: read from the
    training folder the evaluation names). ``ValueError`` (or :class:`~codesign_core.io.CorruptFileError`)
    when the folder has no evaluation table, not exactly one trained policy, or heuristics flying other
    talents than the policy."""
    folder = Path(folder)
    table = read_table(folder / "evaluation.parquet", "evaluation")
    learned = sorted(set(table.loc[table["policy_kind"].isin(LEARNED_KINDS), "policy"]))
    if len(learned) != 1:
        found = ", ".join(learned) if learned else "none"
        raise InputError(f"{folder}: a compared evaluation holds exactly one trained policy (found: {found})")
    label = learned[0]
    rows = table[table["policy"].isin([label, NEAREST, ORTOOLS])]
    talents = ["range_km", "speed_kmh", "capacity"]
    own = rows.loc[rows["policy"] == label, talents].drop_duplicates()
    others = rows.loc[rows["policy"] != label, talents].drop_duplicates()
    if len(others) and not others.merge(own, how="left", indicator=True)["_merge"].eq("both").all():
        raise InputError(f"{folder}: nearest-feasible or OR-Tools flies other talents than '{label}' (evaluated "
                         "with --talents?); compare folders whose heuristics fly the policy's own team")
    seed = _training_seed(folder, label) if training_seed is None else int(training_seed)
    return EvaluatedPolicy(folder, label, seed, rows.assign(training_seed=seed).reset_index(drop=True))


def _check_same_instances(policies: list[EvaluatedPolicy]) -> None:
    """``ValueError`` unless every folder played each of its instances with the same instance digest as
    every other folder that played it, and all cover the same scales."""
    digests = pd.concat([p.rows[[*INSTANCE_KEYS, "instance_digest"]].drop_duplicates() for p in policies],
                        ignore_index=True)
    mismatched = digests.groupby(list(INSTANCE_KEYS))["instance_digest"].nunique()
    if (mismatched > 1).any():
        raise InputError("the folders did not play the same instances (evaluate each with the same --seed, "
                         "--episodes and --scales)")
    scales = {p.folder: set(zip(p.rows["n_tasks"], p.rows["n_uavs"])) for p in policies}
    if len({frozenset(s) for s in scales.values()}) > 1:
        raise InputError("the folders were evaluated at different scales: "
                         + "; ".join(f"{f}: {', '.join(f'{t}x{u}' for t, u in sorted(s))}" for f, s in scales.items()))


def group_rows(name: str, policies: list[EvaluatedPolicy]) -> pd.DataFrame:
    """One group's evaluation rows, its trained policies relabelled ``name``, with ``case`` and
    ``training_seed`` columns. ``ValueError`` if two of its folders share a training seed or a case differs."""
    seeds = [p.training_seed for p in policies]
    if len(set(seeds)) != len(seeds):
        raise InputError(f"group '{name}' has two folders of the same training seed ({sorted(seeds)})")
    if name in (NEAREST, ORTOOLS):
        raise InputError(f"group name '{name}' is the label of a built-in policy; choose another")
    frames = []
    for policy in policies:
        rows = policy.rows
        frames.append(rows.assign(policy=rows["policy"].where(rows["policy"] != policy.label, name),
                                  case=policy.case))
    return pd.concat(frames, ignore_index=True)


def compare_groups(groups: dict[str, list[EvaluatedPolicy]], seed: int = 0) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The tables of the module docstring for ``groups`` (name -> one evaluated policy per training seed; the
    first group is the reference): (against nearest-feasible and OR-Tools, columns
    :data:`AGAINST_NEAREST_COLUMNS`; the reference against each other group, columns
    :data:`AGAINST_REFERENCE_COLUMNS`). ``seed``: the bootstrap's (the report's is 0)."""
    if len(groups) < 1 or any(not members for members in groups.values()):
        raise InputError("give at least one group of evaluation folders")
    everything = [p for members in groups.values() for p in members]
    _check_same_instances(everything)
    compared_split(everything)  # refuses folders of different splits
    cases = {p.case for p in everything}
    if len(cases) > 1:
        raise InputError("the folders mix the team (MRTA) and the single robot (SRTA)")
    case = cases.pop()
    per_group = {name: group_rows(name, members) for name, members in groups.items()}
    nearest = []
    for name, rows in per_group.items():
        table = greedy_and_ceiling(rows, ceiling_table(rows, case), case, codesign=name, seed=seed)
        nearest.append(table.assign(group=name))
    against_nearest = pd.concat(nearest, ignore_index=True)[list(AGAINST_NEAREST_COLUMNS)]

    reference, *others = groups
    learned = pd.concat([rows[rows["policy"] == name] for name, rows in per_group.items()], ignore_index=True)
    pooled = against_baselines(learned, case, others, codesign=reference, seed=seed).assign(scale="all")
    scales = [against_baselines(rows, case, others, codesign=reference, seed=seed).assign(scale=f"{n}x{u}")
              for (n, u), rows in learned.groupby(["n_tasks", "n_uavs"], sort=True)] if others else []
    against_reference = pd.concat([pooled, *scales], ignore_index=True).assign(reference=reference)
    return against_nearest, against_reference[list(AGAINST_REFERENCE_COLUMNS)]


def compared_split(policies: list[EvaluatedPolicy]) -> str:
    """The instance split (``dev`` or ``test``) every folder of a comparison played; ``ValueError`` if they
    played different splits (their instances differ by construction)."""
    from codesign_core.reporting.headline import evaluation_split

    splits = {evaluation_split(p.rows) for p in policies}
    if len(splits) != 1 or "mixed" in splits:
        raise InputError(f"the folders played different instance splits ({', '.join(sorted(splits))}): evaluate "
                         "each with the same --split")
    return splits.pop()


def _signed(value: float, low: float, high: float) -> str:
    return f"{value:+.4f} [{low:+.4f}, {high:+.4f}]"


def comparison_lines(against_nearest: pd.DataFrame, against_reference: pd.DataFrame,
                     split: str | None = None) -> list[str]:
    """:func:`compare_groups`' two tables as aligned text lines for a terminal, headed by the instance split
    they hold."""
    def aligned(header: list[str], rows: list[list[str]]) -> list[str]:
        widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
        return ["  ".join(cell.ljust(w) for cell, w in zip(r, widths)).rstrip() for r in [header, *rows]]

    lines = [f"Instances: the {split} split" + (" (for choices, not claims)." if split == "dev" else
                                                " (held out: for a claim, not for a choice)." if split == "test"
                                                else "."), ""] if split else []
    lines += [("Each group against nearest-feasible flying each seed's own talents (paired on training seed and "
              "instance, 95 % interval), and the share of the nearest-to-OR-Tools gap it closes:")]
    rows = [[r.group, f"{r.n_tasks}x{r.n_uavs}", str(r.seeds), f"{r.codesign:.4f}", f"{r.nearest:.4f}",
             _signed(r.minus_nearest, r.minus_nearest_low, r.minus_nearest_high),
             f"{100 * r.gap_closed:.0f} % of {r.ceiling_instances}" if pd.notna(r.gap_closed) else "-"]
            for r in against_nearest.itertuples()]
    lines += aligned(["group", "scale", "seeds", "completion", "nearest", "minus nearest [95 % CI]",
                      "gap closed (instances)"], rows)
    if len(against_reference):
        reference = against_reference["reference"].iloc[0]
        lines += ["", (f"{reference} minus each other group (paired on the training seeds and instances both "
                       f"played), and P({reference} better) over training seeds:")]
        rows = [[r.baseline, r.scale, str(r.seeds), _signed(r.minus_baseline, r.minus_baseline_low,
                                                             r.minus_baseline_high),
                 f"{r.p_better:.2f} [{r.p_better_low:.2f}, {r.p_better_high:.2f}]"]
                for r in against_reference.itertuples()]
        lines += aligned(["group", "scale", "seeds", f"{reference} minus group [95 % CI]",
                          f"P({reference} better) [95 % CI]"], rows)
    return lines
