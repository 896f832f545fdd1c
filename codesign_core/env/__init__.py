"""MRTA-Flood: instance generator, batched core, observation, gymnasium env and SB3 VecEnv."""

from codesign_core.env.core import BatchedMRTAFlood, EnvSpec
from codesign_core.env.instance import InstanceSpec, generate_instances

ENV_ID = "MRTAFlood-v0"


def register_envs() -> None:
    """Register ``MRTAFlood-v0`` with gymnasium (idempotent).

    As registered, a forbidden action (one the observation's ``mask`` rules out) ends the episode with the
    reward earned so far and ``info["invalid_action"] = True`` (``invalid_action="terminate"``): what
    gymnasium's and SB3's env checkers, which sample actions at random, expect. Pass
    ``invalid_action="raise"`` to ``gymnasium.make`` to have it raise instead (a bug-finding mode).
    """
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(ENV_ID, entry_point="codesign_core.env.gym_env:MRTAFloodEnv",
                           kwargs={"invalid_action": "terminate"})


__all__ = ["ENV_ID", "BatchedMRTAFlood", "EnvSpec", "InstanceSpec", "generate_instances", "register_envs"]
