// fourtex_trilinear.glsl -- the conventional box pyramid through the GPU's own filter (fourtex docs/gpu.md).
//
// Include after "#version 450 core" or "#version 300 es". No uniforms; the sampler is
// an argument:
//
//   vec4 fourtex_trilinear(sampler2D box, vec2 st, vec2 dst_dx, vec2 dst_dy, float sigma)
//   vec4 fourtex_trilinear_texel(sampler2D box, ivec2 texel, vec2 fraction, mat2 J, float sigma)
//   vec2 fourtex_texel_st(ivec2 texel, vec2 fraction, ivec2 size)
//
// box: the box-filtered MIP pyramid (what maketx builds; every level uploaded), wrap
// REPEAT, min filter LINEAR_MIPMAP_LINEAR, mag filter LINEAR. Max anisotropy 1 gives
// trilinear filtering (fourtex's "gl-trilinear"); 16 gives the hardware's anisotropic
// filter ("gl-aniso"). The derivatives are scaled by 2 sigma, the level rule of
// fourtex's CPU trilinear filter (sigma = 0.5 leaves them as they are). The GPU then
// picks LOD = log2 of the longer derivative vector in texels (OpenGL 4.5 section 8.14),
// where the CPU filter takes the footprint's major singular value l1: for a footprint
// with unequal axes the GPU's LOD is lower by at most 0.5 (l1 <= sqrt(2) times the
// longer column of J). st is normalised (texel x centred at s = (x + 0.5) / W; t runs
// down the image); texel/fraction/J are as in fourtex_fourier.glsl.

#ifdef GL_ES
precision highp float;
precision highp int;
precision highp sampler2D;
#endif

vec4 fourtex_trilinear(sampler2D box, vec2 st, vec2 dst_dx, vec2 dst_dy, float sigma)
{
    return textureGrad(box, fract(st), (2.0 * sigma) * dst_dx, (2.0 * sigma) * dst_dy);
}

// st of level-0 texel `texel` (any int) plus `fraction`, the texel wrapped exactly first, so
// large coordinates lose nothing before the lookup.
vec2 fourtex_texel_st(ivec2 texel, vec2 fraction, ivec2 size)
{
    ivec2 q = ivec2((texel.x >= 0 ? texel.x : -texel.x) % size.x, (texel.y >= 0 ? texel.y : -texel.y) % size.y);
    q = ivec2(texel.x >= 0 || q.x == 0 ? q.x : size.x - q.x, texel.y >= 0 || q.y == 0 ? q.y : size.y - q.y);
    return (vec2(q) + fraction + 0.5) / vec2(size);
}

vec4 fourtex_trilinear_texel(sampler2D box, ivec2 texel, vec2 fraction, mat2 J, float sigma)
{
    ivec2 size = textureSize(box, 0);
    vec2 fsize = vec2(size);
    vec2 st = fourtex_texel_st(texel, fraction, size);
    return textureGrad(box, st, (2.0 * sigma) * J[0] / fsize, (2.0 * sigma) * J[1] / fsize);
}
