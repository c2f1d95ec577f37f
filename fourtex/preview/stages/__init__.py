"""The render stages. Each module registers its stage (and its scene keys) when imported.

A new stage joins by being added to this list (docs/architecture.md, "Adding a render
stage"). Orders: 10 geometry, 20 texture, 25 flat, 30 bump, 40 lighting, 80 composite,
90 depth of field.
"""

from fourtex.preview.stages import bump, composite, dof, geometry, lighting, texture  # noqa: F401
