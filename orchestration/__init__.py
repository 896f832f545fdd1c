"""The plumbing under the flows. It imports ``codesign_core`` and the libraries, never ``tasks``, ``flows`` or the
command line.

- where Prefect tasks run: ``executors``, ``interruptible_runners``;
- how Ray starts (``ray_cluster``) and the Ray rollout VecEnv (``ray_rollouts``);
- which Prefect server a command reports to: ``prefect_api``;
- how cached task results are stored (JSON and Parquet, never pickle): ``task_results``;
- the services a command needs: ``services``; how an interrupt stops everything: ``interrupts``.
"""
