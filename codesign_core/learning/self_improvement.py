"""Self-improvement after PPO: the policy clones the best of its own sampled rollouts (expert iteration).

A lever of docs/ablations.md (``TrainingConfig.self_improvement.rounds``), not part of the paper. Sampling K
rollouts of the trained policy and keeping the best beats nearest-feasible where the arg-max policy does not
(docs/experiments-log.md, "Inference: the policy as a planner"): the policy's distribution holds better
decisions than its arg-max takes.
Self-improvement moves them into the arg-max, as in the self-improvement training of neural combinatorial
optimization (Pirnay and Grimm 2024; Luo et al. 2023) and expert iteration (Anthony et al. 2017). Each round:

1. :func:`best_rollouts` draws training instances from the round's own seed stream and plays K rollouts of
   each with the current policy on the team it flies (the talent network's mean in co-design, the pinned
   talents otherwise): rollout 0 arg-max, K - 1 sampled, as ``NAME@best-of-K`` does at evaluation. Per
   instance it keeps the decision sequence of the rollout with the most successes.
2. :func:`replay_demonstrations` replays the kept sequences in the training environment (the episodes are
   deterministic given the instance, the talents and the decisions) to record the observations PPO sees.
3. :func:`~codesign_core.learning.imitation.clone_behaviour` fits the task policy to the kept decisions and the
   critic to their returns. The talent network is not trained by the cloning.

Optionally (``self_improvement.planner_instances`` P) the OR-Tools planner is a second expert: it plans the
first P of the round's instances on the round's team (:func:`planner_rollouts`), and where its plan serves more
tasks than the kept rollout, the plan is cloned instead (:func:`keep_planner_plans`). The target is then the
better of the policy's own best rollout and the solver's plan, as in expert iteration with a search-based
expert (Anthony et al. 2017).

Optionally (``self_improvement.window`` W > 1) a round clones its own kept rollouts together with those of
the W - 1 rounds before it (stored per round in ``FOLDER/kept_rollouts/``, replayed on the team
each flew), a sliding window of expert data as in AlphaZero's replay window, rather than the last round's
alone.

Optionally (``self_improvement.talent_candidates`` M, co-design only) a round opens with
:func:`talent_search`, the same idea applied to the design decision: the current policy flies M teams
greedily on the round's instances (its current talents and M - 1 draws around them in the boundary's
unit square) and the talent network's mean moves to the best one, which the round then flies. The
policy chooses its own team, not nearest-feasible; over the rounds this is a (1 + lambda) evolution
strategy on the talents, with the task policy adapting to each new team in between. With
``self_improvement.front_candidates`` F and a front-envelope boundary the search also flies the F Pareto
designs nearest the team (:func:`front_candidates`), so the team may jump across a notch of the front's
capacity staircase that the local draws cannot cross.

Optionally (``self_improvement.capacity_offsets``, e.g. [-1, 0]) the round's instances split into groups that
fly its team with other capacities (:func:`round_teams`): the allocation is cloned on a lighter, harder load
too, a mix of training teams (domain randomization over the design the policy will fly). A fixed-talent
policy trained on three packages flew the co-design's four-package team better than the co-design's own
policy (docs/experiments-log.md, "Probes of 2026-12-17 (4ff3e48)", swapped pilots); this lever asks whether
that transfers.

Deterministic for a seed and a round: instance seeds and sampling come from generators seeded from them.
"""

from __future__ import annotations

import io
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from codesign_core.config import TrainingConfig
from codesign_core.env.codesign_vec_env import TalentVecEnv
from codesign_core.env.core import BatchedMRTAFlood, EnvSpec
from codesign_core.env.instance import SQUARE_SYMMETRIES, TRAINING_SEED_LIMIT, rollout_symmetries
from codesign_core.evaluation.ortools_planner import PlannerConfig, PlanPolicy, plan_instance
from codesign_core.io import CorruptFileError, atomic_write_bytes
from codesign_core.learning.imitation import Demonstrations, clone_behaviour, concatenate_demonstrations
from codesign_core.learning.trained_policy import TrainedPolicy
from codesign_core.policy.talent_net import MEAN_EDGE
from codesign_core.vocabulary import talent_array


