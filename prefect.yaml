# Prefect project file. Deployments (nightly dataset regeneration, the
# train/evaluate pipeline) are added with the flows they run.
name: affordance-factory
prefect-version: 3.9.4

deployments: []
