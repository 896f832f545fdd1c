"""Talent-infused PPO training loop (paper sections 2.C and 4.B; docs/design.md §7).

Stable-Baselines3's own ``PPO.learn`` on the batched MRTA-Flood VecEnv (rollouts, then SB3's ``train()``
fed episode-grouped minibatches by :class:`~codesign_core.policy.buffer.InstanceRolloutBuffer`), extended
only through its callback interface: :class:`TrainingRecorder` writes one history row per update and the
checkpoints (:mod:`codesign_core.learning.checkpoint`), and restores a checkpoint's rollout state on resume.

* Co-design (``boundary`` given): every episode opens with a design step whose talents the talent
  network samples and the boundary decodes. Fixed talents (``pinned_talents``): the same policy and
  algorithm, talent network out of the loop (the paper's baselines).
* Checkpoints are ``state_dict``s (policy, optimizer, counters) written atomically every
  ``checkpoint_every`` updates and loaded with ``torch.load(weights_only=True)``. A run restarted on the
  same folder resumes from the latest checkpoint: its history is cut back to that update, so no update is
  duplicated or missing, and training continues until the requested budget.
* Resume is exact: a checkpoint also holds the rollout state (``"rollout"``: the VecEnv's whole state with
  the episodes in flight and the instance-seed stream, SB3's last observations, the torch / numpy /
  Python RNG states, SB3's counters), so the run resumed from the checkpoint of update k continues as the
  uninterrupted run would: the same history after k (but ``wall_s``) and bit-identical weights. This holds
  for the in-process env and for Ray rollout actors (``orchestration.ray_rollouts``), resumed with the same
  ``n_envs`` and rollout mode (in process, or Ray with as many actors). A checkpoint without a rollout state
  that fits (written before it existed, by an ``env_factory`` without ``get_state``, or with another
  ``n_envs`` / rollout mode) still resumes, not exactly: the weights, optimizer and counters are restored
  and the episodes in flight restart on new instances (a warning says so). Exactness also relies on the
  policy dropping its cached encodings when its weights change (``TalentInfusedPolicy._encode``).
"""

from __future__ import annotations

import json
import os
import socket
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from stable_baselines3.common.callbacks import BaseCallback

from codesign_core.config import TrainingConfig
from codesign_core.env.codesign_vec_env import TalentVecEnv
from codesign_core.env.core import EnvSpec
from codesign_core.env.instance import InstanceSpec
from codesign_core.io import atomic_write_bytes, atomic_write_text, read_table, write_table
from codesign_core.learning.checkpoint import (
    IMITATION_RECORD,
    PPO_CHECKPOINT,
    SELF_IMPROVEMENT_RECORD,
    TRAINING_STARTED,
    check_history_present,
    checkpoint_path,
    latest_checkpoint,
    load_checkpoint,
    prune_checkpoints,
    restore_rollout_state,
    save_checkpoint,
)
from codesign_core.talents.boundary import TalentBoundary
from codesign_core.vocabulary import talent_array

HISTORY_TABLE = "training_history"


def in_process_env(spec: EnvSpec, n_envs: int, boundary, pinned_talents, seed: int) -> TalentVecEnv:
    """The default rollout environment: the batched core in this process."""
    return TalentVecEnv(spec, n_envs, boundary=boundary, pinned_talents=pinned_talents, seed=seed)


def training_env_spec(settings: TrainingConfig) -> EnvSpec:
    """The environment a training plays: its scale and reward timing, the default rules."""
    return EnvSpec(InstanceSpec(settings.n_tasks, settings.n_uavs), reward_timing=settings.ppo.reward_timing)


#: parallel episodes of the behaviour-cloning demonstrations (cheap: the expert is a vectorized rule)
IMITATION_ENVS = 64


def imitation_warm_start(model, settings: TrainingConfig, boundary: TalentBoundary | None, pinned_talents,
                         seed: int, out_dir: Path) -> dict:
    """Clone the teacher (``settings.imitation.teacher``) into ``model.policy`` before PPO
    (:mod:`codesign_core.learning.imitation`) on instances of their own seed stream; the record goes to
    ``out_dir/imitation.json``."""
    from codesign_core.learning.imitation import warm_start

    stream = int(np.random.SeedSequence([seed, 0x1A17]).generate_state(1)[0])
    env = TalentVecEnv(training_env_spec(settings), IMITATION_ENVS, boundary=boundary, pinned_talents=pinned_talents,
                       seed=stream)
    imitation = settings.imitation
    record = warm_start(model.policy, env, imitation.decisions, imitation.epochs, settings.ppo.batch_size,
                        settings.warm_start_learning_rate, seed=stream, teacher=imitation.teacher,
                        ortools_solutions=imitation.ortools_solutions)
    atomic_write_text(out_dir / IMITATION_RECORD, json.dumps(record, indent=2) + "\n")
    return record


