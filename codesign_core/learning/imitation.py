"""Behaviour cloning warm start: the policy imitates a teacher before talent-infused PPO begins.

A lever of docs/ablations.md (``TrainingConfig.imitation.decisions``), not part of the paper. PPO from a
random policy spends much of a small budget learning what a greedy rule already knows, so the policy first
learns to pick the task the teacher picks, and the critic learns the returns the teacher earns. The teacher
(``TrainingConfig.imitation.teacher``) is nearest-feasible (:class:`NearestTeacher`) or the OR-Tools
planner's plans replayed in the environment (:class:`PlannerTeacher`, a stronger and slower teacher):

1. :func:`collect_demonstrations` plays the teacher on the training environment. In co-design the
   design step's talents are drawn uniformly over the boundary's ``y`` square, so the task policy is
   cloned over every team the talent network may later propose (the talent network itself is not trained
   here: it starts PPO where it would without the warm start).
2. :func:`clone_behaviour` minimizes, over minibatches of whole episodes, the cross-entropy of the masked
   task distribution against the expert's choice (task decisions only) plus ``value_coef`` times the
   squared error of the critic against the return-to-go (gamma = 1), with its own Adam optimizer, so PPO
   then starts with a fresh optimizer as it would without the warm start.

Deterministic for a seed: the talents and the minibatch order come from ``numpy`` generators seeded from it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from codesign_core.env.codesign_vec_env import TalentVecEnv
from codesign_core.evaluation.heuristics import NearestFeasible
from codesign_core.evaluation.ortools_planner import PlannerConfig, PlanPolicy, plan_instance


class NearestTeacher:
    """Nearest-feasible's task for every env (vectorized); the design step's entry is ignored."""

    def __init__(self):
        self.rule = NearestFeasible()

    def __call__(self, env: TalentVecEnv) -> np.ndarray:
        return self.rule(env.core)


class PlannerTeacher:
    """The OR-Tools planner's task for every env: each episode is planned once, at its first task decision
    (after the design step, when the talents are known), and its plan replayed (:class:`PlanPolicy`).

    ``solution_limit`` bounds each search, so the teacher is deterministic; a 50-task instance takes about
    0.1-1 s of one core at 100 solutions. :attr:`planned` counts the planned episodes."""

    def __init__(self, n_envs: int, solution_limit: int):
        self.config = PlannerConfig(solution_limit=solution_limit)
        self.replay = PlanPolicy([[] for _ in range(n_envs)])
        self.episode = np.full(n_envs, -1, dtype=np.int64)  # the episode id each env's plan belongs to
        self.planned = 0

    def __call__(self, env: TalentVecEnv) -> np.ndarray:
        core = env.core
        for b in np.flatnonzero(~env.design_pending & (env.episode_id != self.episode) & ~core.done):
            plan = plan_instance(core.instances[b], core.spec, core.talents[b], self.config)
            self.replay.set_plan(int(b), plan.routes)
            self.episode[b] = env.episode_id[b]
            self.planned += 1
        for b in np.flatnonzero(env.design_pending):  # nothing to replay yet: an empty plan, never advanced
            self.replay.set_plan(int(b), [[] for _ in range(core.spec.n_uavs)])
            self.episode[b] = -1
        return self.replay(core)


def make_teacher(name: str, n_envs: int, ortools_solutions: int = 100):
    """The teacher called ``name`` (``TrainingConfig.imitation.teacher``) for ``n_envs`` parallel episodes."""
    if name == "nearest":
        return NearestTeacher()
    if name == "ortools":
        return PlannerTeacher(n_envs, ortools_solutions)
    raise ValueError(f"unknown imitation teacher '{name}' (choose from nearest, ortools)")


@dataclass
class Demonstrations:
    """M expert decisions of complete episodes: observations (each key (M, ...)), actions (M, 3) as the
    policy's ``[task, y1, y2]`` and returns-to-go (M,)."""

    observations: dict[str, np.ndarray]
    actions: np.ndarray
    returns: np.ndarray
    episodes: int
    expert_completion: float

    def __len__(self) -> int:
        return int(self.actions.shape[0])