@dataclass
class BestRollouts:
    """Per instance (n,): its seed, the kept rollout's decisions (a (D_i,) int array each), its successes,
    the arg-max rollout's successes (on the instance itself), and the symmetry of the square the kept rollout
    played the instance under (0: the instance itself; :data:`~codesign_core.env.instance.SQUARE_SYMMETRIES`)."""

    seeds: np.ndarray
    decisions: list[np.ndarray]
    n_success: np.ndarray
    greedy_success: np.ndarray
    symmetries: np.ndarray


#: instances whose K rollouts play side by side (bounds the memory of one batch: 4,096 episodes at K = 32)
INSTANCES_PER_BATCH = 128


def best_rollouts(net, spec: EnvSpec, talents: np.ndarray, seeds: np.ndarray, rollouts: int,
                  seed: int, symmetries: int = 1) -> BestRollouts:
    """Play ``rollouts`` (K) rollouts of every instance of ``seeds`` (n,) with ``net`` (an ``ActorCritic``)
    flying ``talents`` (3,), and keep each instance's best (the first with the most successes: the arg-max
    rollout wins ties). With ``symmetries`` S > 1 the K rollouts are split over the instance's images under
    the first S symmetries of the square, K / S each, and each image's first rollout is arg-max (POMO's
    instance augmentation, Kwon et al. 2020): S greedy plans of one problem that the network reads
    differently. The instances play in batches of :data:`INSTANCES_PER_BATCH`."""
    if not 1 <= symmetries <= SQUARE_SYMMETRIES or rollouts % symmetries:
        raise ValueError(f"symmetries must be in 1..{SQUARE_SYMMETRIES} and divide the rollouts "
                         f"({rollouts}), got {symmetries}")
    seeds = np.asarray(seeds, dtype=np.int64)
    return concatenate_best([_best_of_batch(net, spec, talents, seeds[i:i + INSTANCES_PER_BATCH], rollouts, seed + i,
                                            symmetries) for i in range(0, seeds.size, INSTANCES_PER_BATCH)])


def concatenate_best(parts: list[BestRollouts]) -> BestRollouts:
    """The kept rollouts of ``parts`` as one set, in order."""
    return BestRollouts(np.concatenate([part.seeds for part in parts]), [d for part in parts for d in part.decisions],
                        np.concatenate([part.n_success for part in parts]),
                        np.concatenate([part.greedy_success for part in parts]),
                        np.concatenate([part.symmetries for part in parts]))


