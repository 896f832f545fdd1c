"""Policy network (docs/design.md §6): shapes, masking, permutation equivariance, talent outputs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from codesign_core.env.core import BatchedMRTAFlood, EnvSpec
from codesign_core.env.instance import InstanceSpec
from codesign_core.env.observation import Observer
from codesign_core.policy.gcapcn import GCAPCNEncoder, node_adjacency
from codesign_core.policy.network import ActorCritic, PolicyConfig


def observations(n_tasks=20, n_uavs=3, batch=4, steps=3):
    core = BatchedMRTAFlood(EnvSpec(InstanceSpec(n_tasks, n_uavs)), batch)
    core.reset(np.arange(batch), (9.4, 33.0, 3))
    observer = Observer(core)
    observer.refresh_static(np.arange(batch))
    rng = np.random.default_rng(0)
    for _ in range(steps):
        core.step(np.where(core.mask, rng.random(core.mask.shape), -1).argmax(axis=1))
    return {k: torch.as_tensor(v) for k, v in observer.observe().items()}


def test_shapes_and_value():
    torch.manual_seed(0)
    net = ActorCritic(PolicyConfig(width=32, heads=4))
    obs = observations()
    logits, value = net(obs)
    assert logits.shape == (4, 21) and value.shape == (4,)
    assert torch.isfinite(value).all()


def test_masked_actions_get_probability_exactly_zero():
    torch.manual_seed(0)
    net = ActorCritic(PolicyConfig(width=32, heads=4))
    obs = observations()
    probs = torch.softmax(net(obs)[0], dim=-1)
    mask = obs["mask"].bool()
    assert (probs[~mask] == 0).all()
    torch.testing.assert_close(probs.sum(-1), torch.ones(4))


def test_encoder_is_permutation_equivariant_over_tasks():
    torch.manual_seed(0)
    encoder = GCAPCNEncoder(width=32).double()
    features = torch.rand(2, 15, 3, dtype=torch.float64)
    perm = torch.randperm(15)
    out = encoder(features, node_adjacency(features))
    out_perm = encoder(features[:, perm], node_adjacency(features[:, perm]))
    torch.testing.assert_close(out[:, perm], out_perm)


def test_encoder_uses_true_laplacian_powers_and_configured_depth():
    encoder = GCAPCNEncoder(width=8, moments=3, hops=3, layers=2)
    assert len(encoder.layers) == 2
    assert encoder.layers[0].project.in_features == 8 * 3 * 4  # P x (K + 1) capsules
    with pytest.raises(ValueError):
        GCAPCNEncoder(layers=0)


def test_talent_outputs_lie_in_the_unit_square_and_get_gradients():
    torch.manual_seed(0)
    net = ActorCritic(PolicyConfig(width=16, heads=2))
    mean = net.talents.mean()
    assert mean.shape == (2,) and ((mean >= 0) & (mean <= 1)).all()
    sample = net.talents.distribution(5).sample()
    assert sample.shape == (5, 2)
    net.talents.distribution(5).log_prob(sample).sum().backward()
    assert net.talents.hidden_bias.grad is not None and net.talents.log_std.grad is not None


def test_encoding_can_be_cached_and_reused():
    torch.manual_seed(0)
    net = ActorCritic(PolicyConfig(width=32, heads=4))
    obs = observations()
    encoding = net.encode(obs)
    logits_cached, value_cached = net.decode(encoding, obs)
    logits, value = net(obs)
    torch.testing.assert_close(logits_cached, logits)
    torch.testing.assert_close(value_cached, value)


def test_grouped_decoding_equals_per_decision_decoding():
    torch.manual_seed(0)
    net = ActorCritic(PolicyConfig(width=32, heads=4)).double()
    obs = {k: v.double() if v.is_floating_point() else v for k, v in observations(batch=6).items()}
    per_row = net.decode(net.encode(obs), obs)
    # rows 0-2 and 3-5 are made to share instances 0 and 1 (same static features)
    shared = {**obs, "task_features": obs["task_features"][[0, 0, 0, 1, 1, 1]],
              "depot": obs["depot"][[0, 0, 0, 1, 1, 1]], "adjacency": obs["adjacency"][[0, 0, 0, 1, 1, 1]]}
    expected = net.decode(net.encode(shared), shared)
    encoding = net.encode({k: v[[0, 3]] for k, v in shared.items()})
    grouped = net.decode(encoding, shared, torch.tensor([0, 0, 0, 1, 1, 1]))
    for a, b in zip(grouped, expected):
        torch.testing.assert_close(a, b)
    assert per_row[0].shape == grouped[0].shape


def test_the_peer_lead_is_the_first_competing_peers_arrival_minus_the_deciding_uavs():
    net = ActorCritic(PolicyConfig(width=16, heads=2, peer_arrival_feature=True))
    obs = observations(n_tasks=12, n_uavs=3, batch=4, steps=5)
    features = net.decision_features(obs)
    assert features.shape == (4, 13, 4)
    o = {key: value.double().numpy() for key, value in obs.items()}
    speed = o["talents"][:, 1] * 80.0 / 5.0 * 2.0  # area sides per horizon
    for b in range(4):
        nodes = np.vstack([o["depot"][b], o["task_features"][b, :, :2]])
        mine = o["time"][b, 0] + np.linalg.norm(nodes - o["uav"][b, :2], axis=1) / speed[b]
        peers = [p for p in o["peers"][b] if p[5] * p[6] > 0 and p[3] > 0]
        first = np.min([p[4] + np.linalg.norm(nodes - p[:2], axis=1) / speed[b] for p in peers], axis=0) \
            if peers else np.full(13, np.inf)
        expected = np.clip(first - mine, -1.0, 1.0)
        expected[0] = 0.0
        np.testing.assert_allclose(features[b, :, 3].numpy(), expected, atol=1e-5)
    single = observations(n_tasks=12, n_uavs=1, batch=2, steps=3)  # a single robot races no one
    torch.testing.assert_close(net.decision_features(single)[:, 1:, 3], torch.ones(2, 12))
    logits, value = net(obs)
    assert torch.isfinite(value).all() and logits.shape == (4, 13)


def test_decision_features_are_distance_slack_and_range_margin():
    net = ActorCritic(PolicyConfig(width=16, heads=2))
    obs = observations(n_tasks=10, n_uavs=2, batch=3, steps=0)
    features = net.decision_features(obs)
    assert features.shape == (3, 11, 3)
    # at t = 0 every UAV is at the depot: zero distance to node 0, full range margin there
    torch.testing.assert_close(features[:, 0, 0], torch.zeros(3))
    torch.testing.assert_close(features[:, 0, 2], torch.ones(3))
    allowed = obs["mask"][:, 1:].bool()
    assert (features[:, 1:, 2][allowed] >= -1e-5).all() and (features[:, 1:, 1][allowed] >= -1e-5).all()


def test_the_peer_lead_needs_the_decision_features_and_the_quick_team_takes_it():
    from pydantic import ValidationError

    from codesign_core.config import TrainingConfig, resolve_config

    with pytest.raises(ValidationError, match="needs decision_features"):
        TrainingConfig(network={"decision_features": False, "peer_arrival_feature": True})
    quick = resolve_config("quick")
    assert quick.for_case("mrta").training.network.peer_arrival_feature
    assert not quick.for_case("srta").training.network.peer_arrival_feature  # a single robot races no peer
    assert not resolve_config("paper").training.network.peer_arrival_feature  # the paper's network


def test_the_task_density_counts_the_tasks_the_decider_may_take_near_each_node():
    from codesign_core.policy.network import DENSITY_RADIUS, DENSITY_SCALE

    net = ActorCritic(PolicyConfig(width=16, heads=2, peer_arrival_feature=True, task_density_feature=True))
    obs = observations(n_tasks=30, n_uavs=3, batch=3, steps=6)
    features = net.decision_features(obs)
    assert features.shape == (3, 31, 5)
    o = {key: value.double().numpy() for key, value in obs.items()}
    for b in range(3):
        tasks = o["task_features"][b, :, :2]
        allowed = o["mask"][b, 1:] > 0
        for j in range(30):
            near = np.linalg.norm(tasks - tasks[j], axis=1) <= DENSITY_RADIUS
            near[j] = False
            assert np.isclose(features[b, j + 1, 4].item(), min(np.sum(near & allowed) / DENSITY_SCALE, 1.0), atol=1e-6)
    torch.testing.assert_close(features[:, 0, 4], torch.zeros(3))


def test_the_peer_race_summary_pools_every_competing_peers_race_to_each_task():
    from codesign_core.policy.network import PEER_RACE_WIDTH

    torch.manual_seed(0)
    net = ActorCritic(PolicyConfig(width=16, heads=2, peer_arrival_feature=True, peer_race_summary=True))
    obs = observations(n_tasks=12, n_uavs=4, batch=3, steps=7)
    geometry = net.node_geometry(obs)
    inputs, _ = net.peer_race_inputs(obs, geometry)
    assert inputs.shape == (3, 4, 13, 4)
    summary = net.peer_race_summary(obs, geometry)
    assert summary.shape == (3, 13, 2 * PEER_RACE_WIDTH)
    o = {key: value.double().numpy() for key, value in obs.items()}
    speed = o["talents"][:, 1] * 80.0 / 5.0 * 2.0  # area sides per horizon
    range_sides = o["talents"][:, 0] * 40.0 / 5.0  # area sides per full range
    for b in range(3):
        nodes = np.vstack([o["depot"][b], o["task_features"][b, :, :2]])
        mine = o["time"][b, 0] + np.linalg.norm(nodes - o["uav"][b, :2], axis=1) / speed[b]
        back = np.linalg.norm(nodes - o["depot"][b], axis=1)
        rows = []
        for u, p in enumerate(o["peers"][b]):
            to_node = np.linalg.norm(nodes - p[:2], axis=1)
            lead = np.clip(p[4] + to_node / speed[b] - mine, -1, 1)
            margin = np.clip(p[2] - (to_node + back) / range_sides[b], -1, 1)
            expected = np.stack([lead, np.full(13, p[3]), margin, np.full(13, max(p[4] - o["time"][b, 0], 0))], -1)
            np.testing.assert_allclose(inputs[b, u].double().numpy(), expected, atol=1e-5)
            if p[5] * p[6] > 0 and p[3] > 0:
                rows.append(net.peer_race(inputs[b, u]).detach())
        if rows:  # the mean and max of the competing peers' embeddings, zeros at the depot
            stacked = torch.stack(rows)
            torch.testing.assert_close(summary[b, 1:], torch.cat([stacked.mean(0), stacked.amax(0)], -1)[1:])
        else:
            torch.testing.assert_close(summary[b], torch.zeros_like(summary[b]))
        torch.testing.assert_close(summary[b, 0], torch.zeros(2 * PEER_RACE_WIDTH))
    single = observations(n_tasks=12, n_uavs=1, batch=2, steps=3)  # no peer: no race, zeros
    torch.testing.assert_close(net.peer_race_summary(single, net.node_geometry(single)),
                               torch.zeros(2, 13, 2 * PEER_RACE_WIDTH))
    logits, value = net(obs)
    assert torch.isfinite(logits[obs["mask"].bool()]).all() and torch.isfinite(value).all()
    logits[obs["mask"].bool()].sum().backward()  # the summary's MLP learns through the pointer
    assert net.peer_race[0].weight.grad is not None and net.peer_race[0].weight.grad.abs().sum() > 0


def test_task_logits_are_decodes_logits_without_the_critic():
    torch.manual_seed(0)
    net = ActorCritic(PolicyConfig(width=32, heads=4, peer_arrival_feature=True))
    obs = observations(batch=5)
    encoding = net.encode(obs)
    torch.testing.assert_close(net.task_logits(encoding, obs), net.decode(encoding, obs)[0], rtol=0, atol=0)
