"""Pixels and bytes on disk: image reading and writing through OpenImageIO, sRGB, hashing and atomic writes."""
