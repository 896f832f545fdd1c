"""Reading a training checkpoint safely and checking its layout before anything uses it.

A checkpoint is what :mod:`codesign_core.training` writes: a ``torch.save`` zip of a dict with
``kind = "codesign_checkpoint"``, ``updates`` and ``num_timesteps`` (whole numbers >= 0), ``policy`` and
``optimizer`` (state dicts; every floating-point weight finite), ``settings`` (a valid
:class:`~codesign_core.config.TrainingConfig`), ``codesign`` (bool) and either ``boundary`` (a valid talent
boundary, co-design) or ``pinned_talents`` (three talents within :func:`codesign_core.limits.check_talents`'
limits, fixed-talent). Other keys are ignored. Anything else raises :class:`CorruptFileError` naming the
file and the field, so a resume or an evaluation never starts on a file that would fail half-way.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from codesign_core.io import CorruptFileError, read_table, safe_torch_load
from codesign_core.limits import check_talents

CHECKPOINT_KIND = "codesign_checkpoint"
#: columns a training history must have for a resume (it is cut back to the checkpoint's update)
HISTORY_COLUMNS: tuple[str, ...] = ("update", "decisions", "wall_s")


def read_checkpoint(path: Path) -> dict:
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
        raise ValueError(f"'{key}' must be a non-empty state dict" if key == "policy" else f"'{key}' must be a state dict")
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

    from codesign_core.boundary import TalentBoundary
    from codesign_core.config import TrainingConfig, format_validation_error

    missing = [key for key in ("updates", "num_timesteps", "policy", "optimizer", "settings", "codesign") if key not in data]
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
        raise ValueError("'settings': " + format_validation_error(exc).removeprefix("invalid configuration: ")) from None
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


def _check_history(path: Path) -> None:
    if not path.exists():
        return
    history = read_table(path, "training_history")  # CorruptFileError if truncated or foreign
    missing = [column for column in HISTORY_COLUMNS if column not in history]
    if missing:
        raise CorruptFileError(f"{path} lacks the column(s) {', '.join(missing)}")
