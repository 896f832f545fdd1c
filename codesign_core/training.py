"""Talent-infused PPO training loop (paper sections 2.C and 4.B; docs/design.md §7).

One readable loop over Stable-Baselines3's PPO pieces: collect a rollout on the batched MRTA-Flood
VecEnv, run PPO's update (SB3's own ``train()``, fed episode-grouped minibatches by
:class:`~codesign_core.policy.buffer.InstanceRolloutBuffer`), record one history row, checkpoint.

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
  for the in-process env and for Ray rollout actors (``flows.ray_rollouts``), resumed with the same
  ``n_envs`` and rollout mode (in process, or Ray with as many actors). A checkpoint without a rollout state
  that fits (written before it existed, by an ``env_factory`` without ``get_state``, or with another
  ``n_envs`` / rollout mode) still resumes, not exactly: the weights, optimizer and counters are restored
  and the episodes in flight restart on new instances (a warning says so). Exactness also relies on the
  policy dropping its cached encodings when its weights change (``TalentInfusedPolicy._encode``).
"""

from __future__ import annotations

import io
import json
import re
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from codesign_core.boundary import TalentBoundary
from codesign_core.config import TrainingConfig
from codesign_core.env.codesign_vec_env import TalentVecEnv
from codesign_core.env.core import EnvSpec
from codesign_core.env.instance import InstanceSpec
from codesign_core.io import atomic_write_bytes, atomic_write_text, read_table, write_table
from codesign_core.vocabulary import talent_array

CHECKPOINT_PATTERN = re.compile(r"update_(\d{6})\.pt$")
HISTORY_TABLE = "training_history"


class EpisodeStats:
    """Collects finished episodes' completion rates and talents from a VecEnv's infos (SB3 callback)."""

    def __init__(self):
        from stable_baselines3.common.callbacks import BaseCallback

        stats = self

        class _Callback(BaseCallback):
            def _on_step(self) -> bool:
                for done, info in zip(self.locals["dones"], self.locals["infos"]):
                    if done and "completion_rate" in info:
                        stats.completion.append(info["completion_rate"])
                        stats.reward.append(info["episode"]["r"])
                return True

        self.callback = _Callback()
        self.completion: list[float] = []
        self.reward: list[float] = []

    def pop(self) -> tuple[int, float, float]:
        n = len(self.completion)
        out = (n, float(np.mean(self.reward)) if n else float("nan"), float(np.mean(self.completion)) if n else float("nan"))
        self.completion, self.reward = [], []
        return out


def latest_checkpoint(folder: Path) -> Path | None:
    """The checkpoint with the highest update number in ``folder/checkpoints``, or None."""
    folder = Path(folder) / "checkpoints"
    if not folder.is_dir():
        return None
    found = sorted((int(m[1]), p) for p in folder.iterdir() if (m := CHECKPOINT_PATTERN.search(p.name)))
    return found[-1][1] if found else None


def load_checkpoint(path: Path) -> dict:
    """Load a checkpoint safely and check its layout; anything else raises ``CorruptFileError``.

    See :func:`codesign_core.checkpoint.read_checkpoint`: a regular file of at most 1 GiB (packed and
    unpacked: no zip bomb), ``torch.load(weights_only=True)``, every field a resume or an evaluation reads
    present and valid (finite weights, talents within the limits), and the training folder's history
    readable.
    """
    from codesign_core.checkpoint import read_checkpoint

    return read_checkpoint(Path(path))


