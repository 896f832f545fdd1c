"""Stage d: every policy on the same instances: heuristic rules, the OR-Tools planner (the ceiling), the
evaluation harness, and the over-seeds statistics (IQM, stratified bootstrap, probability of improvement).
"""
