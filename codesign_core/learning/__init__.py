"""Stage c: talent-infused PPO training, its behaviour-cloning warm start, checkpoints, a trained policy as an
evaluation policy, and the studies built on training (ablations, nested co-design).
"""
