# Prefect project file: the data factory's deployments, run by a process work pool.
#
#   prefect work-pool create affordance-process --type process
#   prefect deploy --all                 # from the repository root, with the .venv active
#   prefect worker start --pool affordance-process
#
# Deployments: nightly dataset regeneration, the nightly train/evaluate pipeline, a weekly lifting dataset, and ad
# hoc runs of each flow (generate's for any task).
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

  - name: weekly-lifting
    description: >-
      Regenerate the lifting_pancake dataset every Sunday: the built-in spatula and pencil and a
      Sobol design of 32 variants each, ten trials per variant. A lifting trial takes 0.7 s of a
      core (hammering's: 15 ms), so a first run takes about 5 minutes on two cores; stored
      variants are skipped after it.
    entrypoint: flows/generate.py:generate_dataset
    tags: [dataset, lifting_pancake]
    parameters:
      base_tools: [spatula, pencil]
      method: sobol
      n: 32
      task: lifting_pancake
      dataset: lifting_pancake
    schedules:
      - cron: "0 4 * * 0"
        timezone: UTC
    work_pool: *process_pool

  - name: adhoc
    description: >-
      generate_dataset on demand, for any task, e.g.
      prefect deployment run generate-dataset/adhoc -p base_tools='["fryingpan"]' -p method=sobol -p n=256 -p dataset=pans
      prefect deployment run generate-dataset/adhoc -p base_tools='["ladle"]' -p task=scooping_grains
      (without -p dataset, a task's rows go to its own dataset: default for hammering, else the task's name)
    entrypoint: flows/generate.py:generate_dataset
    tags: [dataset]
    parameters:
      base_tools: [hammer, pencil]
      method: sweep
    work_pool: *process_pool

  - name: nightly-train-evaluate
    description: >-
      The train/evaluate pipeline at 03:00, after the night's dataset: regenerate the default
      dataset (stored variants are skipped), retrain the thesis' HO, HP+I and HP-I into the model
      registry. Add -p tools_dir=... -p labels_csv=... -p out_dir=... to also write an evaluation report.
    entrypoint: flows/pipeline.py:regenerate_train_evaluate
    tags: [dataset, train, evaluate]
    parameters:
      base_tools: [hammer, pencil]
      method: sweep
      dataset: default
    schedules:
      - cron: "0 3 * * *"
        timezone: UTC
    work_pool: *process_pool

  - name: train-adhoc
    description: >-
      train_predictors on demand, e.g. ours with class folds on the broad dataset:
      prefect deployment run train-predictors/train-adhoc -p dataset=broad -p predictors='["MB+IM"]' -p folds=5
    entrypoint: flows/train.py:train_predictors
    tags: [train]
    parameters:
      dataset: default
    work_pool: *process_pool

  - name: evaluate-adhoc
    description: >-
      evaluate_predictors on demand, e.g. on ToolWeb (another task: -p task=lifting_pancake with its
      labels_csv, groundtruth_lifting_pancake.csv, and out_dir):
      prefect deployment run evaluate-predictors/evaluate-adhoc -p tools_dir=../shared/data/toolweb
      -p labels_csv=../shared/data/toolweb/groundtruth_hammering_nail.csv -p out_dir=reports/toolweb
    entrypoint: flows/evaluate.py:evaluate_predictors
    tags: [evaluate]
    parameters:
      tools_dir: ../shared/data/toolweb
      labels_csv: ../shared/data/toolweb/groundtruth_hammering_nail.csv
      out_dir: reports/toolweb
      task: hammering
    work_pool: *process_pool
