// deferred_box.frag -- fourtex's deferred texturing pass with fourtex_trilinear (include fourtex_trilinear.glsl first).
//
// G-buffer as in deferred_fourier.frag (gb_jacobian, gb_texel, gb_fraction); ftx_box is
// the box pyramid, its sampler trilinear (gl-trilinear) or anisotropic (gl-aniso);
// ftx_sigma the Gaussian pixel filter in pixels. Output: RGBA32F.

uniform sampler2D ftx_box;
uniform float ftx_sigma;
uniform sampler2D gb_jacobian;
uniform highp isampler2D gb_texel;
uniform sampler2D gb_fraction;
out vec4 fragment;

void main()
{
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 j = texelFetch(gb_jacobian, p, 0);
    fragment = fourtex_trilinear_texel(ftx_box, texelFetch(gb_texel, p, 0).xy, texelFetch(gb_fraction, p, 0).xy,
                                       mat2(j.xy, j.zw), ftx_sigma);
}
