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
#: the peer race summary: inputs per (peer, node) pair and the width of each peer's embedding
PEER_RACE_INPUTS, PEER_RACE_WIDTH = 4, 16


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
    # A learned summary (with decision_features) of every competing peer's race to each task, not only the
    # first one's: per (peer, task) pair the peer's lead over the deciding UAV, its packages, its range margin
    # for the task and the time until it is free, embedded by a small MLP and pooled over the peers by mean
    # and max (DeepSets); the 2 x PEER_RACE_WIDTH pooled values join the pointer's decision features.
    peer_race_summary: bool = False
    area_km: float = 5.0
    horizon_h: float = 2.0

    @classmethod
    def from_network(cls, network) -> PolicyConfig:
        """The network a training's ``network`` settings (:class:`~codesign_core.config.NetworkConfig`: width,
        moments, hops, encoder layers, the talent Gaussian's initial log-std, decision features) ask for; the
        rest keeps its defaults."""
        return cls(**network.model_dump())

    @property
    def n_decision_features(self) -> int:
        """Inputs of the pointer's decision MLP: the fixed features and, with the race summary, its pooled
        embeddings."""
        fixed = DECISION_FEATURES + int(self.peer_arrival_feature) + int(self.task_density_feature)
        return fixed + 2 * PEER_RACE_WIDTH * int(self.peer_race_summary)


