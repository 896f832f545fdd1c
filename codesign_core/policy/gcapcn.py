"""Graph capsule convolution encoder (GCAPCN; Verma & Zhang 2018, as used in the authors' CapAM work).

Per layer, for moments p = 1..P of the node features and Laplacian powers k = 0..K (true matrix powers,
applied as k successive products), the capsules ``L^k (H^p)`` are concatenated and projected back to the
embedding width; with a residual connection and layer normalization (our choice, for depth-stable
training). Defaults P = 3, K = 3, L_e = 2 layers, width 128 (docs/design.md §6; the authors' code
silently used one layer and duplicated a capsule).

Shapes: node features (B, N, 3) = (x, y, deadline) normalized; adjacency (B, N, N); output (B, N, D).
"""

from __future__ import annotations

import torch
from torch import nn


def node_adjacency(features: torch.Tensor) -> torch.Tensor:
    """Weighted adjacency w_ij = 1 / (1 + ||f_i - f_j||), zero diagonal; (B, N, 3) -> (B, N, N)."""
    weights = 1.0 / (1.0 + torch.cdist(features, features))
    return weights * (1.0 - torch.eye(features.shape[1], dtype=features.dtype, device=features.device))


def normalized_laplacian(adjacency: torch.Tensor) -> torch.Tensor:
    """Symmetric normalized Laplacian ``I - D^-1/2 W D^-1/2`` (eigenvalues in [0, 2]), (B, N, N)."""
    degree = adjacency.sum(dim=-1).clamp_min(1e-9)
    inv_sqrt = degree.rsqrt()
    scaled = inv_sqrt.unsqueeze(-1) * adjacency * inv_sqrt.unsqueeze(-2)
    eye = torch.eye(adjacency.shape[-1], dtype=adjacency.dtype, device=adjacency.device)
    return eye - scaled


class CapsuleLayer(nn.Module):
    """One graph capsule convolution: concat_{p,k} L^k H^p -> linear -> ReLU, residual, layer norm."""

    def __init__(self, width: int, moments: int, hops: int):
        super().__init__()
        self.moments, self.hops = moments, hops
        self.project = nn.Linear(width * moments * (hops + 1), width)
        self.norm = nn.LayerNorm(width)

    def forward(self, h: torch.Tensor, laplacian: torch.Tensor) -> torch.Tensor:
        # project(concat(capsules)) computed as the sum of per-capsule products with the matching slices
        # of the weight: the same linear map, without materializing the (N, P (K+1) D) concatenation
        weights = self.project.weight.split(h.shape[-1], dim=1)
        out = self.project.bias
        c = 0
        for p in range(1, self.moments + 1):
            x = h**p
            out = out + x @ weights[c].T
            for _ in range(self.hops):
                x = laplacian @ x
                c += 1
                out = out + x @ weights[c].T
            c += 1
        return self.norm(h + torch.relu(out))


class GCAPCNEncoder(nn.Module):
    """Node features (B, N, F) + adjacency (B, N, N) -> node embeddings (B, N, width)."""

    def __init__(self, in_features: int = 3, width: int = 128, moments: int = 3, hops: int = 3, layers: int = 2):
        super().__init__()
        if min(moments, layers) < 1 or hops < 0:
            raise ValueError("need moments >= 1, hops >= 0 and layers >= 1")
        self.embed = nn.Linear(in_features, width)
        self.layers = nn.ModuleList(CapsuleLayer(width, moments, hops) for _ in range(layers))

    def forward(self, features: torch.Tensor, adjacency: torch.Tensor | None = None) -> torch.Tensor:
        if adjacency is None:
            adjacency = node_adjacency(features)
        laplacian = normalized_laplacian(adjacency)
        h = self.embed(features)
        for layer in self.layers:
            h = layer(h, laplacian)
        return h
