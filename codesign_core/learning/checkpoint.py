"""Training checkpoints: where they are, writing them, reading them safely, pruning, resume rules.

A training folder keeps its checkpoints in ``FOLDER/checkpoints/update_NNNNNN.pt`` (:func:`latest_checkpoint`
finds the newest). A checkpoint is what :func:`save_checkpoint` writes: a ``torch.save`` zip of a dict with
``kind = "codesign_checkpoint"``, ``updates`` and ``num_timesteps`` (whole numbers >= 0), ``policy`` and
``optimizer`` (state dicts; every floating-point weight finite), ``settings`` (a valid
:class:`~codesign_core.config.TrainingConfig`), ``codesign`` (bool) and either ``boundary`` (a valid talent
boundary, co-design) or ``pinned_talents`` (three talents within :func:`codesign_core.limits.check_talents`'
limits, fixed-talent), and ``rollout`` (:func:`rollout_state`: what makes a resume exact). Other keys are
ignored. Anything else raises :class:`CorruptFileError` naming the file and the field, so a resume or an
evaluation never starts on a file that would fail half-way. :func:`check_resumable` says whether a folder's
checkpoint may be continued with other settings.
"""

from __future__ import annotations

import io
import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from codesign_core.errors import InputError
from codesign_core.io import CorruptFileError, atomic_write_bytes, read_table, safe_torch_load
from codesign_core.limits import check_talents

CHECKPOINT_KIND = "codesign_checkpoint"
CHECKPOINT_PATTERN = re.compile(r"update_(\d{6})\.pt$")
#: training settings a resumed run must share with its checkpoint (the problem it learns and its network's shape;
#: dotted inside the training section)
RESUME_FIXED_SETTINGS: tuple[str, ...] = ("n_tasks", "n_uavs", "network.width", "network.moments", "network.hops",
                                          "network.encoder_layers", "network.decision_features",
                                          "network.peer_arrival_feature", "network.task_density_feature",
                                          "network.peer_race_summary")
#: columns a training history must have for a resume (it is cut back to the checkpoint's update)
HISTORY_COLUMNS: tuple[str, ...] = ("update", "decisions", "wall_s")
#: the measured entries of a training's history rows and records (seconds): they differ between two runs of the
#: same seed, everything else is reproduced bit for bit
MEASURED_KEYS: tuple[str, ...] = ("wall_s", "cpu_s", "collect_s", "search_s", "search_cpu_s", "planner_s")


def checkpoint_path(folder: Path, updates: int) -> Path:
    """Where the checkpoint after ``updates`` PPO updates of training folder ``folder`` lives."""
    return Path(folder) / "checkpoints" / f"update_{updates:06d}.pt"


#: the final PPO checkpoint as it was before self-improvement rewrote it (never resumed from; see
#: :func:`codesign_core.learning.training.self_improve`)
PPO_CHECKPOINT = "before_self_improvement.pt"
#: a training folder's record of its self-improvement rounds (one dict per round)
SELF_IMPROVEMENT_RECORD = "self_improvement.json"
#: a training folder's record of its imitation warm start (the teacher, its decisions, the cloning's fit)
IMITATION_RECORD = "imitation.json"
#: who trains a training folder: the process id, host and start (Unix seconds) of the training that last started
#: or resumed there (written as it starts; ``codesign progress`` tells a running training from a waiting one by it)
TRAINING_STARTED = "training_started.json"


def ppo_checkpoint(folder: Path) -> Path | None:
    """The copy of the final PPO checkpoint a self-improved training keeps, or None."""
    path = Path(folder) / "checkpoints" / PPO_CHECKPOINT
    return path if path.is_file() else None


def latest_checkpoint(folder: Path) -> Path | None:
    """The checkpoint with the highest update number in ``folder/checkpoints``, or None."""
    folder = Path(folder) / "checkpoints"
    if not folder.is_dir():
        return None
    found = sorted((int(m[1]), p) for p in folder.iterdir() if (m := CHECKPOINT_PATTERN.search(p.name)))
    return found[-1][1] if found else None


