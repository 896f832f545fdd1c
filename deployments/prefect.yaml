# Prefect deployments of the reproduction (work pool "codesign", type process).
#   prefect work-pool create codesign --type process
#   prefect deploy --all --prefect-file deployments/prefect.yaml     # from the repository root
#   prefect worker start --pool codesign
#   prefect deployment run 'reproduce-preset/quick-on-demand'
name: codesign
prefect-version: 3.9.1

deployments:
  - name: quick-on-demand
    entrypoint: flows/reproduce.py:reproduce_preset
    parameters: { preset: quick, out_dir: runs/quick-on-demand }
    work_pool: { name: codesign }

  - name: paper-weekly
    entrypoint: flows/reproduce.py:reproduce_preset
    parameters: { preset: paper, out_dir: runs/paper-weekly }
    schedules:
      - cron: "0 2 * * 0"   # Sundays 02:00
        timezone: UTC
    work_pool: { name: codesign }
