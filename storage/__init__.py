"""Dataset and model storage: every read and write of datasets and trained predictors.

Tool files themselves are read by :mod:`affordance_core.io`. ``dataset``: the
Parquet store of simulated variants; ``variants``: variant tables. The model
registry for trained predictors arrives with training.
"""