@dataclass
class NodeGeometry:
    """The deciding UAV's view of every node (depot first), shared by the decision features.

    nodes_xy (B, N+1, 2) in area sides; distance and back (B, N+1): from the deciding UAV and to the depot,
    in area sides; travel (B, N+1): the deciding UAV's flight there, in horizons; speed_kmh and range_km
    (B, 1): the team's talents; peers: :meth:`ActorCritic.peer_arrivals`, computed once per decision when a
    peer feature reads it."""

    nodes_xy: torch.Tensor
    distance: torch.Tensor
    back: torch.Tensor
    travel: torch.Tensor
    speed_kmh: torch.Tensor
    range_km: torch.Tensor
    peers: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None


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
        self.peer_race = (nn.Sequential(nn.Linear(PEER_RACE_INPUTS, PEER_RACE_WIDTH), nn.ReLU(),
                                        nn.Linear(PEER_RACE_WIDTH, PEER_RACE_WIDTH))
                          if config.peer_race_summary else None)
        self.decision_mlp = (nn.Sequential(nn.Linear(config.n_decision_features, 32), nn.ReLU(), nn.Linear(32, 1))
                             if config.decision_features else None)

    def node_geometry(self, obs: dict[str, torch.Tensor]) -> NodeGeometry:
        """The deciding UAV's distances and flight times to every node (:class:`NodeGeometry`)."""
        from codesign_core.env.observation import TALENT_SCALE

        cfg = self.config
        here = obs["uav"][:, None, 0:2]
        depot = obs["depot"][:, None, :]
        nodes_xy = torch.cat([depot, obs["task_features"][..., 0:2]], dim=1)
        distance = torch.linalg.vector_norm(nodes_xy - here, dim=-1)
        back = torch.linalg.vector_norm(nodes_xy - depot, dim=-1)
        speed_kmh = obs["talents"][:, 1:2] * float(TALENT_SCALE[1])
        range_km = obs["talents"][:, 0:1] * float(TALENT_SCALE[0])
        travel = distance * cfg.area_km / speed_kmh.clamp_min(1e-6) / cfg.horizon_h
        geometry = NodeGeometry(nodes_xy, distance, back, travel, speed_kmh, range_km)
        if cfg.peer_arrival_feature or cfg.peer_race_summary:  # both read the peers' arrivals
            geometry.peers = self.peer_arrivals(obs, geometry)
        return geometry

    def decision_features(self, obs: dict[str, torch.Tensor], geometry: NodeGeometry | None = None) -> torch.Tensor:
        """(B, N+1, F): distance (in area sides), deadline slack on arrival and range margin (fractions of
        the horizon and of R) of every node, depot first, for the deciding UAV (F = 3); then, with
        ``peer_arrival_feature``, its lead over the first competing peer to reach the node (:meth:`peer_lead`)
        and, with ``task_density_feature``, the tasks it may still take near the node (:meth:`task_density`).
        The learned race summary (:meth:`peer_race_summary`) is not among them: it has weights."""
        cfg = self.config
        g = self.node_geometry(obs) if geometry is None else geometry
        deadline = torch.cat([torch.ones_like(obs["time"]), obs["task_features"][..., 2]], dim=1)
        slack = deadline - obs["time"] - g.travel
        margin = obs["uav"][:, 2:3] - (g.distance + g.back) * cfg.area_km / g.range_km.clamp_min(1e-6)
        features = [g.distance, slack, margin]
        if cfg.peer_arrival_feature:
            features.append(self.peer_lead(obs, g))
        if cfg.task_density_feature:
            features.append(self.task_density(obs, g.nodes_xy))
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

    def peer_arrivals(self, obs: dict[str, torch.Tensor],
                      geometry: NodeGeometry) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Every peer's arrival time at every node, (B, R, N+1) in horizons; which peers compete, (B, R) bool;
        and every peer's distance to every node from its destination, (B, R, N+1) in area sides. A competing
        peer is active, not the deciding UAV, and carries a package; it arrives when its current move ends
        (``peers[..., 4]``) plus the flight from its destination at the team's speed. Those of ``geometry``
        where :meth:`node_geometry` computed them."""
        if geometry.peers is not None:
            return geometry.peers
        cfg = self.config
        peers = obs["peers"]  # (B, R, 7)
        competing = (peers[..., 5] * peers[..., 6] > 0) & (peers[..., 3] > 0)
        to_node = torch.linalg.vector_norm(geometry.nodes_xy[:, None, :, :] - peers[:, :, None, 0:2], dim=-1)
        speed = geometry.speed_kmh[:, :, None].clamp_min(1e-6)
        return peers[..., 4:5] + to_node * cfg.area_km / speed / cfg.horizon_h, competing, to_node

    def peer_lead(self, obs: dict[str, torch.Tensor], geometry: NodeGeometry) -> torch.Tensor:
        """(B, N+1): per node, the first competing peer's arrival time (:meth:`peer_arrivals`) minus the
        deciding UAV's, in horizons, clipped to [-1, 1] (0 at the depot; 1 where no peer competes, as for a
        single robot)."""
        arrival, competing, _ = self.peer_arrivals(obs, geometry)
        first = arrival.masked_fill(~competing[..., None], float("inf")).amin(dim=1)  # (B, N+1)
        lead = (first - (obs["time"] + geometry.travel)).clamp(-1.0, 1.0)
        lead[:, 0] = 0.0
        return lead

    def peer_race_inputs(self, obs: dict[str, torch.Tensor],
                         geometry: NodeGeometry) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, R, N+1, 4) per peer and node: the peer's lead over the deciding UAV (its arrival minus the
        deciding UAV's, in horizons, clipped to [-1, 1]), its packages (/ C), its range margin for flying
        there and back to the depot (/ R, clipped to [-1, 1]) and the time until its move ends (horizons);
        and which peers compete, (B, R) bool (:meth:`peer_arrivals`)."""
        cfg = self.config
        peers = obs["peers"]
        arrival, competing, to_node = self.peer_arrivals(obs, geometry)
        lead = (arrival - (obs["time"] + geometry.travel)[:, None, :]).clamp(-1.0, 1.0)
        flight = (to_node + geometry.back[:, None, :]) * cfg.area_km / geometry.range_km[:, :, None].clamp_min(1e-6)
        margin = (peers[..., 2:3] - flight).clamp(-1.0, 1.0)
        packages = peers[..., 3:4].expand_as(lead)
        busy = (peers[..., 4:5] - obs["time"][:, :, None]).clamp_min(0.0).expand_as(lead)
        return torch.stack([lead, packages, margin, busy], dim=-1), competing

    def peer_race_summary(self, obs: dict[str, torch.Tensor], geometry: NodeGeometry) -> torch.Tensor:
        """(B, N+1, 2 W): per node, the mean and the max over competing peers of each peer's embedded race
        (:meth:`peer_race_inputs` through a small MLP, W = :data:`PEER_RACE_WIDTH`); zeros where no peer
        competes and at the depot."""
        inputs, competing = self.peer_race_inputs(obs, geometry)
        embedded = self.peer_race(inputs)  # (B, R, N+1, W)
        weight = competing[:, :, None, None].to(embedded.dtype)
        count = weight.sum(dim=1)  # (B, 1, 1)
        mean = (embedded * weight).sum(dim=1) / count.clamp_min(1.0)
        peak = embedded.masked_fill(weight == 0, -1e4).amax(dim=1) * (count > 0)
        summary = torch.cat([mean, peak], dim=-1)
        return torch.cat([torch.zeros_like(summary[:, :1]), summary[:, 1:]], dim=1)

    def pointer_bias(self, obs: dict[str, torch.Tensor]) -> torch.Tensor | None:
        """(B, N+1) per-node scores the decision MLP adds to the pointer's (None without decision features)."""
        if self.decision_mlp is None:
            return None
        geometry = self.node_geometry(obs)
        features = self.decision_features(obs, geometry)
        if self.peer_race is not None:
            features = torch.cat([features, self.peer_race_summary(obs, geometry)], dim=-1)
        return self.decision_mlp(features).squeeze(-1)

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
        logits, context, graph = self._pointer(encoding, obs, instance)
        value = self.critic(torch.cat([context, graph], dim=-1)).squeeze(-1)
        return logits, value

    def task_logits(self, encoding: Encoding, obs: dict[str, torch.Tensor],
                    instance: torch.Tensor | None = None) -> torch.Tensor:
        """The masked task logits (B, N+1) of :meth:`decode` without the critic: what acting needs
        (evaluation, the self-improvement rounds' rollouts)."""
        return self._pointer(encoding, obs, instance)[0]

    def _pointer(self, encoding: Encoding, obs: dict[str, torch.Tensor],
                 instance: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(task logits (B, N+1), context vectors (B, D), graph embeddings (B, D))."""
        graph = encoding.graph if instance is None else encoding.graph[instance]
        context = self.context_vector(graph, obs)
        logits = self.decoder(context, encoding.projected, obs["mask"].bool(), instance, self.pointer_bias(obs))
        return logits, context, graph

    def forward(self, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        return self.decode(self.encode(obs), obs)