def concatenate_demonstrations(parts: list[Demonstrations]) -> Demonstrations:
    """The decisions of ``parts`` (each with episode ids 0..episodes-1) as one set, each part's episode ids
    shifted past the previous parts' (rows of one episode keep sharing an id); the expert completion is the
    episode-weighted mean."""
    if len(parts) == 1:
        return parts[0]
    observations: dict[str, list[np.ndarray]] = {key: [] for key in parts[0].observations}
    offset = 0
    for part in parts:
        for key, value in part.observations.items():
            observations[key].append(value + offset if key == "episode_id" else value)
        offset += part.episodes
    episodes = sum(part.episodes for part in parts)
    return Demonstrations({key: np.concatenate(values) for key, values in observations.items()},
                          np.concatenate([part.actions for part in parts]),
                          np.concatenate([part.returns for part in parts]), episodes,
                          float(sum(part.expert_completion * part.episodes for part in parts) / episodes))


def collect_demonstrations(env: TalentVecEnv, decisions: int, seed: int = 0, teacher=None) -> Demonstrations:
    """Play ``teacher`` (default nearest-feasible; see :func:`make_teacher`) on ``env`` until ``decisions``
    steps (design steps included) are recorded; only complete episodes are kept. In co-design the design
    step's ``y`` is uniform on [0, 1]^2."""
    rng = np.random.default_rng(seed)
    expert = teacher if teacher is not None else NearestTeacher()
    n_envs = env.num_envs
    steps: list[dict[str, np.ndarray]] = []
    actions = []
    open_rows: list[list[int]] = [[] for _ in range(n_envs)]  # each env's episode in flight: rows, rewards
    open_rewards: list[list[float]] = [[] for _ in range(n_envs)]
    kept, returns, completion = [], [], []
    obs = env.reset()
    recorded = 0
    while recorded < decisions:
        task = expert(env).astype(float)
        design = obs["first_decision"][:, 0] > 0
        task[design] = 0.0  # the design step's task part is the no-op
        action = np.column_stack([task, rng.uniform(0.0, 1.0, size=(n_envs, 2))])
        steps.append({key: np.array(value, copy=True) for key, value in obs.items()})
        actions.append(action)
        obs, reward, done, infos = env.step(action)
        for i in range(n_envs):
            open_rows[i].append(recorded + i)
            open_rewards[i].append(float(reward[i]))
        recorded += n_envs
        for i in np.flatnonzero(done):
            kept += open_rows[i]
            returns += np.cumsum(open_rewards[i][::-1])[::-1].tolist()  # gamma = 1
            open_rows[i], open_rewards[i] = [], []
            completion.append(float(infos[i]["completion_rate"]))
    if not kept:
        raise ValueError(f"{decisions} expert decisions completed no episode: ask for more")
    order = np.argsort(kept)
    kept = np.asarray(kept)[order]
    observations = {key: np.concatenate([step[key] for step in steps])[kept] for key in steps[0]}
    return Demonstrations(observations, np.concatenate(actions)[kept], np.asarray(returns)[order],
                          len(completion), float(np.mean(completion)))


