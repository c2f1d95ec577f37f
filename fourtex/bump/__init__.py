"""Super Bump Mapping: normals from maps, exemplar learning, the environment map and lobe shading."""
