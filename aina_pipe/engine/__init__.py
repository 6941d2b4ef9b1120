"""The pipeline engine: DAG, cache keys, content-addressed Zarr store, runner, executors.

It knows nothing of hands, robots or cameras and imports no domain module.
"""
