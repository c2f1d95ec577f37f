"""The CPU preview renderer: the scene schema, analytic geometry, the stage pipeline and its stages."""

# Importing the stages registers them and their scene keys, so that every entry point
# (fourtex.preview.scene, fourtex.preview.pipeline) sees the whole schema and pipeline.
from fourtex.preview import stages  # noqa: E402,F401
