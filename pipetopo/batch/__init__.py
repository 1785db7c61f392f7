"""Batch runs over an archive of missions: discovery, manifest, executors, the batch loop."""
