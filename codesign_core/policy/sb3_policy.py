"""Stable-Baselines3 policy wrapping :class:`ActorCritic` with the hybrid talent/task distribution.

Extends ``ActorCriticPolicy`` by subclassing (``_build``, ``forward``, ``evaluate_actions``,
``get_distribution``, ``predict_values``); no SB3 code is copied. ``codesign=False`` disables the talent
network (fixed-talent baselines): its parameters then receive no gradient and stay out of the optimizer.
"""

from __future__ import annotations

import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from codesign_core.policy.distribution import HybridTalentTaskDistribution
from codesign_core.policy.network import ActorCritic, Encoding, PolicyConfig


class TalentInfusedPolicy(ActorCriticPolicy):
    def __init__(self, observation_space, action_space, lr_schedule, policy_config: PolicyConfig = PolicyConfig(),
                 codesign: bool = True, talent_log_prob_every_decision: bool = False, **kwargs):
        self.policy_config = policy_config
        self.codesign = codesign
        self.talent_log_prob_every_decision = talent_log_prob_every_decision
        kwargs.setdefault("ortho_init", False)
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _get_constructor_parameters(self) -> dict:
        data = super()._get_constructor_parameters()
        data.update(policy_config=self.policy_config, codesign=self.codesign,
                    talent_log_prob_every_decision=self.talent_log_prob_every_decision)
        return data

    def _build(self, lr_schedule) -> None:
        self.net = ActorCritic(self.policy_config)
        self._rollout_cache: dict[int, tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = {}
        self._rollout_cache_version: tuple[int, ...] | None = None
        self._net_parameters = tuple(self.net.parameters())
        self.action_dist = HybridTalentTaskDistribution(self.talent_log_prob_every_decision and self.codesign)
        params = [p for name, p in self.net.named_parameters() if self.codesign or not name.startswith("talents.")]
        if not self.codesign:
            self.net.talents.requires_grad_(False)
        self.optimizer = self.optimizer_class(params, lr=lr_schedule(1), **self.optimizer_kwargs)

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _tensors(obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {key: value if key == "episode_id" else value.float() for key, value in obs.items()}

    def _encode(self, obs: dict[str, torch.Tensor]):
        """Encode each instance once: rows with the same ``episode_id`` share one encoding.

        Returns (encoding of the distinct instances, (B,) instance index of each row or None).

        During rollouts (no gradient) encodings are also kept across calls, one per running episode, for as
        long as the network's parameters are unchanged: any in-place change of a parameter (an optimizer
        step, ``load_state_dict``) drops them, so episodes running across a PPO update are re-encoded with
        the new parameters and the log-probs stored for PPO belong to the policy it updates (ratio 1).
        """
        if "episode_id" not in obs:
            return self.net.encode(obs), None
        ids = obs["episode_id"][:, 0].long()
        unique, inverse = torch.unique(ids, return_inverse=True)
        first = torch.full((unique.numel(),), ids.numel(), dtype=torch.long, device=ids.device)
        first = first.scatter_reduce(0, inverse, torch.arange(ids.numel(), device=ids.device), reduce="amin")
        if torch.is_grad_enabled():
            return self.net.encode({k: v[first] for k, v in obs.items()}), inverse
        version = self._parameter_version()
        if version != self._rollout_cache_version:
            self._rollout_cache.clear()
            self._rollout_cache_version = version
        cache = self._rollout_cache
        keys = unique.tolist()
        features = obs["task_features"][first]
        # a cached encoding is reused only for the very same instance (ids restart in a new VecEnv)
        missing = [i for i, key in enumerate(keys) if key not in cache or not torch.equal(cache[key][2], features[i])]
        if missing:
            rows = first[missing]
            fresh = self.net.encode({k: v[rows] for k, v in obs.items()})
            for j, i in enumerate(missing):
                cache[keys[i]] = (fresh.projected[j], fresh.graph[j], features[i])
        for key in set(cache) - set(keys):  # episodes that ended
            del cache[key]
        rows = [keys[i] for i in inverse.tolist()]  # one encoding row per decision (a handful in rollouts)
        projected = torch.stack([cache[key][0] for key in rows])
        graph = torch.stack([cache[key][1] for key in rows])
        return Encoding(projected, graph), None

    def _parameter_version(self) -> tuple[int, ...]:
        """In-place version counter and storage of every network parameter: changes whenever one does
        (optimizer steps and ``load_state_dict`` modify parameters in place; ``.to()`` moves their data)."""
        return tuple(v for p in self._net_parameters for v in (p._version, p.data_ptr()))

    def _distribution(self, obs: dict[str, torch.Tensor]):
        obs = self._tensors(obs)
        encoding, instance = self._encode(obs)
        logits, values = self.net.decode(encoding, obs, instance)
        batch = logits.shape[0]
        talents = self.net.talents
        flag = obs["first_decision"][:, 0] if self.codesign else torch.zeros(batch, device=logits.device)
        mean = talents.mean().expand(batch, -1)
        std = talents.log_std.exp().expand(batch, -1)
        return self.action_dist.proba_distribution(logits, mean, std, flag), values

    # ------------------------------------------------------------------ SB3 interface
    def forward(self, obs, deterministic: bool = False):
        distribution, values = self._distribution(obs)
        actions = distribution.get_actions(deterministic=deterministic)
        return actions, values.unsqueeze(-1), distribution.log_prob(actions)

    def evaluate_actions(self, obs, actions):
        distribution, values = self._distribution(obs)
        return values.unsqueeze(-1), distribution.log_prob(actions), distribution.entropy()

    def get_distribution(self, obs):
        return self._distribution(obs)[0]

    def predict_values(self, obs):
        return self._distribution(obs)[1].unsqueeze(-1)

    def _predict(self, observation, deterministic: bool = False):
        return self.get_distribution(observation).get_actions(deterministic=deterministic)

    def learned_talents_y(self) -> torch.Tensor:
        """Deterministic talents: the Gaussian mean in [0, 1]^2 (decode with the boundary model)."""
        return self.net.talents.mean().detach()
