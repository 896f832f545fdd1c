"""Stage a-b and the end of the pipeline: what a UAV can do (talents) from its morphology, the talent Pareto
front, the boundary model that decodes the policy's talent action, the fixed-talent baselines and the
morphology that realizes learned talents (paper sections 2.A-B, 3.B, 4.E).
"""
