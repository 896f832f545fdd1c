"""Attention-model decoder (Kool et al. 2019 style): one multi-head glimpse, then masked pointer logits.

Query = context vector (B, D); keys/values = node embeddings with the depot first (B, N+1, D); the
glimpse attends over allowed nodes only; logits ``C tanh(q k_j / sqrt(D))`` with C = 10 (tanh clipping),
forbidden actions set to -inf so their probability is exactly 0.
"""

from __future__ import annotations

import math

import torch
from torch import nn


class AttentionDecoder(nn.Module):
    def __init__(self, width: int = 128, heads: int = 8, clip: float = 10.0):
        super().__init__()
        if width % heads:
            raise ValueError("width must be divisible by heads")
        self.glimpse = nn.MultiheadAttention(width, heads, batch_first=True)
        self.query = nn.Linear(width, width)
        self.pointer_key = nn.Linear(width, width, bias=False)
        self.clip = clip

    def forward(self, context: torch.Tensor, nodes: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Masked logits (B, N+1). ``mask`` (B, N+1) bool: True = allowed (at least one per row)."""
        q = context.unsqueeze(1)
        glimpse, _ = self.glimpse(q, nodes, nodes, key_padding_mask=~mask, need_weights=False)
        query = self.query(glimpse)  # (B, 1, D)
        scores = (query @ self.pointer_key(nodes).transpose(1, 2)).squeeze(1) / math.sqrt(nodes.shape[-1])
        logits = self.clip * torch.tanh(scores)
        return logits.masked_fill(~mask, float("-inf"))