def make_model(settings: TrainingConfig, boundary: TalentBoundary | None, pinned_talents, env_seed: int,
               seed: int = 0, env_factory=in_process_env):
    """The PPO model (policy, algorithm, VecEnv) for co-design or fixed talents.

    ``env_factory(spec, n_envs, boundary, pinned_talents, seed)`` builds the rollout VecEnv (default: in
    process; the orchestration layer offers Ray actors, ``orchestration.ray_rollouts``). The network lives on
    ``settings.execution.device`` (:func:`codesign_core.policy.device.resolve_device`); the environment stays in NumPy.
    """
    from stable_baselines3 import PPO

    from codesign_core.policy.buffer import InstanceRolloutBuffer
    from codesign_core.policy.device import resolve_device
    from codesign_core.policy.network import PolicyConfig
    from codesign_core.policy.sb3_policy import TalentInfusedPolicy

    ppo = settings.ppo
    env = env_factory(training_env_spec(settings), ppo.n_envs, boundary, pinned_talents, env_seed)
    policy_kwargs = {"policy_config": PolicyConfig.from_network(settings.network), "codesign": boundary is not None,
                     "talent_log_prob_every_decision": ppo.talent_log_prob_every_decision}
    return PPO(
        TalentInfusedPolicy, env, learning_rate=ppo.learning_rate, n_steps=ppo.n_steps, batch_size=ppo.batch_size,
        n_epochs=ppo.n_epochs, gamma=ppo.gamma, gae_lambda=ppo.gae_lambda, clip_range=ppo.clip_range,
        target_kl=ppo.target_kl, ent_coef=ppo.ent_coef, vf_coef=ppo.vf_coef, max_grad_norm=ppo.max_grad_norm,
        seed=seed, policy_kwargs=policy_kwargs, rollout_buffer_class=InstanceRolloutBuffer, verbose=0,
        device=resolve_device(settings.execution.device),
    )


