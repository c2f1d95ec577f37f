// deferred_box.frag -- fourtex's deferred texturing pass with fourtex_trilinear (include fourtex_trilinear.glsl first).
//
// G-buffer as in deferred_fourier.frag (gb_jacobian, gb_texel, gb_fraction); ftx_box is
// the box pyramid, its sampler trilinear (gl-trilinear) or anisotropic (gl-aniso);
// ftx_sigma the Gaussian pixel filter in pixels. Output: RGBA32F.
//
// ftx_block: each lookup owns a block of ftx_block x ftx_block fragments, written to the
// block's first fragment (which also holds the result). Fragment (i, j) of the block samples
// at st + 2 sigma J (i, j) / size, one pixel's footprint apart and not wrapped in between, so
// a driver that takes the filter's footprint from neighbouring fragments (llvmpipe's
// anisotropic filter) sees the lookup's own derivatives 2 sigma J / size. 1: one fragment.

uniform sampler2D ftx_box;
uniform float ftx_sigma;
uniform int ftx_block;
uniform sampler2D gb_jacobian;
uniform highp isampler2D gb_texel;
uniform sampler2D gb_fraction;
out vec4 fragment;

void main()
{
    ivec2 p = ivec2(gl_FragCoord.xy);
    ivec2 o = p % ftx_block;
    ivec2 b = p - o;
    vec4 j = texelFetch(gb_jacobian, b, 0);
    ivec2 size = textureSize(ftx_box, 0);
    vec2 fsize = vec2(size);
    vec2 dx = (2.0 * ftx_sigma) * j.xy / fsize;
    vec2 dy = (2.0 * ftx_sigma) * j.zw / fsize;
    vec2 st = fourtex_texel_st(texelFetch(gb_texel, b, 0).xy, texelFetch(gb_fraction, b, 0).xy, size);
    fragment = textureGrad(ftx_box, st + float(o.x) * dx + float(o.y) * dy, dx, dy);
}
