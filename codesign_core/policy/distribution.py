"""Hybrid action distribution for talent-infused PPO: masked categorical (task) x diagonal Gaussian (talents).

An action is ``[task index, y1, y2]``. At a design step (``flag = 1``) only the talent part counts; at a
task decision (``flag = 0``) only the task part. ``every_decision=True`` reproduces the authors' code,
which added the talent log-probability at every decision. Stable-Baselines3 has no hybrid action space,
so this subclasses its ``Distribution`` interface.
"""

from __future__ import annotations

import torch
from stable_baselines3.common.distributions import Distribution
from torch.distributions import Categorical, Normal


class HybridTalentTaskDistribution(Distribution):
    def __init__(self, every_decision: bool = False):
        super().__init__()
        self.every_decision = every_decision
        self.task: Categorical | None = None
        self.talent: Normal | None = None
        self.flag: torch.Tensor | None = None

    def proba_distribution_net(self, *args, **kwargs):  # the policy network builds its own heads
        raise NotImplementedError("the heads live in codesign_core.policy.network.ActorCritic")

    def proba_distribution(self, logits: torch.Tensor, talent_mean: torch.Tensor, talent_std: torch.Tensor,
                           flag: torch.Tensor) -> HybridTalentTaskDistribution:
        """``logits`` (B, N+1) masked; ``talent_mean``/``talent_std`` (B, 2); ``flag`` (B,) 1 = design step."""
        # argument validation off: it costs more than the rest of a single decision
        self.task = Categorical(logits=logits, validate_args=False)
        self.talent = Normal(talent_mean, talent_std, validate_args=False)
        self.flag = flag.float()
        return self

    def _weights(self) -> tuple[torch.Tensor, torch.Tensor]:
        task_weight = 1.0 - self.flag
        talent_weight = torch.ones_like(self.flag) if self.every_decision else self.flag
        return task_weight, talent_weight

    def log_prob(self, actions: torch.Tensor) -> torch.Tensor:
        task_weight, talent_weight = self._weights()
        task_lp = self.task.log_prob(actions[:, 0].round().long())
        talent_lp = self.talent.log_prob(actions[:, 1:3]).sum(dim=-1)
        # where the task part does not count its action is the no-op; keep -inf * 0 from producing NaN
        return (torch.where(task_weight > 0, task_lp, torch.zeros_like(task_lp)) * task_weight
                + talent_lp * talent_weight)

    def entropy(self) -> torch.Tensor:
        task_weight, talent_weight = self._weights()
        return self.task.entropy() * task_weight + self.talent.entropy().sum(dim=-1) * talent_weight

    def sample(self) -> torch.Tensor:
        return torch.cat([self.task.sample().float().unsqueeze(-1), self.talent.sample()], dim=-1)

    def mode(self) -> torch.Tensor:
        return torch.cat([self.task.probs.argmax(dim=-1).float().unsqueeze(-1), self.talent.mean], dim=-1)

    def actions_from_params(self, logits, talent_mean, talent_std, flag, deterministic: bool = False):
        self.proba_distribution(logits, talent_mean, talent_std, flag)
        return self.get_actions(deterministic=deterministic)

    def log_prob_from_params(self, logits, talent_mean, talent_std, flag):
        actions = self.actions_from_params(logits, talent_mean, talent_std, flag)
        return actions, self.log_prob(actions)