class TrainingRecorder(BaseCallback):
    """SB3 callback that turns PPO updates into this project's records: one history row per update
    (episodes finished during its rollout, their mean reward and completion, the talents, PPO's losses, wall
    seconds), TensorBoard scalars, and a checkpoint every ``checkpoint_every`` updates and at the end.

    SB3 calls ``_on_rollout_start`` after each ``train()`` except the last, and ``_on_training_end`` after
    that one, so an update is recorded there, with the losses ``train()`` logged and the rollout state the
    next update starts from. ``resume_state`` (a loaded checkpoint) is restored at ``_on_training_start``,
    after SB3 has reset the env.
    """

    def __init__(self, out_dir: Path, settings: TrainingConfig, boundary: TalentBoundary | None, pinned_talents,
                 history: pd.DataFrame, updates: int, resume_state: dict | None = None, resume_name: str = "",
                 on_update: Callable[[dict], None] | None = None):
        super().__init__()
        self.out_dir, self.settings = Path(out_dir), settings
        self.boundary, self.pinned_talents = boundary, pinned_talents
        self.rows = history.to_dict("records")
        self.updates = updates
        self.resume_state, self.resume_name = resume_state, resume_name
        self.on_update = on_update
        self.talents_meta = {"codesign": boundary is not None,
                             "pinned_talents": [float(x) for x in pinned_talents] if pinned_talents is not None else [],
                             "boundary": boundary.to_dict() if boundary is not None else {}}
        self.start = time.perf_counter() - (float(history["wall_s"].iloc[-1]) if len(history) else 0.0)
        # the process's CPU seconds (all its threads): the training's core-seconds where it has a process of its
        # own (the Ray and processes executors); a history from before this column resumes from its wall time
        earlier_cpu = history["cpu_s"].iloc[-1] if len(history) and "cpu_s" in history else np.nan
        self.cpu_start = time.process_time() - (float(earlier_cpu) if np.isfinite(earlier_cpu) else
                                                float(history["wall_s"].iloc[-1]) if len(history) else 0.0)
        self.completion: list[float] = []
        self.reward: list[float] = []
        self.rollout_pending = False
        self.updates_this_call = 0

    @property
    def history_path(self) -> Path:
        return self.out_dir / "training_history.parquet"

    def _on_training_start(self) -> None:
        if self.resume_state is not None and not restore_rollout_state(self.model, self.resume_state.get("rollout")):
            warnings.warn(f"{self.resume_name} holds no rollout state that fits this run: resuming with the episodes "
                          "in flight restarted on new instances (not exactly as the uninterrupted run)", stacklevel=2)

    def _on_step(self) -> bool:
        for done, info in zip(self.locals["dones"], self.locals["infos"]):
            if done and "completion_rate" in info:
                self.completion.append(info["completion_rate"])
                self.reward.append(info["episode"]["r"])
        return True

    def _on_rollout_start(self) -> None:
        if self.rollout_pending:
            self._record_update()

    def _on_rollout_end(self) -> None:
        self.rollout_pending = True

    def _on_training_end(self) -> None:
        if self.rollout_pending:
            self._record_update()
        if self.updates_this_call:  # a finished training resumed with nothing to do is left untouched
            write_table(pd.DataFrame(self.rows), self.history_path, HISTORY_TABLE)

    def _record_update(self) -> None:
        model, settings = self.model, self.settings
        self.rollout_pending = False
        self.updates += 1
        self.updates_this_call += 1
        n = len(self.completion)
        logged = model.logger.name_to_value
        row = {
            "update": self.updates, "decisions": int(model.num_timesteps), "episodes": n,
            "mean_reward": float(np.mean(self.reward)) if n else float("nan"),
            "completion_rate": float(np.mean(self.completion)) if n else float("nan"),
            **_talent_columns(model, self.boundary, self.pinned_talents),
            "policy_loss": float(logged.get("train/policy_gradient_loss", np.nan)),
            "value_loss": float(logged.get("train/value_loss", np.nan)),
            "entropy_loss": float(logged.get("train/entropy_loss", np.nan)),
            "approx_kl": float(logged.get("train/approx_kl", np.nan)),
            "wall_s": time.perf_counter() - self.start,
            "cpu_s": time.process_time() - self.cpu_start,
        }
        self.completion, self.reward = [], []
        self.rows.append(row)
        for key in ("mean_reward", "completion_rate", "talent_range_km", "talent_speed_kmh", "talent_capacity"):
            model.logger.record(f"codesign/{key}", row[key])
        model.logger.dump(model.num_timesteps)
        if (self.updates % settings.execution.checkpoint_every == 0
                or model.num_timesteps >= settings.ppo.total_decisions):
            # history first, then the checkpoint: a crash in between re-runs this update, never skips it
            write_table(pd.DataFrame(self.rows), self.history_path, HISTORY_TABLE)
            save_checkpoint(checkpoint_path(self.out_dir, self.updates), model, self.updates, settings,
                            self.talents_meta)
            prune_checkpoints(self.out_dir, settings.execution.keep_checkpoints)
        if self.on_update is not None:
            self.on_update(row)


def train(
    settings: TrainingConfig,
    out_dir: Path,
    boundary: TalentBoundary | None = None,
    pinned_talents=None,
    seed: int = 0,
    on_update: Callable[[dict], None] | None = None,
    env_factory=in_process_env,
    on_round: Callable[[dict], None] | None = None,
) -> pd.DataFrame:
    """Train (or resume) into ``out_dir``; returns the training history (one row per update).
    ``on_update`` gets each PPO update's history row, ``on_round`` each self-improvement round's record."""
    from stable_baselines3.common.logger import configure

    if (boundary is None) == (pinned_talents is None):
        raise ValueError("give exactly one of boundary (co-design) or pinned_talents (fixed talents)")
    rounds = settings.self_improvement
    if (boundary is not None and rounds.rounds and rounds.talent_candidates and rounds.front_candidates
            and not boundary.capacity_envelope):
        raise ValueError("self_improvement.front_candidates needs a front-envelope boundary (capacity_model: "
                         "front_envelope): the talent search flies the envelope's Pareto designs")
    torch.set_num_threads(1)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)  # from the start: `codesign progress` sees a training in its warm start
    atomic_write_text(out_dir / TRAINING_STARTED, json.dumps(
        {"pid": os.getpid(), "host": socket.gethostname(), "since": time.time()}) + "\n")
    checkpoint = latest_checkpoint(out_dir)
    history, updates, state = pd.DataFrame(), 0, None
    if checkpoint is not None:
        state = load_checkpoint(checkpoint)
        updates = int(state["updates"])
        check_history_present(out_dir)
        history = read_table(out_dir / "training_history.parquet", HISTORY_TABLE)
        history = history[history["update"] <= updates].reset_index(drop=True)
    # a checkpoint's rollout state, where it has one, then replaces the env's state (TrainingRecorder)
    env_seed = int(np.random.SeedSequence([seed, updates]).generate_state(1)[0])
    model = make_model(settings, boundary, pinned_talents, env_seed, seed, env_factory)
    if state is not None:
        model.policy.load_state_dict(state["policy"])
        model.policy.optimizer.load_state_dict(state["optimizer"])
        model.num_timesteps = int(state["num_timesteps"])
    elif settings.imitation.decisions > 0:  # a fresh training: the warm start, then PPO
        imitation_warm_start(model, settings, boundary, pinned_talents, seed, out_dir)
    model.set_logger(configure(str(out_dir / "tensorboard"), ["tensorboard"]))
    recorder = TrainingRecorder(out_dir, settings, boundary, pinned_talents, history, updates, state,
                                checkpoint.name if checkpoint is not None else "", on_update)
    # without reset, SB3 counts total_timesteps from num_timesteps on: ask for what is left of the budget
    remaining = max(0, int(settings.ppo.total_decisions) - int(model.num_timesteps))
    model.learn(remaining, callback=recorder, log_interval=None, reset_num_timesteps=False)
    if rounds.rounds > 0:
        self_improve(model, settings, boundary, pinned_talents, seed, out_dir, recorder.updates,
                     recorder.talents_meta, state, on_round)
    return pd.DataFrame(recorder.rows)


