"""Batch runs over an archive of missions: discovery, manifest, executors, the batch loop."""

# Where missions run (--executor): here, so the CLI reads it without importing the machinery.
EXECUTORS = ("local", "dask")
