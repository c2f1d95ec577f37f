"""The render stages. Each module registers its stage (and its scene keys) when imported.

A new stage joins by being added to this list (docs/architecture.md, "Adding a render
stage"). Their orders and phases are the registry's
(:func:`fourtex.preview.pipeline.registered_stages`); stages do not import each other.
"""

from fourtex.preview.stages import bump, composite, dof, geometry, lighting, texture  # noqa: F401
