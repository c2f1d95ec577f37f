"""Sampling a texture at pixel footprints: the Texture, closed-form footprints, the filter registry and the
OpenImageIO peers."""