def load_checkpoint(path: Path) -> dict:
    """Load and check a checkpoint (see the module docstring); ``CorruptFileError`` if it is not one.

    The file is read with :func:`codesign_core.io.safe_torch_load` (regular file, at most 1 GiB packed and
    unpacked, no zip bomb, ``weights_only=True``). A checkpoint of a training folder
    (``FOLDER/checkpoints/update_N.pt``) also has that folder's ``training_history.parquet``, if present,
    checked: a resume reads both.
    """
    path = Path(path)
    data = safe_torch_load(path)
    if not isinstance(data, dict) or data.get("kind") != CHECKPOINT_KIND:
        raise CorruptFileError(f"{path} is not a codesign checkpoint")
    try:
        _check_layout(data)
    except (ValueError, TypeError) as exc:
        raise CorruptFileError(f"{path} is not a usable codesign checkpoint: {exc}") from None
    if path.parent.name == "checkpoints":
        _check_history(path.parent.parent / "training_history.parquet")
    return data


def _whole(data: Mapping, key: str) -> None:
    value = data.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"'{key}' must be a whole number >= 0, got {value!r}")


def _state_dict(data: Mapping, key: str) -> None:
    import torch

    state = data.get(key)
    if not isinstance(state, Mapping) or (key == "policy" and not state):
        raise ValueError(f"'{key}' must be a non-empty state dict" if key == "policy"
                         else f"'{key}' must be a state dict")
    stack = [(key, state)]
    while stack:
        where, value = stack.pop()
        if isinstance(value, torch.Tensor):
            if value.is_floating_point() and not bool(torch.isfinite(value).all()):
                raise ValueError(f"'{where}' holds NaN or infinite values")
        elif isinstance(value, Mapping):
            stack.extend((f"{where}.{k}", v) for k, v in value.items())
        elif isinstance(value, (list, tuple)):
            stack.extend((f"{where}[{i}]", v) for i, v in enumerate(value))


def _check_layout(data: dict) -> None:
    from pydantic import ValidationError

    from codesign_core.config import TrainingConfig, format_validation_error
    from codesign_core.talents.boundary import TalentBoundary

    missing = [key for key in ("updates", "num_timesteps", "policy", "optimizer", "settings", "codesign")
               if key not in data]
    if missing:
        raise ValueError(f"missing {', '.join(repr(key) for key in missing)}")
    _whole(data, "updates")
    _whole(data, "num_timesteps")
    _state_dict(data, "policy")
    _state_dict(data, "optimizer")
    if not isinstance(data["settings"], Mapping):
        raise TypeError("'settings' must be a mapping of training settings")
    try:
        TrainingConfig.model_validate(dict(data["settings"]))
    except ValidationError as exc:
        raise ValueError("'settings': "
                         + format_validation_error(exc).removeprefix("invalid configuration: ")) from None
    if not isinstance(data["codesign"], bool):
        raise TypeError(f"'codesign' must be true or false, got {data['codesign']!r}")
    if data["codesign"]:
        boundary = data.get("boundary")
        if not isinstance(boundary, Mapping):
            raise ValueError("a co-design checkpoint needs its 'boundary'")
        try:
            TalentBoundary.from_dict(boundary)
        except CorruptFileError as exc:
            raise ValueError(f"'boundary': {exc}") from None
    else:
        talents = data.get("pinned_talents")
        if not isinstance(talents, (list, tuple)) or len(talents) != 3:
            raise ValueError(f"a fixed-talent checkpoint needs 'pinned_talents' (three numbers), got {talents!r}")
        try:
            check_talents([float(x) for x in talents])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"'pinned_talents': {exc}") from None


def check_history_present(folder: Path) -> None:
    """Refuse (:class:`CorruptFileError`) a training folder with checkpoints but no ``training_history.parquet``:
    a training writes its history before each checkpoint, so the history was removed and a resume cannot
    continue it."""
    if latest_checkpoint(folder) is not None and not (Path(folder) / "training_history.parquet").is_file():
        raise CorruptFileError(f"{folder} holds checkpoints but no training_history.parquet (removed?): it cannot be "
                               "resumed; use --force to train it again, or another --out")


def _check_history(path: Path) -> None:
    if not path.exists():
        return
    history = read_table(path, "training_history")  # CorruptFileError if truncated or foreign
    missing = [column for column in HISTORY_COLUMNS if column not in history]
    if missing:
        raise CorruptFileError(f"{path} lacks the column(s) {', '.join(missing)}")