def _save_checkpoint(path: Path, model, updates: int, settings: TrainingConfig, talents_meta: dict) -> None:
    buffer = io.BytesIO()
    torch.save({
        "kind": "codesign_checkpoint",
        "updates": updates,
        "num_timesteps": int(model.num_timesteps),
        "policy": model.policy.state_dict(),
        "optimizer": model.policy.optimizer.state_dict(),
        "settings": settings.model_dump(mode="json"),
        "rollout": _rollout_state(model),
        **talents_meta,
    }, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def _to_saved(value):
    """numpy arrays -> tensors and numpy scalars -> Python scalars, recursively (``weights_only`` loads them)."""
    if isinstance(value, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(value).copy())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {key: _to_saved(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_saved(item) for item in value]
    return value


def _from_saved(value):
    """The inverse of :func:`_to_saved` (tensors -> numpy arrays; lists stay lists)."""
    if isinstance(value, torch.Tensor):
        return value.numpy()
    if isinstance(value, dict):
        return {key: _from_saved(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_from_saved(item) for item in value]
    return value


def _rollout_state(model) -> dict:
    """What the next rollout depends on besides the weights: the env, SB3's last observations, the RNGs
    (SB3 samples actions with torch's global RNG, the episode-grouped buffer shuffles with numpy's), counters."""
    import random

    get_state = getattr(model.env, "get_state", None)
    numpy_rng = np.random.get_state(legacy=False)
    python_rng = random.getstate()
    return {
        "env": _to_saved(get_state()) if callable(get_state) else None,
        "last_obs": _to_saved(model._last_obs),
        "last_episode_starts": _to_saved(np.asarray(model._last_episode_starts, dtype=bool)),
        "torch_rng": torch.get_rng_state(),
        "numpy_rng": {**numpy_rng, "state": {"key": [int(x) for x in numpy_rng["state"]["key"]],
                                             "pos": int(numpy_rng["state"]["pos"])}},
        "python_rng": [python_rng[0], list(python_rng[1]), python_rng[2]],
        "n_updates": int(model._n_updates),
        "ep_info_buffer": [_to_saved(dict(info)) for info in (model.ep_info_buffer or [])],
    }


def _restore_rollout_state(model, saved) -> bool:
    """Restore :func:`_rollout_state` after ``_setup_learn``; False (nothing restored, the episodes restart)
    where it is missing, malformed or does not fit this env."""
    import random

    set_state = getattr(model.env, "set_state", None)
    if not isinstance(saved, dict) or saved.get("env") is None or not callable(set_state):
        return False
    try:  # decode and check everything before anything changes
        torch_rng = saved["torch_rng"]
        if (not isinstance(torch_rng, torch.Tensor) or torch_rng.dtype != torch.uint8
                or torch_rng.shape != torch.get_rng_state().shape):
            raise TypeError("torch_rng")
        numpy_rng = dict(saved["numpy_rng"])
        numpy_rng["state"] = {"key": np.array(numpy_rng["state"]["key"], dtype=np.uint32),
                              "pos": int(numpy_rng["state"]["pos"])}
        np.random.RandomState().set_state(numpy_rng)  # raises if it is not an MT19937 state
        version, internal, gauss = saved["python_rng"]
        python_rng = (version, tuple(internal), gauss)
        random.Random().setstate(python_rng)
        n_updates = int(saved["n_updates"])
        episodes = [dict(info) for info in saved["ep_info_buffer"]]
        last_obs = _from_saved(saved["last_obs"])
        starts = _from_saved(saved["last_episode_starts"])
        n_envs, spaces = model.env.num_envs, model.observation_space.spaces
        if (not isinstance(last_obs, dict) or last_obs.keys() != spaces.keys()
                or any(np.shape(last_obs[key]) != (n_envs, *space.shape) for key, space in spaces.items())
                or np.shape(starts) != (n_envs,)):
            raise ValueError("last observations")
        set_state(_from_saved(saved["env"]))  # checks before it changes anything
    except (KeyError, TypeError, ValueError, AttributeError, RuntimeError, OverflowError):
        return False
    torch.set_rng_state(torch_rng)
    np.random.set_state(numpy_rng)
    random.setstate(python_rng)
    model._n_updates = n_updates
    model.ep_info_buffer.clear()
    model.ep_info_buffer.extend(episodes)
    model._last_obs = last_obs
    model._last_episode_starts = starts
    return True


def _prune_checkpoints(folder: Path, keep: int) -> None:
    found = sorted((int(m[1]), p) for p in folder.iterdir() if (m := CHECKPOINT_PATTERN.search(p.name)))
    for _, path in found[:-keep]:
        path.unlink(missing_ok=True)


def in_process_env(spec: EnvSpec, n_envs: int, boundary, pinned_talents, seed: int) -> TalentVecEnv:
    """The default rollout environment: the batched core in this process."""
    return TalentVecEnv(spec, n_envs, boundary=boundary, pinned_talents=pinned_talents, seed=seed)


def training_env_spec(settings: TrainingConfig) -> EnvSpec:
    """The environment a training plays: its scale and reward timing, the default rules."""
    return EnvSpec(InstanceSpec(settings.n_tasks, settings.n_uavs), reward_timing=settings.reward_timing)


#: parallel episodes of the behaviour-cloning demonstrations (cheap: the expert is a vectorized rule)
IMITATION_ENVS = 64


def imitation_warm_start(model, settings: TrainingConfig, boundary: TalentBoundary | None, pinned_talents,
                         seed: int, out_dir: Path) -> dict:
    """Clone nearest-feasible into ``model.policy`` before PPO (:mod:`codesign_core.imitation`) on
    instances of their own seed stream; the record goes to ``out_dir/imitation.json``."""
    from codesign_core.imitation import warm_start

    stream = int(np.random.SeedSequence([seed, 0x1A17]).generate_state(1)[0])
    env = TalentVecEnv(training_env_spec(settings), IMITATION_ENVS, boundary=boundary, pinned_talents=pinned_talents,
                       seed=stream)
    record = warm_start(model.policy, env, settings.imitation_decisions, settings.imitation_epochs,
                        settings.batch_size, settings.learning_rate, seed=stream)
    atomic_write_text(out_dir / "imitation.json", json.dumps(record, indent=2) + "\n")
    return record


def make_model(settings: TrainingConfig, boundary: TalentBoundary | None, pinned_talents, env_seed: int,
               seed: int = 0, env_factory=in_process_env):
    """The PPO model (policy, algorithm, VecEnv) for co-design or fixed talents.

    ``env_factory(spec, n_envs, boundary, pinned_talents, seed)`` builds the rollout VecEnv (default: in
    process; the orchestration layer offers Ray actors, ``flows.ray_rollouts``).
    """
    from stable_baselines3 import PPO

    from codesign_core.policy.buffer import InstanceRolloutBuffer
    from codesign_core.policy.sb3_policy import TalentInfusedPolicy

    env = env_factory(training_env_spec(settings), settings.n_envs, boundary, pinned_talents, env_seed)
    policy_kwargs = {"policy_config": settings.policy_config(), "codesign": boundary is not None,
                     "talent_log_prob_every_decision": settings.talent_log_prob_every_decision}
    return PPO(
        TalentInfusedPolicy, env, learning_rate=settings.learning_rate, n_steps=settings.n_steps,
        batch_size=settings.batch_size, n_epochs=settings.n_epochs, gamma=settings.gamma,
        gae_lambda=settings.gae_lambda, clip_range=settings.clip_range, ent_coef=settings.ent_coef,
        vf_coef=settings.vf_coef, max_grad_norm=settings.max_grad_norm, seed=seed,
        policy_kwargs=policy_kwargs, rollout_buffer_class=InstanceRolloutBuffer, verbose=0, device="cpu",
    )


def train(
    settings: TrainingConfig,
    out_dir: Path,
    boundary: TalentBoundary | None = None,
    pinned_talents=None,
    seed: int = 0,
    on_update: Callable[[dict], None] | None = None,
    env_factory=in_process_env,
) -> pd.DataFrame:
    """Train (or resume) into ``out_dir``; returns the training history (one row per update)."""
    from stable_baselines3.common.logger import configure

    if (boundary is None) == (pinned_talents is None):
        raise ValueError("give exactly one of boundary (co-design) or pinned_talents (fixed talents)")
    torch.set_num_threads(1)
    out_dir = Path(out_dir)
    history_path = out_dir / "training_history.parquet"
    checkpoint = latest_checkpoint(out_dir)
    history = pd.DataFrame()
    updates = 0
    state = None
    if checkpoint is not None:
        state = load_checkpoint(checkpoint)
        updates = int(state["updates"])
        if history_path.exists():
            history = read_table(history_path, HISTORY_TABLE)
            history = history[history["update"] <= updates].reset_index(drop=True)
    # a checkpoint's rollout state, where it has one, then replaces the env's state (after _setup_learn)
    env_seed = int(np.random.SeedSequence([seed, updates]).generate_state(1)[0])
    model = make_model(settings, boundary, pinned_talents, env_seed, seed, env_factory)
    if state is not None:
        model.policy.load_state_dict(state["policy"])
        model.policy.optimizer.load_state_dict(state["optimizer"])
        model.num_timesteps = int(state["num_timesteps"])
    elif settings.imitation_decisions > 0:  # a fresh training: the warm start, then PPO
        imitation_warm_start(model, settings, boundary, pinned_talents, seed, out_dir)
    model.set_logger(configure(str(out_dir / "tensorboard"), ["tensorboard"]))
    stats = EpisodeStats()
    total = int(settings.total_decisions)
    _, callback = model._setup_learn(total, callback=stats.callback, reset_num_timesteps=False)
    if state is not None and not _restore_rollout_state(model, state.get("rollout")):
        warnings.warn(f"{checkpoint.name} holds no rollout state that fits this run: resuming with the episodes "
                      "in flight restarted on new instances (not exactly as the uninterrupted run)", stacklevel=2)
    callback.on_training_start(locals(), globals())
    talents_meta = {"codesign": boundary is not None,
                    "pinned_talents": [float(x) for x in pinned_talents] if pinned_talents is not None else [],
                    "boundary": boundary.to_dict() if boundary is not None else {}}
    start = time.perf_counter() - (float(history["wall_s"].iloc[-1]) if len(history) else 0.0)
    rows = history.to_dict("records")
    while model.num_timesteps < total:
        model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=settings.n_steps)
        model._update_current_progress_remaining(model.num_timesteps, total)
        model.train()
        updates += 1
        episodes, mean_reward, completion = stats.pop()
        logged = model.logger.name_to_value
        row = {
            "update": updates, "decisions": int(model.num_timesteps), "episodes": episodes,
            "mean_reward": mean_reward, "completion_rate": completion,
            **_talent_columns(model, boundary, pinned_talents),
            "policy_loss": float(logged.get("train/policy_gradient_loss", np.nan)),
            "value_loss": float(logged.get("train/value_loss", np.nan)),
            "entropy_loss": float(logged.get("train/entropy_loss", np.nan)),
            "approx_kl": float(logged.get("train/approx_kl", np.nan)),
            "wall_s": time.perf_counter() - start,
        }
        rows.append(row)
        for key in ("mean_reward", "completion_rate", "talent_range_km", "talent_speed_kmh", "talent_capacity"):
            model.logger.record(f"codesign/{key}", row[key])
        model.logger.dump(model.num_timesteps)
        if updates % settings.checkpoint_every == 0 or model.num_timesteps >= total:
            # history first, then the checkpoint: a crash in between re-runs this update, never skips it
            write_table(pd.DataFrame(rows), history_path, HISTORY_TABLE)
            _save_checkpoint(out_dir / "checkpoints" / f"update_{updates:06d}.pt", model, updates, settings,
                             talents_meta)
            _prune_checkpoints(out_dir / "checkpoints", settings.keep_checkpoints)
        if on_update is not None:
            on_update(row)
    callback.on_training_end()
    history = pd.DataFrame(rows)
    write_table(history, history_path, HISTORY_TABLE)
    return history


def _talent_columns(model, boundary: TalentBoundary | None, pinned_talents) -> dict:
    """Decoded talent mean and the Gaussian std (in the normalized y space) of the current policy."""
    if boundary is None:
        r, v, c = (float(x) for x in pinned_talents)
        return {"talent_range_km": r, "talent_speed_kmh": v, "talent_capacity": c,
                "talent_y1": np.nan, "talent_y2": np.nan, "talent_std_y1": 0.0, "talent_std_y2": 0.0}
    y = model.policy.learned_talents_y().numpy()
    std = model.policy.net.talents.log_std.detach().exp().numpy()
    r, v, c = (float(x) for x in talent_array(boundary.decode(y[None, :]))[0])
    return {"talent_range_km": r, "talent_speed_kmh": v, "talent_capacity": c, "talent_y1": float(y[0]),
            "talent_y2": float(y[1]), "talent_std_y1": float(std[0]), "talent_std_y2": float(std[1])}
