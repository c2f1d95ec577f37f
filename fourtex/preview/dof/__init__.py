"""Depth of field (docs/dof.md): thin-lens circles of confusion, the layered A-buffer / b-buffer method, the
gather baseline and the lens-sampled reference."""
