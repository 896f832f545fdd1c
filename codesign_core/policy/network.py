"""The actor-critic network: encoder, context, decoder, talent network and critic V(s, talents).

Input: the environment's observation dict as tensors with a batch dimension (see
:mod:`codesign_core.env.observation`). :meth:`ActorCritic.encode` depends only on the static part of the
observation (task features, adjacency, depot) and can be cached per instance; :meth:`ActorCritic.decode`
takes that encoding and the per-decision part.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from codesign_core.policy.decoder import AttentionDecoder
from codesign_core.policy.gcapcn import GCAPCNEncoder
from codesign_core.policy.talent_net import TalentNetwork

PEER_FEATURES = 7
UAV_FEATURES, CLOCK_FEATURES, TALENT_FEATURES, COUNT_FEATURES = 4, 1, 3, 4
DECISION_FEATURES = 3
#: the task density feature: allowed tasks within this many area sides of a node, / DENSITY_SCALE
DENSITY_RADIUS, DENSITY_SCALE = 0.15, 5.0


@dataclass(frozen=True)
class PolicyConfig:
    width: int = 128
    moments: int = 3  # P
    hops: int = 3  # K
    encoder_layers: int = 2  # L_e
    heads: int = 8
    clip: float = 10.0
    talent_hidden: int = 16
    talent_initial_log_std: float = -1.0
    # Decision features: per node, the deciding UAV's distance to it, its deadline slack on arrival and
    # its range margin for going there and back, fed to a small MLP whose output joins the pointer
    # scores. They are functions of the observation; the area and horizon that turn normalized units
    # back into km and hours are the environment's defaults.
    decision_features: bool = True
    # A fourth decision feature (with decision_features): per task, how much sooner the deciding UAV gets
    # there than the first active peer that still carries a package (in horizons, clipped to [-1, 1]; 1
    # with no such peer). The context only sees the peers pooled; this puts the race for each task into
    # its pointer score.
    peer_arrival_feature: bool = False
    # Another (with decision_features): per task, how many tasks the deciding UAV may still take lie within
    # DENSITY_RADIUS area sides of it (/ DENSITY_SCALE, clipped to 1): the pointer sees where work clusters
    # now, which the encoder (static task features) cannot.
    task_density_feature: bool = False
    area_km: float = 5.0
    horizon_h: float = 2.0

    @classmethod
    def from_settings(cls, settings) -> PolicyConfig:
        """The network a :class:`~codesign_core.config.TrainingConfig` asks for (width, moments, hops, encoder
        layers, the talent Gaussian's initial log-std, decision features); the rest keeps its defaults."""
        return cls(width=settings.width, moments=settings.moments, hops=settings.hops,
                   encoder_layers=settings.encoder_layers, talent_initial_log_std=settings.talent_initial_log_std,
                   decision_features=settings.decision_features, peer_arrival_feature=settings.peer_arrival_feature,
                   task_density_feature=settings.task_density_feature)

    @property
    def n_decision_features(self) -> int:
        return DECISION_FEATURES + int(self.peer_arrival_feature) + int(self.task_density_feature)


@dataclass
class Encoding:
    """Per-instance encoding: the decoder's node projections (B, N+1, 3D) and the graph embedding (B, D)
    (mean of the node embeddings, depot first)."""

    projected: torch.Tensor
    graph: torch.Tensor


class ActorCritic(nn.Module):
    def __init__(self, config: PolicyConfig = PolicyConfig()):
        super().__init__()
        d = config.width
        self.config = config
        self.encoder = GCAPCNEncoder(3, d, config.moments, config.hops, config.encoder_layers)
        self.depot_embed = nn.Linear(2, d)
        self.peer_embed = nn.Sequential(nn.Linear(PEER_FEATURES, d), nn.ReLU(), nn.Linear(d, d))
        context_in = UAV_FEATURES + 2 * d + CLOCK_FEATURES + TALENT_FEATURES + COUNT_FEATURES + 1 + d
        self.context = nn.Linear(context_in, d)
        self.decoder = AttentionDecoder(d, config.heads, config.clip)
        self.critic = nn.Sequential(nn.Linear(2 * d, d), nn.Tanh(), nn.Linear(d, 1))
        self.talents = TalentNetwork(config.talent_hidden, 2, config.talent_initial_log_std)
        self.decision_mlp = (nn.Sequential(nn.Linear(config.n_decision_features, 32), nn.ReLU(), nn.Linear(32, 1))
                             if config.decision_features else None)

    def decision_features(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, N+1, F): distance (in area sides), deadline slack on arrival and range margin (fractions of
        the horizon and of R) of every node, depot first, for the deciding UAV (F = 3); then, with
        ``peer_arrival_feature``, its lead over the first competing peer to reach the node (:meth:`peer_lead`)
        and, with ``task_density_feature``, the tasks it may still take near the node (:meth:`task_density`)."""
        from codesign_core.env.observation import TALENT_SCALE

        cfg = self.config
        here = obs["uav"][:, None, 0:2]
        depot = obs["depot"][:, None, :]
        nodes_xy = torch.cat([depot, obs["task_features"][..., 0:2]], dim=1)
        distance = torch.linalg.vector_norm(nodes_xy - here, dim=-1)  # area sides
        back = torch.linalg.vector_norm(nodes_xy - depot, dim=-1)
        speed_kmh = obs["talents"][:, 1:2] * float(TALENT_SCALE[1])
        range_km = obs["talents"][:, 0:1] * float(TALENT_SCALE[0])
        travel = distance * cfg.area_km / speed_kmh.clamp_min(1e-6) / cfg.horizon_h  # horizons
        deadline = torch.cat([torch.ones_like(obs["time"]), obs["task_features"][..., 2]], dim=1)
        slack = deadline - obs["time"] - travel
        margin = obs["uav"][:, 2:3] - (distance + back) * cfg.area_km / range_km.clamp_min(1e-6)
        features = [distance, slack, margin]
        if cfg.peer_arrival_feature:
            features.append(self.peer_lead(obs, nodes_xy, travel, speed_kmh))
        if cfg.task_density_feature:
            features.append(self.task_density(obs, nodes_xy))
        return torch.stack(features, dim=-1)

    @staticmethod
    def task_density(obs: dict[str, torch.Tensor], nodes_xy: torch.Tensor) -> torch.Tensor:
        """(B, N+1): per node, the tasks the deciding UAV may take (its mask, the node itself excluded) within
        :data:`DENSITY_RADIUS` area sides, / :data:`DENSITY_SCALE`, clipped to 1 (0 at the depot)."""
        tasks_xy = nodes_xy[:, 1:, :]
        near = torch.cdist(nodes_xy, tasks_xy) <= DENSITY_RADIUS  # (B, N+1, N)
        allowed = obs["mask"][:, 1:] > 0  # (B, N)
        count = (near & allowed[:, None, :]).sum(dim=-1).float()
        count[:, 1:] -= allowed.float()  # not the task itself
        density = (count / DENSITY_SCALE).clamp(0.0, 1.0)
        density[:, 0] = 0.0
        return density

    def peer_lead(self, obs: dict[str, torch.Tensor], nodes_xy: torch.Tensor, travel: torch.Tensor,
                  speed_kmh: torch.Tensor) -> torch.Tensor:
        """(B, N+1): per node, the first competing peer's arrival time minus the deciding UAV's, in horizons,
        clipped to [-1, 1] (0 at the depot). A competing peer is active, not the deciding UAV, and carries a
        package; it arrives when its current move ends (``peers[..., 4]``) plus the flight from its
        destination. 1 where no peer competes (a single robot)."""
        cfg = self.config
        peers = obs["peers"]  # (B, R, 7)
        competing = (peers[..., 5] * peers[..., 6] > 0) & (peers[..., 3] > 0)  # (B, R)
        to_node = torch.linalg.vector_norm(nodes_xy[:, None, :, :] - peers[:, :, None, 0:2], dim=-1)  # (B, R, N+1)
        arrival = peers[..., 4:5] + to_node * cfg.area_km / speed_kmh[:, :, None].clamp_min(1e-6) / cfg.horizon_h
        first = arrival.masked_fill(~competing[..., None], float("inf")).amin(dim=1)  # (B, N+1)
        lead = (first - (obs["time"] + travel)).clamp(-1.0, 1.0)
        lead[:, 0] = 0.0
        return lead

    def encode(self, obs: dict[str, torch.Tensor]) -> Encoding:
        """Encode the static part of the observation: tasks (GCAPCN) and the depot."""
        tasks = self.encoder(obs["task_features"], obs.get("adjacency"))
        depot = self.depot_embed(obs["depot"]).unsqueeze(1)
        nodes = torch.cat([depot, tasks], dim=1)
        return Encoding(self.decoder.project_nodes(nodes), nodes.mean(dim=1))

    def context_vector(self, graph: torch.Tensor, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Deciding UAV, peers (masked mean and max of per-peer embeddings), time, talents, counts."""
        peers = obs["peers"]
        is_peer = (peers[..., 5] * peers[..., 6]).unsqueeze(-1)  # a peer, and active
        embedded = self.peer_embed(peers)
        count = is_peer.sum(dim=1).clamp_min(1.0)
        mean = (embedded * is_peer).sum(dim=1) / count
        peak = embedded.masked_fill(is_peer == 0, -1e4).amax(dim=1) * (is_peer.sum(dim=1) > 0)
        parts = [obs["uav"], mean, peak, obs["time"], obs["talents"], obs["counts"],
                 obs["first_decision"].float(), graph]
        return self.context(torch.cat(parts, dim=-1))

    def decode(self, encoding: Encoding, obs: dict[str, torch.Tensor],
               instance: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """(masked task logits (B, N+1), state value (B,)) for B decisions.

        ``instance`` (B,) maps each decision to its row of ``encoding`` (default: row b <-> decision b).
        """
        graph = encoding.graph if instance is None else encoding.graph[instance]
        context = self.context_vector(graph, obs)
        bias = self.decision_mlp(self.decision_features(obs)).squeeze(-1) if self.decision_mlp is not None else None
        logits = self.decoder(context, encoding.projected, obs["mask"].bool(), instance, bias)
        value = self.critic(torch.cat([context, graph], dim=-1)).squeeze(-1)
        return logits, value

    def forward(self, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        return self.decode(self.encode(obs), obs)
