"""Where the policy's tensors live: ``auto`` (CUDA when this machine has it, else the CPU), ``cpu`` or ``cuda``.

The name comes from ``TrainingConfig.device`` / ``EvaluationConfig.device`` (``--device`` on ``train``,
``evaluate`` and ``run``). Asking for ``cuda`` where PyTorch sees no CUDA device is an input error, raised
before anything is written. The environment's batched core stays in NumPy on the CPU whatever the device:
only the network (rollout inference, PPO's update, evaluation inference) moves.
"""

from __future__ import annotations

from codesign_core.errors import InputError

DEVICES: tuple[str, ...] = ("auto", "cpu", "cuda")


def cuda_available() -> bool:
    import torch

    return bool(torch.cuda.is_available())


def resolve_device(name: str) -> str:
    """The torch device string for ``name`` (one of :data:`DEVICES`); ``ValueError`` (one line) for an unknown
    name, or for ``cuda`` on a machine without a CUDA device."""
    if name not in DEVICES:
        raise InputError(f"unknown device '{name}' (choose from {', '.join(DEVICES)})")
    if name == "auto":
        return "cuda" if cuda_available() else "cpu"
    if name == "cuda" and not cuda_available():
        raise InputError("PyTorch sees no CUDA device on this machine (use the device cpu or auto)")
    return name