def _best_of_batch(net, spec: EnvSpec, talents: np.ndarray, seeds: np.ndarray, rollouts: int,
                   seed: int, symmetries: int) -> BestRollouts:
    k, per_image = int(rollouts), int(rollouts) // symmetries
    # episode b: instance b // K, image (b % K) // (K / S), rollout b % (K / S) of that image (0: arg-max)
    actor = TrainedPolicy.from_network(net, talents).set_rollouts(per_image, seed=seed)
    core = BatchedMRTAFlood(spec, seeds.size * k)
    images = rollout_symmetries(seeds.size, k, symmetries)
    core.reset(np.repeat(seeds, k), np.asarray(talents, dtype=float), symmetries=images)
    steps = _play_recorded(core, actor)
    success = core.n_success.reshape(seeds.size, k)
    best = success.argmax(axis=1)
    kept = np.arange(seeds.size) * k + best
    decisions = [steps[steps[:, b] >= 0, b].astype(np.int64) for b in kept]
    return BestRollouts(seeds, decisions, core.n_success[kept].astype(np.int64), success[:, 0].astype(np.int64),
                        (best // per_image).astype(np.int64))


def _play_recorded(core: BatchedMRTAFlood, actor) -> np.ndarray:
    """Play ``core``'s episodes to their end with ``actor`` (core -> actions (B,)); every step's actions
    (T, B), -1 where an episode had already ended. Episode b's decisions are ``steps[steps[:, b] >= 0, b]``."""
    taken: list[np.ndarray] = []
    while not core.done.all():
        running = ~core.done
        actions = actor(core)
        taken.append(np.where(running, actions, -1))
        core.step(actions)
    return np.stack(taken)


def planner_rollouts(spec: EnvSpec, talents: np.ndarray, seeds: np.ndarray,
                     solutions: int) -> tuple[list[np.ndarray], np.ndarray]:
    """The OR-Tools planner's plan of every instance of ``seeds`` (n,) on the team ``talents`` (3,), searched
    with ``solutions`` solutions (deterministic) and replayed in the batched core: each instance's decision
    sequence (a (D_i,) int array, in the order :func:`best_rollouts` keeps them) and its successes (n,)."""
    seeds = np.asarray(seeds, dtype=np.int64)
    talents = np.asarray(talents, dtype=float)
    core = BatchedMRTAFlood(spec, seeds.size)
    core.reset(seeds, talents)
    config = PlannerConfig(solution_limit=int(solutions))
    replay = PlanPolicy([plan_instance(core.instances[b], spec, talents, config).routes for b in range(seeds.size)])
    steps = _play_recorded(core, replay)
    decisions = [steps[steps[:, b] >= 0, b].astype(np.int64) for b in range(seeds.size)]
    return decisions, core.n_success.astype(np.int64)


def keep_planner_plans(best: BestRollouts, decisions: list[np.ndarray], n_success: np.ndarray) -> BestRollouts:
    """``best`` with the first ``len(decisions)`` instances' kept rollouts replaced by the planner's plans
    (:func:`planner_rollouts`) where a plan serves more tasks (a tie keeps the policy's own rollout). A plan
    plays the instance itself (symmetry 0)."""
    n = len(decisions)
    better = np.flatnonzero(np.asarray(n_success[:n]) > best.n_success[:n])
    kept, successes, symmetries = list(best.decisions), best.n_success.copy(), best.symmetries.copy()
    for i in better:
        kept[i], successes[i], symmetries[i] = decisions[i], n_success[i], 0
    return replace(best, decisions=kept, n_success=successes, symmetries=symmetries)


#: where a training folder keeps each round's kept rollouts while a window of rounds needs them
ROLLOUTS_FOLDER = "kept_rollouts"


def kept_rollouts_path(folder: Path, round_number: int) -> Path:
    """The file of round ``round_number``'s (1-based) kept rollouts in training folder ``folder``."""
    return Path(folder) / ROLLOUTS_FOLDER / f"round_{round_number:04d}.npz"


def save_kept_rollouts(path: Path, best: BestRollouts, talents: np.ndarray) -> None:
    """Write a round's kept rollouts and the team (3,) they flew to ``path`` (``.npz`` of plain arrays, atomic)."""
    buffer = io.BytesIO()
    np.savez(buffer, seeds=best.seeds, n_success=best.n_success, greedy_success=best.greedy_success,
             symmetries=best.symmetries, lengths=np.array([d.size for d in best.decisions], dtype=np.int64),
             decisions=np.concatenate(best.decisions).astype(np.int64), talents=np.asarray(talents, dtype=float))
    atomic_write_bytes(path, buffer.getvalue())


def load_kept_rollouts(path: Path, n_tasks: int) -> tuple[BestRollouts, np.ndarray]:
    """The kept rollouts and team of :func:`save_kept_rollouts`' file ``path`` (read without pickle);
    :class:`~codesign_core.io.CorruptFileError` naming the file if it is missing or not such a file (actions
    outside 0..``n_tasks``, lengths that do not add up)."""
    path = Path(path)
    try:
        with np.load(io.BytesIO(path.read_bytes()), allow_pickle=False) as data:
            arrays = {key: data[key] for key in ("seeds", "n_success", "greedy_success", "symmetries", "lengths",
                                                 "decisions", "talents")}
        n = arrays["seeds"].shape[0]
        lengths, decisions = arrays["lengths"].astype(np.int64), arrays["decisions"].astype(np.int64)
        if (any(arrays[key].shape != (n,) for key in ("n_success", "greedy_success", "symmetries", "lengths"))
                or arrays["talents"].shape != (3,) or (lengths < 1).any() or lengths.sum() != decisions.size
                or (decisions < 0).any() or (decisions > n_tasks).any()):
            raise ValueError("inconsistent arrays")
    except FileNotFoundError:
        raise CorruptFileError(f"{path} is missing: a round's window of earlier rollouts cannot be rebuilt") from None
    except (OSError, ValueError, KeyError) as exc:
        raise CorruptFileError(f"{path} is not a round's kept rollouts: {exc}") from None
    best = BestRollouts(arrays["seeds"].astype(np.int64), np.split(decisions, np.cumsum(lengths)[:-1]),
                        arrays["n_success"].astype(np.int64), arrays["greedy_success"].astype(np.int64),
                        arrays["symmetries"].astype(np.int64))
    return best, arrays["talents"].astype(float)


class _ScriptedInstances(TalentVecEnv):
    """A fixed-talent training env whose episodes play the given instance seeds, each under its symmetry of
    the square, in order (then repeat them)."""

    def __init__(self, spec: EnvSpec, talents: np.ndarray, seeds: np.ndarray, symmetries: np.ndarray):
        self._script, self._used = np.asarray(seeds, dtype=np.int64), 0
        self._symmetries = np.asarray(symmetries, dtype=np.int64)
        super().__init__(spec, self._script.size, pinned_talents=talents)

    def _next_instances(self, k: int) -> tuple[np.ndarray, np.ndarray | None]:
        index = (self._used + np.arange(k)) % self._script.size
        self._used += k
        return self._script[index], (self._symmetries[index] if self._symmetries.any() else None)


def replay_demonstrations(spec: EnvSpec, talents: np.ndarray, best: BestRollouts) -> Demonstrations:
    """The kept rollouts replayed in the training environment: their observations (episode ids 0..n-1 in
    instance order), actions and returns-to-go (gamma = 1). ``RuntimeError`` if a replay does not reproduce
    its rollout's successes (the environment would not be deterministic). A rollout kept under a symmetry
    of the square is replayed, and so cloned, on that image of its instance."""
    env = _ScriptedInstances(spec, talents, best.seeds, best.symmetries)
    n = best.seeds.size
    obs = env.reset()
    position = np.zeros(n, dtype=np.int64)  # the next kept decision of each instance's first episode
    open_episode = np.ones(n, dtype=bool)
    rows: list[dict[str, np.ndarray]] = []
    actions: list[np.ndarray] = []
    rewards: list[np.ndarray] = []
    episode_rows: list[np.ndarray] = []
    successes = np.full(n, -1, dtype=np.int64)
    while open_episode.any():
        live = np.flatnonzero(open_episode)
        task = env.core.mask.argmax(axis=1).astype(np.int64)  # a restarted episode's filler: any allowed action
        task[live] = [best.decisions[i][position[i]] for i in live]
        position[live] += 1
        rows.append({key: np.array(value[live], copy=True) for key, value in obs.items()})
        actions.append(task[live])
        episode_rows.append(live)
        obs, reward, done, infos = env.step(np.column_stack([task.astype(float), np.zeros((n, 2))]))
        rewards.append(reward[live])
        for i in np.flatnonzero(done & open_episode):
            successes[i] = infos[i]["n_success"]
            open_episode[i] = False
    if not np.array_equal(successes, best.n_success):
        raise RuntimeError("a replayed rollout did not reproduce its successes: the environment is not deterministic")
    episode = np.concatenate(episode_rows)
    order = np.argsort(episode, kind="stable")  # each episode's rows together, in decision order
    reward = np.concatenate(rewards)[order]
    episode = episode[order]
    # returns-to-go (gamma = 1): the reward still to come in the same episode
    total = np.bincount(episode, weights=reward, minlength=n)
    before = np.cumsum(reward) - reward - np.concatenate([[0.0], np.cumsum(total)[:-1]])[episode]
    returns = total[episode] - before
    observations = {key: np.concatenate([row[key] for row in rows])[order] for key in rows[0]}
    task_actions = np.concatenate(actions)[order].astype(float)
    return Demonstrations(observations, np.column_stack([task_actions, np.zeros((task_actions.size, 2))]),
                          returns, n, float(np.mean(best.n_success / spec.instance.n_tasks)))


def round_teams(talents: np.ndarray, capacity_offsets) -> np.ndarray:
    """The teams (G, 3) a round's G instance groups fly: ``talents`` (3,) = (R km, v km/h, C) with each of
    ``capacity_offsets`` (G,) added to its capacity, at least 1 package; range and speed unchanged. A lighter
    team is a harder load on the same instances: the allocation the round clones learns on it too, while the
    talent search and the evaluation fly ``talents`` itself."""
    teams = np.repeat(np.asarray(talents, dtype=float)[None, :], len(capacity_offsets), axis=0)
    teams[:, 2] = np.maximum(teams[:, 2] + np.asarray(capacity_offsets, dtype=float), 1.0)
    return teams


def round_seeds(seed: int, round_index: int, instances: int) -> tuple[np.ndarray, int]:
    """A round's instance seeds (instances,) and its sampling seed, from the training seed."""
    state = np.random.SeedSequence([int(seed), 0x5E1F, int(round_index)])
    rng = np.random.default_rng(state)
    return rng.integers(0, TRAINING_SEED_LIMIT, size=instances), int(state.generate_state(1)[0])


#: how far inside a Pareto design's corner (km and km/h) a front candidate is put, so that the float32 talent
#: mean decodes to no more range and speed than the design has and the envelope gives its packages
FRONT_CANDIDATE_INSET = 1e-4


def front_candidates(boundary, mean: np.ndarray, count: int) -> np.ndarray:
    """The ``count`` Pareto designs of a front-envelope ``boundary`` nearest the talent mean ``mean`` (2,) in the
    unit square, as points y (k, 2), k <= count: each just inside its design's corner (decoded, it has the
    design's packages), among the designs the talent network's mean can reach. ``ValueError`` without an
    envelope (the floored surface decodes a Pareto design's range and speed to other packages)."""
    if not boundary.capacity_envelope:
        raise ValueError("front candidates in the talent search need a front-envelope boundary "
                         "(mrta.capacity_model: front_envelope)")
    front = np.asarray(boundary.capacity_envelope, dtype=float)
    ys = boundary.encode(front[:, 0] - FRONT_CANDIDATE_INSET, front[:, 1] - FRONT_CANDIDATE_INSET)
    reachable = np.all((ys >= MEAN_EDGE) & (ys <= 1.0 - MEAN_EDGE), axis=1)
    ys = ys[reachable]
    nearest = np.argsort(np.linalg.norm(ys - mean[None], axis=1), kind="stable")[:count]
    return ys[nearest]


def talent_search(net, spec: EnvSpec, boundary, seeds: np.ndarray, candidates: int, spread: float,
                  seed: int, front: int = 0) -> dict:
    """Move the talent network's mean to the best of ``candidates`` (M >= 2) teams for ``net`` (an
    ``ActorCritic``), in place; returns what it found.

    The candidates in the boundary's unit square are the current mean y (2,) and M - 1 draws from a normal
    around it, of std ``max(spread, the talent network's own std)``, clipped to [0, 1] (up to
    :data:`~codesign_core.policy.talent_net.MEAN_EDGE`); each is decoded by
    ``boundary`` and flown greedily on the instances of ``seeds`` (n,). The best mean completion wins, the
    current mean on ties, so the team only moves for a measured gain on these instances. With ``front`` F > 0
    (a front-envelope boundary) the F Pareto designs nearest the mean (:func:`front_candidates`) are flown
    too. Returns
    ``{"talent_candidates", "talents_before", "talents", "talent_y", "talent_greedy_before",
    "talent_greedy_best"}`` (teams as [R km, v km/h, C], completions in [0, 1])."""
    if candidates < 2:
        raise ValueError(f"a talent search needs at least 2 candidates, got {candidates}")
    mean = net.talents.mean().detach().cpu().numpy().astype(float)
    std = np.maximum(net.talents.log_std.exp().detach().cpu().numpy().astype(float), spread)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7A1E]))
    ys = np.vstack([mean[None], mean + std * rng.standard_normal((candidates - 1, 2))])
    ys = np.clip(ys, MEAN_EDGE, 1.0 - MEAN_EDGE)  # where the talent network's mean can be put
    if front:
        ys = np.vstack([ys, front_candidates(boundary, mean, front)])
    teams = talent_array(boundary.decode(ys))
    with torch.no_grad():
        completion = np.array([best_rollouts(net, spec, team, seeds, 1, seed).n_success.mean()
                               for team in teams]) / spec.instance.n_tasks
    best = int(np.argmax(completion))  # the first maximum: the current mean wins ties
    net.talents.set_mean(ys[best])
    return {"talent_candidates": len(ys), "talents_before": teams[0].tolist(),
            "talents": teams[best].tolist(), "talent_y": ys[best].tolist(),
            "talent_greedy_before": float(completion[0]), "talent_greedy_best": float(completion[best])}