def self_improve(model, settings: TrainingConfig, boundary: TalentBoundary | None, pinned_talents, seed: int,
                 out_dir: Path, updates: int, talents_meta: dict, state: dict | None,
                 on_round: Callable[[dict], None] | None = None) -> None:
    """The rounds of ``settings.self_improvement.rounds`` still to do after PPO
    (:mod:`codesign_core.learning.self_improvement`), on the team the policy flies.

    Each round rewrites the final checkpoint (``update_<updates>.pt``, atomically) with the improved weights
    and the rounds' records (``self_improvement``), then ``out_dir/self_improvement.json``: a rerun resumes
    after the last finished round, and a finished one does nothing. Before the first round, the PPO
    checkpoint is copied to ``checkpoints/before_self_improvement.pt`` (never resumed from: an ablation
    continues it)."""
    from codesign_core.learning.self_improvement import self_improvement_round

    records = list(state.get("self_improvement", [])) if state is not None and updates == int(state["updates"]) \
        else []
    if len(records) >= settings.self_improvement.rounds:
        return
    talents = flown_talents(model, boundary, pinned_talents)
    spec = training_env_spec(settings)
    final = checkpoint_path(out_dir, updates)
    if not records and final.is_file():  # keep PPO's own result: ablations continue it (continue_training)
        atomic_write_bytes(final.parent / PPO_CHECKPOINT, final.read_bytes())
    for round_index in range(len(records), settings.self_improvement.rounds):
        records.append(self_improvement_round(model.policy, spec, talents, round_index, settings, seed=seed,
                                              boundary=boundary, folder=out_dir))
        talents = flown_talents(model, boundary, pinned_talents)  # a talent search may have moved the team
        save_checkpoint(checkpoint_path(out_dir, updates), model, updates, settings,
                        {**talents_meta, "self_improvement": records})
        atomic_write_text(out_dir / SELF_IMPROVEMENT_RECORD, json.dumps(records, indent=2) + "\n")
        if on_round is not None:
            on_round(records[-1])


def flown_talents(model, boundary: TalentBoundary | None, pinned_talents) -> np.ndarray:
    """The team (3,) = (R km, v km/h, C) the current policy flies: the talent network's mean decoded by the
    boundary in co-design, the pinned talents otherwise."""
    if boundary is None:
        return np.asarray(pinned_talents, dtype=float)
    y = model.policy.learned_talents_y().detach().cpu().numpy()
    return talent_array(boundary.decode(y[None, :]))[0]


def _talent_columns(model, boundary: TalentBoundary | None, pinned_talents) -> dict:
    """Decoded talent mean and the Gaussian std (in the normalized y space) of the current policy."""
    r, v, c = (float(x) for x in flown_talents(model, boundary, pinned_talents))
    if boundary is None:
        return {"talent_range_km": r, "talent_speed_kmh": v, "talent_capacity": c,
                "talent_y1": np.nan, "talent_y2": np.nan, "talent_std_y1": 0.0, "talent_std_y2": 0.0}
    y = model.policy.learned_talents_y().detach().cpu().numpy()
    std = model.policy.net.talents.log_std.detach().exp().cpu().numpy()
    return {"talent_range_km": r, "talent_speed_kmh": v, "talent_capacity": c, "talent_y1": float(y[0]),
            "talent_y2": float(y[1]), "talent_std_y1": float(std[0]), "talent_std_y2": float(std[1])}
