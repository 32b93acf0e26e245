# Prefect project file: the data factory's deployments, run by a process work pool.
#
#   prefect work-pool create affordance-process --type process
#   prefect deploy --all                 # from the repository root, with the .venv active
#   prefect worker start --pool affordance-process
#
# The train/evaluate pipeline is added here with its flows (a later issue).
name: affordance-factory
prefect-version: 3.9.4

# The worker runs flows from the checkout that deployed them.
pull:
  - prefect.deployments.steps.set_working_directory:
      directory: "{{ $PWD }}"

definitions:
  work_pool: &process_pool
    name: affordance-process
    work_queue_name: default

deployments:
  - name: nightly-default
    description: >-
      Regenerate the default dataset every night: sweeps of the built-in hammer and pencil,
      ten trials per variant. Variants already stored are skipped, so a night with no change
      in the simulator or the tools costs seconds.
    entrypoint: flows/generate.py:generate_dataset
    tags: [dataset]
    parameters:
      base_tools: [hammer, pencil]
      method: sweep
      dataset: default
    schedules:
      - cron: "0 2 * * *"
        timezone: UTC
    work_pool: *process_pool

  - name: adhoc
    description: >-
      generate_dataset on demand, e.g.
      prefect deployment run generate-dataset/adhoc -p base_tools='["fryingpan"]' -p method=sobol -p n=256 -p dataset=pans
    entrypoint: flows/generate.py:generate_dataset
    tags: [dataset]
    parameters:
      base_tools: [hammer, pencil]
      method: sweep
      dataset: default
    work_pool: *process_pool