def self_improvement_round(policy, spec: EnvSpec, talents: np.ndarray, round_index: int, settings: TrainingConfig,
                           *, seed: int = 0, boundary=None, folder: Path | None = None) -> dict:
    """One round of ``settings.self_improvement`` (its cloning with PPO's minibatch size and
    :attr:`~codesign_core.config.TrainingConfig.rounds_learning_rate`) on ``policy`` (a
    :class:`~codesign_core.policy.sb3_policy.TalentInfusedPolicy`, trained in place) flying ``talents`` (3,);
    returns its record (a row of ``self_improvement.json``): the greedy and the kept rollouts' mean completion
    on the round's instances (before the round's cloning), the cloning's fit, and wall seconds. With talent
    candidates (and the co-design's ``boundary``) the round first moves the team (:func:`talent_search`, on
    the round's first ``talent_search_instances`` instances, all by default) and flies the new one on all of them; the record then holds the search's findings too. With P
    planner instances, the OR-Tools planner also plans the round's first P instances on its team, and its
    plans replace the kept rollouts they beat (:func:`keep_planner_plans`); the record counts them
    (``planner_kept``). With a window W > 1 the round stores its kept rollouts in training folder ``folder``
    (:func:`kept_rollouts_path`) and clones them together with those of the W - 1 rounds before it, each
    replayed on its own team; files no later round needs are removed. With capacity offsets other than (0,)
    the instances split into contiguous groups, one per team of :func:`round_teams`, each group's rollouts
    (and planner plans) flown and replayed on its team; the record then lists the teams and each one's greedy
    completion."""
    rounds, learning_rate = settings.self_improvement, settings.rounds_learning_rate
    instances, rollouts, epochs, symmetries = rounds.instances, rounds.rollouts, rounds.epochs, rounds.symmetries
    planner_instances, window = rounds.planner_instances, rounds.window
    start, cpu_start = time.perf_counter(), time.process_time()
    seeds, sampling_seed = round_seeds(seed, round_index, instances)
    policy.set_training_mode(False)
    search = {}
    if rounds.talent_candidates and boundary is not None:
        searched = seeds[: rounds.talent_search_instances]  # the first ones (all of them when None)
        search = talent_search(policy.net, spec, boundary, searched, rounds.talent_candidates,
                               rounds.talent_spread, sampling_seed, rounds.front_candidates)
        talents = np.asarray(search["talents"], dtype=float)
        search |= {"search_episodes": int(search["talent_candidates"]) * int(searched.size),
                   "search_s": time.perf_counter() - start, "search_cpu_s": time.process_time() - cpu_start}
    teams = round_teams(talents, rounds.capacity_offsets)
    groups = np.array_split(np.arange(instances), len(teams))  # contiguous: group g flies teams[g]
    kept_by_team, replays, planned = [], [], []
    for team, index in zip(teams, groups):
        first = int(index[0])  # the group's rollouts are seeded where they would be in one group of all instances
        with torch.no_grad():
            best = best_rollouts(policy.net, spec, team, seeds[index], rollouts, sampling_seed + first, symmetries)
        planned_here = int(np.clip(planner_instances - first, 0, index.size))  # of the round's first P instances
        if planned_here:
            own = best.n_success[:planned_here].copy()
            clock = time.perf_counter()
            decisions, planned_success = planner_rollouts(spec, team, seeds[index][:planned_here],
                                                          rounds.planner_solutions)
            best = keep_planner_plans(best, decisions, planned_success)
            planned.append((own, planned_success, time.perf_counter() - clock))
        kept_by_team.append(best)
        replays.append(replay_demonstrations(spec, team, best))
    best, demonstrations = concatenate_best(kept_by_team), concatenate_demonstrations(replays)
    planner = {}
    if planned:
        own, planned_success = (np.concatenate([part[i] for part in planned]) for i in (0, 1))
        planner = {"planner_instances": int(planner_instances), "planner_solutions": int(rounds.planner_solutions),
                   "planner_kept": int(np.sum(planned_success > own)),
                   "planner_completion": float(np.mean(planned_success / spec.instance.n_tasks)),
                   "own_best_completion": float(np.mean(own / spec.instance.n_tasks)),
                   "planner_s": float(sum(part[2] for part in planned))}
    mixed = {}
    if tuple(rounds.capacity_offsets) != (0,):
        mixed = {"capacity_offsets": [int(o) for o in rounds.capacity_offsets], "teams": teams.tolist(),
                 "greedy_completion_by_team": [float(np.mean(part.greedy_success / spec.instance.n_tasks))
                                               for part in kept_by_team]}
    if window > 1:
        if folder is None or len(teams) > 1:
            raise ValueError("a window of rounds needs the training folder to keep them in, and one team a round")
        save_kept_rollouts(kept_rollouts_path(folder, round_index + 1), best, teams[0])
        earlier = [load_kept_rollouts(kept_rollouts_path(folder, number), spec.instance.n_tasks)
                   for number in range(max(1, round_index + 2 - window), round_index + 1)]
        demonstrations = concatenate_demonstrations(
            [*(replay_demonstrations(spec, team, kept) for kept, team in earlier), demonstrations])
        for number in range(1, round_index + 3 - window):  # no later round's window reaches back this far
            kept_rollouts_path(folder, number).unlink(missing_ok=True)
    collected = time.perf_counter()
    fit = clone_behaviour(policy, demonstrations, epochs, settings.ppo.batch_size, learning_rate, seed=sampling_seed)
    n_tasks = spec.instance.n_tasks
    return {"round": round_index + 1, "instances": int(instances), "rollouts": int(rollouts),
            "symmetries": int(symmetries), "kept_under_symmetry": int(np.sum(best.symmetries > 0)),
            "window_rounds": int(min(window, round_index + 1)),
            "greedy_completion": float(np.mean(best.greedy_success / n_tasks)),
            "best_completion": float(np.mean(best.n_success / n_tasks)),
            "improved_instances": int(np.sum(best.n_success > best.greedy_success)),
            "decisions": len(demonstrations), "epochs": int(epochs), "learning_rate": float(learning_rate),
            **{key: float(value) for key, value in fit.items()}, **search, **planner, **mixed,
            "rollout_episodes": int(instances) * int(rollouts),
            "collect_s": collected - start, "wall_s": time.perf_counter() - start,
            "cpu_s": time.process_time() - cpu_start}
