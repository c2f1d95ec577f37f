// deferred_fourier.frag -- fourtex's deferred texturing pass with fourtex_fourier (include fourtex_fourier.glsl first).
//
// One fragment per texture lookup: the CPU traced the scene and stored, per lookup, its
// Jacobian, its level-0 texel and its fraction in three G-buffer textures of the
// framebuffer's size (all read with texelFetch at gl_FragCoord):
//   gb_jacobian  RGBA32F  (du/dX, dv/dX, du/dY, dv/dY), level-0 texels per pixel
//   gb_texel     RG32I    integer level-0 texel (any int; wrapped exactly by the shader)
//   gb_fraction  RG32F    fraction in [0, 1)
// plus the bundle: ftx_harsh, ftx_sets and the FourtexBundle block (fourtex_fourier.glsl).
// Output: RGBA32F, the filtered channels. With FOURTEX_DEFERRED_ST defined the pass
// calls the float-st form instead (st = (texel + fraction + 0.5) / size in float32):
// the precision test shows what that form loses at large coordinates.

uniform sampler2D ftx_harsh;
uniform sampler2D ftx_sets;
uniform sampler2D gb_jacobian;
uniform highp isampler2D gb_texel;
uniform sampler2D gb_fraction;
out vec4 fragment;

void main()
{
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 j = texelFetch(gb_jacobian, p, 0);
    ivec2 texel = texelFetch(gb_texel, p, 0).xy;
    vec2 fraction = texelFetch(gb_fraction, p, 0).xy;
#ifdef FOURTEX_DEFERRED_ST
    vec2 size = vec2(ftx_size.xy);
    vec2 st = (vec2(texel) + fraction + 0.5) / size;
    fragment = fourtex_fourier(ftx_harsh, ftx_sets, st, j.xy / size, j.zw / size);
#else
    fragment = fourtex_fourier_texel(ftx_harsh, ftx_sets, texel, fraction, mat2(j.xy, j.zw));
#endif
}