def save_checkpoint(path: Path, model, updates: int, settings, talents_meta: dict) -> None:
    """Write ``model`` (an SB3 PPO) after ``updates`` updates atomically to ``path``: weights, optimizer, counters,
    ``settings`` (a ``TrainingConfig``), the rollout state and ``talents_meta`` (``codesign``, ``boundary`` or
    ``pinned_talents``)."""
    import torch

    buffer = io.BytesIO()
    torch.save({
        "kind": "codesign_checkpoint",
        "updates": updates,
        "num_timesteps": int(model.num_timesteps),
        "policy": model.policy.state_dict(),
        "optimizer": model.policy.optimizer.state_dict(),
        "settings": settings.model_dump(mode="json"),
        "rollout": rollout_state(model),
        **talents_meta,
    }, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def prune_checkpoints(folder: Path, keep: int) -> None:
    """Keep only the ``keep`` most recent checkpoints of ``folder/checkpoints``."""
    folder = Path(folder) / "checkpoints"
    found = sorted((int(m[1]), p) for p in folder.iterdir() if (m := CHECKPOINT_PATTERN.search(p.name)))
    for _, path in found[:-keep]:
        path.unlink(missing_ok=True)


def _to_saved(value):
    import torch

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
    import torch

    """The inverse of :func:`_to_saved` (tensors -> numpy arrays; lists stay lists)."""
    if isinstance(value, torch.Tensor):
        return value.numpy()
    if isinstance(value, dict):
        return {key: _from_saved(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_from_saved(item) for item in value]
    return value


def rollout_state(model) -> dict:
    """What the next rollout depends on besides the weights: the env, SB3's last observations, the RNGs
    (SB3 samples actions with torch's global RNG, the episode-grouped buffer shuffles with numpy's), counters."""
    import random

    import torch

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


def restore_rollout_state(model, saved) -> bool:
    """Restore :func:`rollout_state` (after SB3's ``_setup_learn``, e.g. at ``on_training_start``); False
    (nothing restored, the episodes restart) where it is missing, malformed or does not fit this env."""
    import random

    import torch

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


def check_resumable(folder: Path, codesign: bool, pinned_talents, settings) -> None:
    """Refuse (``ValueError``, one line) to continue ``folder``'s latest checkpoint as a training of another
    kind (co-design or fixed talents), other pinned talents, or another network or problem
    (:data:`RESUME_FIXED_SETTINGS` of ``settings``, a ``TrainingConfig``). Nothing to continue: no error.
    A corrupt or foreign checkpoint raises :class:`CorruptFileError`."""
    if (checkpoint := latest_checkpoint(folder)) is None:
        return
    state = load_checkpoint(checkpoint)
    check_history_present(folder)
    if state.get("codesign") != codesign:
        raise InputError(f"{folder} holds a {'co-design' if state.get('codesign') else 'fixed-talent'} run; "
                         "use another --out")
    if not codesign and [round(x, 9) for x in state.get("pinned_talents", [])] != [round(float(x), 9)
                                                                               for x in pinned_talents]:
        raise InputError(f"{folder} was trained with talents {state.get('pinned_talents')}; use another --out")
    # a checkpoint older than a setting trained with its default (the setting did not exist, so was off), and
    # one older than the groups holds a flat section (the configuration reads both)
    saved = type(settings).model_validate(state.get("settings", {}))
    changed = [key for key in RESUME_FIXED_SETTINGS if _setting(saved, key) != _setting(settings, key)]
    if changed:
        raise InputError(f"{folder} was trained with other {', '.join(changed)}; use another --out to change them")


def _setting(settings, dotted: str):
    for name in dotted.split("."):
        settings = getattr(settings, name)
    return settings


def copy_training(source: Path, target: Path) -> bool:
    """Copy the finished training folder ``source`` to ``target`` (a training with the same settings, seed and
    team is the same training: the run copies it rather than train it again). Written beside ``target`` and
    renamed into place, so a cut-short copy leaves no half folder; a ``target`` that already holds a finished
    checkpoint is kept. Returns whether it copied."""
    import os
    import shutil

    source, target = Path(source), Path(target)
    if latest_checkpoint(target) is not None:
        return False
    if latest_checkpoint(source) is None:
        raise InputError(f"{source} holds no finished training to copy")
    partial = target.with_name(f".{target.name}.copy.tmp")
    shutil.rmtree(partial, ignore_errors=True)
    shutil.copytree(source, partial, copy_function=shutil.copy)  # new times: the run's manifest lists the copy
    if target.exists():  # an earlier start of its own training, cut short: the copy replaces it
        shutil.rmtree(target)
    os.replace(partial, target)
    return True