def episode_minibatches(episode_ids: np.ndarray, batch_size: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Row indices in minibatches of about ``batch_size`` rows holding whole episodes, in random order (the
    policy encodes each instance once per minibatch, as in
    :class:`~codesign_core.policy.buffer.InstanceRolloutBuffer`)."""
    order = np.argsort(episode_ids, kind="stable")
    episodes = np.split(order, np.flatnonzero(np.diff(episode_ids[order])) + 1)
    batches, batch, size = [], [], 0
    for k in rng.permutation(len(episodes)):
        batch.append(episodes[k])
        size += episodes[k].size
        if size >= batch_size:
            batches.append(np.concatenate(batch))
            batch, size = [], 0
    if batch:
        batches.append(np.concatenate(batch))
    return batches


def clone_behaviour(policy, demonstrations: Demonstrations, epochs: int, batch_size: int, learning_rate: float,
                    value_coef: float = 0.5, max_grad_norm: float = 0.5, seed: int = 0) -> dict[str, float]:
    """Fit ``policy`` (a :class:`~codesign_core.policy.sb3_policy.TalentInfusedPolicy`) to the expert's task
    choices and returns; returns the last epoch's mean cross-entropy, task accuracy (share of task
    decisions where the policy's most likely task is the expert's) and value loss."""
    rng = np.random.default_rng(seed)
    parameters = [p for name, p in policy.net.named_parameters() if not name.startswith("talents.")]
    optimizer = torch.optim.Adam(parameters, lr=learning_rate)
    device = policy.device
    observations = {key: torch.as_tensor(value, device=device) for key, value in demonstrations.observations.items()}
    actions = torch.as_tensor(demonstrations.actions[:, 0], device=device).round().long()
    returns = torch.as_tensor(demonstrations.returns, dtype=torch.float32, device=device)
    episode_ids = demonstrations.observations["episode_id"][:, 0].astype(np.int64)
    policy.set_training_mode(True)
    result: dict[str, float] = {}
    for _ in range(epochs):
        sums = np.zeros(4)  # cross-entropy x tasks, correct tasks, task decisions, squared error x rows
        for rows in episode_minibatches(episode_ids, batch_size, rng):
            index = torch.as_tensor(rows, device=device)
            distribution, values = policy._distribution({key: value[index] for key, value in observations.items()})
            task = 1.0 - distribution.flag
            chosen = actions[index]
            log_prob = torch.where(task > 0, distribution.task.log_prob(chosen), torch.zeros_like(task))
            n_task = task.sum().clamp_min(1.0)
            cross_entropy = -(log_prob * task).sum() / n_task
            value_loss = torch.mean((values - returns[index]) ** 2)
            optimizer.zero_grad()
            (cross_entropy + value_coef * value_loss).backward()
            torch.nn.utils.clip_grad_norm_(parameters, max_grad_norm)
            optimizer.step()
            with torch.no_grad():
                correct = ((distribution.task.logits.argmax(dim=-1) == chosen).float() * task).sum()
            sums += [cross_entropy.item() * n_task.item(), correct.item(), task.sum().item(),
                     value_loss.item() * rows.size]
        result = {"cross_entropy": sums[0] / max(sums[2], 1.0), "task_accuracy": sums[1] / max(sums[2], 1.0),
                  "value_loss": sums[3] / len(demonstrations)}
    policy.set_training_mode(False)
    return result


def warm_start(policy, env: TalentVecEnv, decisions: int, epochs: int, batch_size: int, learning_rate: float,
               seed: int = 0, teacher: str = "nearest", ortools_solutions: int = 100) -> dict[str, float]:
    """Collect ``decisions`` of ``teacher``'s decisions on ``env`` and clone them into ``policy``; returns
    what :func:`clone_behaviour` returns plus the teacher, the demonstrations' size, the expert's mean
    completion, the wall seconds of collecting and of cloning and the process's CPU seconds (a record for
    ``imitation.json``)."""
    start, cpu_start = time.perf_counter(), time.process_time()
    demonstrations = collect_demonstrations(env, decisions, seed=seed,
                                            teacher=make_teacher(teacher, env.num_envs, ortools_solutions))
    collected = time.perf_counter()
    fit = clone_behaviour(policy, demonstrations, epochs, batch_size, learning_rate, seed=seed)
    return {"teacher": teacher, "decisions": len(demonstrations), "episodes": demonstrations.episodes,
            "expert_completion": demonstrations.expert_completion, "epochs": epochs, "learning_rate": learning_rate,
            **fit, "collect_s": collected - start, "wall_s": time.perf_counter() - start,
            "cpu_s": time.process_time() - cpu_start}
