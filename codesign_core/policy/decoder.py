"""Attention-model decoder (Kool et al. 2019 style): one multi-head glimpse, then masked pointer logits.

Query = context vector (B, D); keys/values = node embeddings with the depot first (N+1 nodes); the
glimpse attends over allowed nodes only; logits ``C tanh(q k_j / sqrt(D))`` with C = 10 (tanh clipping),
forbidden actions set to -inf so their probability is exactly 0.

The node projections (glimpse keys and values, pointer keys) depend on the instance only, so they are
computed once per instance (:meth:`AttentionDecoder.project_nodes`) and shared by all of its decisions;
that is where the per-decision cost of a naive implementation goes.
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
        self.heads, self.width, self.clip = heads, width, clip
        self.node_projection = nn.Linear(width, 3 * width, bias=False)  # glimpse K, glimpse V, pointer K
        self.glimpse_query = nn.Linear(width, width, bias=False)
        self.glimpse_out = nn.Linear(width, width, bias=False)
        self.pointer_query = nn.Linear(width, width, bias=False)

    def project_nodes(self, nodes: torch.Tensor) -> torch.Tensor:
        """(I, N+1, D) node embeddings -> (I, N+1, 3D) projections, once per instance."""
        return self.node_projection(nodes)

    def forward(self, context: torch.Tensor, projected: torch.Tensor, mask: torch.Tensor,
                instance: torch.Tensor | None = None, node_bias: torch.Tensor | None = None) -> torch.Tensor:
        """Masked logits (B, N+1) for B decisions.

        Args:
            context: (B, D) context vectors.
            projected: (I, N+1, 3D) node projections of I instances (:meth:`project_nodes`).
            mask: (B, N+1) bool, True = allowed (at least one per row).
            instance: (B,) index of each decision's instance in ``projected``; default: row b uses
                instance b.
            node_bias: (B, N+1) optional per-decision score added inside the tanh (decision features).
                Decisions are grouped per instance (padded), so attention runs as batched products
                against each instance's keys, with no per-decision copy of them.
        """
        b, n_nodes = context.shape[0], projected.shape[1]
        if instance is None:  # one decision per instance: the attention runs with T = 1, no regrouping
            scores = self._scores(self.glimpse_query(context).unsqueeze(1), projected, mask.unsqueeze(1))[:, 0]
        else:
            n_inst = projected.shape[0]
            order = torch.argsort(instance, stable=True)
            counts = torch.bincount(instance, minlength=n_inst)
            group = instance[order]
            slot = torch.arange(b, device=context.device) - (torch.cumsum(counts, 0) - counts)[group]
            steps = int(counts.max())

            def pad(rows: torch.Tensor, fill) -> torch.Tensor:
                out = rows.new_full((n_inst, steps, *rows.shape[1:]), fill)
                return out.index_put((group, slot), rows[order])

            # padded slots attend over all nodes; their output is discarded
            padded = self._scores(pad(self.glimpse_query(context), 0.0), projected, pad(mask, True))
            scores = torch.empty((b, n_nodes), dtype=padded.dtype, device=padded.device)
            scores[order] = padded[group, slot]
        if node_bias is not None:
            scores = scores + node_bias  # inside the clipping: logits stay within [-C, C]
        return (self.clip * torch.tanh(scores)).masked_fill(~mask, float("-inf"))

    def _scores(self, queries: torch.Tensor, projected: torch.Tensor, allowed: torch.Tensor) -> torch.Tensor:
        """Pointer scores before clipping, (I, T, N+1), for T glimpse queries (I, T, D) per instance."""
        n_inst, steps, d = queries.shape
        n_nodes, h = projected.shape[1], self.heads
        dk = d // h
        keys, values, pointer_keys = projected.split(d, dim=-1)
        q = queries.view(n_inst, steps, h, dk).transpose(1, 2)  # (I, H, T, dk)
        k = keys.view(n_inst, n_nodes, h, dk).permute(0, 2, 3, 1)  # (I, H, dk, N+1)
        v = values.view(n_inst, n_nodes, h, dk).transpose(1, 2)  # (I, H, N+1, dk)
        compat = ((q @ k) / math.sqrt(dk)).masked_fill(~allowed[:, None], float("-inf"))  # (I, H, T, N+1)
        glimpse = (torch.softmax(compat, dim=-1) @ v).transpose(1, 2).reshape(n_inst, steps, d)
        query = self.pointer_query(self.glimpse_out(glimpse))  # (I, T, D)
        return (query @ pointer_keys.transpose(1, 2)) / math.sqrt(d)
