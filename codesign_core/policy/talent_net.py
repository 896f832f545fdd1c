"""Talent network (paper section 2.C): no input; trainable biases -> linear -> m-1 sigmoid outputs.

The sigmoid outputs are the Gaussian mean of (y1, y2) in [0, 1]^2 that the boundary model decodes
into (range, speed, capacity) (paper eq. 7-8); a trainable log-std sets the exploration.
"""

from __future__ import annotations

import torch
from torch import nn

#: how close to 0 or 1 :meth:`TalentNetwork.set_mean` may put the mean (a sigmoid reaches neither)
MEAN_EDGE = 1e-4


class TalentNetwork(nn.Module):
    def __init__(self, hidden: int = 16, outputs: int = 2, initial_log_std: float = -1.0):
        super().__init__()
        self.hidden_bias = nn.Parameter(torch.randn(hidden) * 0.5)  # the "input" layer: biases only
        self.output = nn.Linear(hidden, outputs)  # weights + output biases
        self.log_std = nn.Parameter(torch.full((outputs,), float(initial_log_std)))

    def mean(self) -> torch.Tensor:
        """Gaussian mean of the normalized talents, (outputs,), in [0, 1]."""
        return torch.sigmoid(self.output(self.hidden_bias))

    def set_mean(self, y) -> None:
        """Move the Gaussian mean to ``y`` (outputs,) in [0, 1] (kept :data:`MEAN_EDGE` inside, for the logit)
        by shifting the output biases; the std and every other parameter are unchanged."""
        with torch.no_grad():
            target = torch.as_tensor(y, dtype=self.output.bias.dtype, device=self.output.bias.device)
            target = target.clamp(MEAN_EDGE, 1.0 - MEAN_EDGE)
            self.output.bias += torch.logit(target) - self.output(self.hidden_bias)

    def distribution(self, batch: int) -> torch.distributions.Normal:
        mean = self.mean().expand(batch, -1)
        return torch.distributions.Normal(mean, self.log_std.exp().expand(batch, -1))
