"""Batch jobs over folders of textures: discovery, the per-texture jobs, executors and the report."""
