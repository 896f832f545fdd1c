# Prefect deployments of the reproduction, run by a worker of the process work pool "codesign".
# The same three deployments are served without a worker by `codesign serve` (flows/deployments.py).
# Step by step (from the repository root, with the project installed): see deployments/README.md.
#   codesign ui                                   # shell 1: Prefect server + UI on 127.0.0.1:4200
#   export PREFECT_API_URL=http://127.0.0.1:4200/api
#   prefect work-pool create codesign --type process
#   prefect deploy --all --prefect-file deployments/prefect.yaml
#   prefect worker start --pool codesign          # shell 2
#   prefect deployment run 'reproduce-preset/smoke-on-demand'
name: codesign
prefect-version: 3.9.1

deployments:
  - name: smoke-on-demand
    description: Every stage at tiny budgets (a few minutes); checks the set-up.
    entrypoint: flows/reproduce.py:reproduce_preset
    parameters: { preset: smoke, out_dir: runs/smoke-on-demand }
    concurrency_limit: 1
    work_pool: { name: codesign }

  - name: quick-on-demand
    description: Shows the paper's effect in about 4 hours on 2 cores.
    entrypoint: flows/reproduce.py:reproduce_preset
    parameters: { preset: quick, out_dir: runs/quick-on-demand }
    concurrency_limit: 1
    work_pool: { name: codesign }

  - name: paper-weekly
    description: The paper's budgets, every Sunday 02:00 UTC.
    entrypoint: flows/reproduce.py:reproduce_preset
    parameters: { preset: paper, out_dir: runs/paper-weekly }
    schedules:
      - cron: "0 2 * * 0"
        timezone: UTC
    concurrency_limit: 1
    work_pool: { name: codesign }
