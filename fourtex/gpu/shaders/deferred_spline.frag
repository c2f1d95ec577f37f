// deferred_spline.frag -- fourtex's deferred texturing pass with fourtex_spline (include fourtex_spline.glsl first).
//
// One fragment per texture lookup, as deferred_fourier.frag: the G-buffer holds, per lookup,
//   gb_jacobian  RGBA32F  (du/dX, dv/dX, du/dY, dv/dY), level-0 texels per pixel
//   gb_texel     RG32I    integer level-0 texel (any int; wrapped exactly by the shader)
//   gb_fraction  RG32F    fraction in [0, 1)
// plus the spline bundle: sps_coefs, sps_sets, sps_bins, sps_resp and the FourtexSpline block.
// Output: RGBA32F, the filtered channels.

uniform sampler2D sps_coefs;
uniform sampler2D sps_sets;
uniform highp isampler2D sps_bintab;
uniform sampler2D sps_resp;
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
    fragment = fourtex_spline_texel(sps_coefs, sps_sets, sps_bintab, sps_resp, texel, fraction, mat2(j.xy, j.zw));
}
