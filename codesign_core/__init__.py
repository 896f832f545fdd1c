"""codesign_core: the science of the co-design pipeline (pure functions; no Prefect, no Ray).

Importing it registers the gymnasium environment ``MRTAFlood-v0``.
"""

from codesign_core.env import register_envs

register_envs()
