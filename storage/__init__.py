"""Dataset and model storage: every read and write of datasets and trained predictors.

Tool files themselves are read by :mod:`affordance_core.io`. The Parquet
dataset store and the model registry arrive with the data factory (issue 5).
"""
