"""A trained policy as an evaluation policy on the batched core (deterministic: Gaussian mean, arg-max;
or, for a best-of-K evaluation, K rollouts per instance: the arg-max one and K - 1 sampled ones).

Loads a checkpoint written by :mod:`codesign_core.learning.training` (``weights_only=True``), or the latest one of
a training folder. Its talents are the learned ones (the talent network's mean, decoded by the boundary
the policy was trained against, which the checkpoint carries) or the pinned ones of a fixed-talent run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from codesign_core.config import TrainingConfig
from codesign_core.env.core import BatchedMRTAFlood
from codesign_core.env.observation import Observer
from codesign_core.evaluation.policy_names import policy_label
from codesign_core.io import CorruptFileError, file_digest
from codesign_core.learning.checkpoint import latest_checkpoint, load_checkpoint
from codesign_core.policy.network import ActorCritic, PolicyConfig
from codesign_core.talents.boundary import TalentBoundary
from codesign_core.vocabulary import talent_array


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint file, or the latest checkpoint of a training folder."""
    path = Path(path)
    if path.is_dir():
        found = latest_checkpoint(path)
        if found is None:
            raise CorruptFileError(f"{path} holds no checkpoint (expected {path}/checkpoints/update_*.pt)")
        return found
    if not path.is_file():
        raise CorruptFileError(f"checkpoint not found: {path}")
    return path


def checkpoint_fingerprint(path: str | Path) -> str:
    """SHA-256 of the checkpoint file (part of cache keys: a retrained policy is evaluated anew)."""
    return file_digest(resolve_checkpoint(path))


class TrainedPolicy:
    """Deterministic trained policy; ``talents`` (3,) = the team it was trained (or learned) to be;
    ``label`` = its name in evaluation tables (the training folder's name). Inference runs on ``device``
    (``auto``, ``cpu`` or ``cuda``; :func:`codesign_core.policy.device.resolve_device`).

    A corrupt or foreign checkpoint raises ``CorruptFileError``
    (see :func:`codesign_core.learning.checkpoint.load_checkpoint`), a training folder named like a built-in
    policy (``edf``, ...) ``ValueError``.
    """

    def __init__(self, path: str | Path, device: str = "cpu"):
        self.label = policy_label(str(path))
        self.path = resolve_checkpoint(path)
        state = load_checkpoint(self.path)
        try:
            settings = TrainingConfig.model_validate(state["settings"])
            self.net = ActorCritic(PolicyConfig.from_network(settings.network))
            self.net.load_state_dict({k.removeprefix("net."): v for k, v in state["policy"].items()})
        except Exception as exc:  # noqa: BLE001 - any mismatch means the file is not one of ours
            raise CorruptFileError(f"{self.path}: checkpoint does not fit the policy ({type(exc).__name__})") from None
        self.net.eval()
        self.rollouts, self._generator = 1, None
        self.to(device)
        self.codesign = bool(state.get("codesign"))
        self.settings = settings
        if self.codesign:
            self.boundary = TalentBoundary.from_dict(state.get("boundary") or {})
            y = self.net.talents.mean().detach().cpu().numpy()[None, :]
            self.talents = talent_array(self.boundary.decode(y))[0]
        else:
            self.boundary = None
            self.talents = np.asarray(state["pinned_talents"], dtype=float)
        self._encoding = None
        self._observer: Observer | None = None

    @classmethod
    def from_network(cls, net: ActorCritic, talents, label: str = "policy") -> TrainedPolicy:
        """A live network (a training's, which keeps learning) flying ``talents`` (3,); it shares ``net``'s
        weights and device, and infers as a loaded checkpoint does."""
        self = cls.__new__(cls)
        self.label, self.path, self.settings = label, None, None
        self.net, self.codesign, self.boundary = net, False, None
        self.talents = np.asarray(talents, dtype=float)
        self.rollouts, self._generator = 1, None
        self.device = next(net.parameters()).device
        self._encoding, self._observer = None, None
        return self

    def set_rollouts(self, rollouts: int, seed: int = 0) -> TrainedPolicy:
        """Play ``rollouts`` (K) rollouts of every instance: the core's episodes hold them consecutively
        (episode b is rollout b % K of instance b // K). Rollout 0 is the arg-max decision sequence, the
        others sample the task distribution with a generator seeded by ``seed``. The instances are
        encoded once, not K times. Returns self."""
        if rollouts < 1:
            raise ValueError(f"rollouts must be >= 1, got {rollouts}")
        self.rollouts = int(rollouts)
        self._generator = torch.Generator(device=self.device).manual_seed(int(seed)) if rollouts > 1 else None
        self._encoding = None
        return self

    def to(self, device: str) -> TrainedPolicy:
        """Move the network to ``device`` (``auto``, ``cpu`` or ``cuda``); returns self."""
        from codesign_core.policy.device import resolve_device

        self.device = torch.device(resolve_device(device))
        self.net.to(self.device)
        self._encoding = None
        if self._generator is not None:  # a generator lives on one device
            self._generator = torch.Generator(device=self.device).manual_seed(self._generator.initial_seed())
        return self

    def start(self, env: BatchedMRTAFlood) -> None:
        """Encode the instances of a freshly reset core once (they stay fixed until the next reset)."""
        if env.batch_size % self.rollouts:
            raise ValueError(f"{env.batch_size} episodes do not hold {self.rollouts} rollouts of each instance")
        k = self.rollouts
        self._observer = Observer(env, include_adjacency=False)
        self._observer.refresh_static_of_rollouts(k)  # the K rollouts of an instance share its static parts
        static = self._tensors(self._observer.observe())
        with torch.no_grad():  # the K rollouts of an instance share its encoding
            self._encoding = self.net.encode({key: value[::k] for key, value in static.items()})
        episodes = torch.arange(env.batch_size, device=self.device)
        self._instance = episodes // k if k > 1 else None
        self._greedy = episodes % k == 0

    def __call__(self, env: BatchedMRTAFlood) -> np.ndarray:
        if self._encoding is None or self._observer is None or self._observer.env is not env:
            self.start(env)
        obs = self._tensors(self._observer.observe())
        obs["first_decision"] = torch.zeros_like(obs["first_decision"])  # task decisions (the design is done)
        with torch.no_grad():
            logits = self.net.task_logits(self._encoding, obs, self._instance)
            actions = logits.argmax(dim=-1)
            if self._generator is not None:
                probs = torch.softmax(logits, dim=-1).nan_to_num(0.0)
                probs[probs.sum(dim=-1) == 0] = 1.0  # a finished episode allows nothing; its action is ignored
                sampled = torch.multinomial(probs, 1, generator=self._generator)[:, 0]
                actions = torch.where(self._greedy, actions, sampled)
        return actions.cpu().numpy()

    def _tensors(self, obs: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        return {key: torch.as_tensor(value, device=self.device).float() for key, value in obs.items()}
