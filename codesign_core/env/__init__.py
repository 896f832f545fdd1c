"""MRTA-Flood: instance generator, batched core, observation, gymnasium env and SB3 VecEnv."""

from codesign_core.env.core import BatchedMRTAFlood, EnvSpec
from codesign_core.env.instance import InstanceSpec, generate_instances

ENV_ID = "MRTAFlood-v0"


def register_envs() -> None:
    """Register ``MRTAFlood-v0`` with gymnasium (idempotent)."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(ENV_ID, entry_point="codesign_core.env.gym_env:MRTAFloodEnv")


__all__ = ["ENV_ID", "BatchedMRTAFlood", "EnvSpec", "InstanceSpec", "generate_instances", "register_envs"]
