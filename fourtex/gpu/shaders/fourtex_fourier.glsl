// fourtex_fourier.glsl -- Fourier texture filtering of a fourtex bundle (fourtex docs/gpu.md).
//
// Include after "#version 450 core" or "#version 300 es" (the same file serves both).
// It declares one uniform block and the functions below; it has no main().
//
//   vec4 fourtex_fourier(sampler2D harsh, sampler2D sets, vec2 st, vec2 dst_dx, vec2 dst_dy)
//   vec4 fourtex_fourier_texel(sampler2D harsh, sampler2D sets, ivec2 texel, vec2 fraction, mat2 J)
//
// Both return the filtered texel: channels 0..C-1 in x, y, z, w (the rest 0), linear
// light, colour premultiplied by alpha as the bundle stores it. fourtex_fourier takes
// normalised coordinates st (texel x has its centre at s = (x + 0.5) / W; t runs down
// the image) and their screen derivatives. fourtex_fourier_texel takes the level-0
// texel coordinate split into an integer texel and a fraction (u = texel + fraction,
// texel centres at integers) and the Jacobian J = d(u, v)/d(X, Y) in level-0 texels per
// pixel, columns J[0] = d(u, v)/dX and J[1] = d(u, v)/dY. Only the split form keeps full
// precision at large coordinates: a float st of 1e6 holds s only to 1/16, but any int
// texel (wrapped exactly here) with a fraction in [0, 1) samples as near the origin.
//
// Textures (bind them to whatever units the engine uses; the samplers are arguments):
//   harsh  the bundle's mip.exr: a float texture (R32F/RG32F/RGB32F/RGBA32F for 1..4
//          channels) with every MIP level uploaded from the file (level L is
//          max(1, floor(W / 2^L)) wide), wrap REPEAT. Read with texelFetch only, so its
//          filtering mode does not matter (the mipmap must be complete).
//   sets   the bundle's freqsets.exr: RGBA32F, one row per bin, texels_per_frequency
//          texels per entry, 1 level, texelFetch only. Entry i of row r starts at texel
//          (i * tpf, r): (kx, ky, Re0, Im0), then (Re1, Im1, Re2, Im2), then (Re3, Im3, 0, 0).
//
// Uniform block FourtexBundle (std140; binding FOURTEX_BUNDLE_BINDING, default 0, in
// GLSL 4.5; ES 3.0 has no binding qualifier: call glUniformBlockBinding):
//   ivec4 ftx_size    W, H (level-0 texels), number of MIP levels, channels C (1..4)
//   ivec4 ftx_bins    angle sectors A, hybrid level K, terms used per set n, texels per frequency
//   vec4  ftx_filter  sigma (Gaussian pixel filter, pixels), sigma^2 / 2, 0, 0
//   ivec4 ftx_count[FOURTEX_MAX_ROWS / 4]   stored entries of row r: ftx_count[r / 4][r % 4]
// Rows are in the bundle's order (level, then sub-level, then sector), so bin (a, L, S)
// is row A * ((L (L + 1) - K (K + 1)) / 2 + S) + a.
//
// The filter (same rules as fourtex's CPU "fourier" filter): the footprint of 2 sigma J
// (singular values l1 >= l2, major-axis angle) gives LOD = clamp(log2 l1, 0, levels - 1);
// the result is the harsh pyramid, bilinear on levels floor(LOD) and floor(LOD) + 1
// blended by frac(LOD), plus the terms of bins (a, L, clamp(floor(log2 l2), 0, L)) of
// both levels with the same weights (levels below K have none), each term
// Re cos(phi) - Im sin(phi), phi = 2 pi (kx u / W + ky v / H), multiplied by its exact
// Gaussian response exp(-(sigma^2 / 2) |J^T omega|^2), omega = 2 pi (kx / W, ky / H).
// Phases are exact modular products: (kx * (texel mod W)) mod W in integers, plus the
// fraction's part, reduced to [-0.5, 0.5] turns before the cosine (W, H <= 32768).
// Even sizes follow the symmetric Nyquist convention (fourtex docs/ground-truths.md): the
// bundle stores a split Nyquist frequency as two entries, kx = -W/2 and kx = +W/2 (or
// ky = -H/2 and +H/2) with half the coefficient each, and they are read as stored. Never
// wrap k into [-W/2, W/2): the halves differ in the fraction's phase and in S_k, and between
// texel centres only their sum is the band-limited interpolant.

#define FOURTEX_LAYOUT_VERSION 1

#ifndef FOURTEX_MAX_ROWS
#define FOURTEX_MAX_ROWS 1024
#endif
#ifndef FOURTEX_BUNDLE_BINDING
#define FOURTEX_BUNDLE_BINDING 0
#endif

#ifdef GL_ES
precision highp float;
precision highp int;
precision highp sampler2D;
layout(std140) uniform FourtexBundle {
#else
layout(std140, binding = FOURTEX_BUNDLE_BINDING) uniform FourtexBundle {
#endif
    ivec4 ftx_size;
    ivec4 ftx_bins;
    vec4 ftx_filter;
    ivec4 ftx_count[FOURTEX_MAX_ROWS / 4];
};

const float FOURTEX_TWO_PI = 6.28318530717958647692;
// Smallest footprint axis in texels (fourtex.sampling.footprint.MIN_AXIS).
const float FOURTEX_MIN_AXIS = 1e-6;

// floor(log2(x)) of a positive normal float, exactly: its binary exponent.
int fourtex_floor_log2(float x)
{
    return ((floatBitsToInt(x) >> 23) & 255) - 127;
}

// x mod n in [0, n) for any int x and n > 0 (GLSL leaves % undefined for negatives).
int fourtex_mod(int x, int n)
{
    int q = (x >= 0 ? x : -x) % n;
    return (x >= 0 || q == 0) ? q : n - q;
}

// a * d - b * c with one rounding error (Kahan's algorithm, fused multiply-add).
float fourtex_det2(float a, float b, float c, float d)
{
#ifdef GL_ES
    return a * d - b * c;
#else
    precise float p = b * c;
    precise float e = fma(-b, c, p);
    precise float f = fma(a, d, -p);
    return f + e;
#endif
}

// Singular values l1 >= l2 of M = [[a, b], [c, d]] and the unit major-axis direction
// e1 (M v1 = l1 e1): Blinn's rotation/reflection split after an exact power-of-two
// scaling, half-angle formulas, l2 = |det| / l1 (fourtex._kernels.linalg.svd2).
void fourtex_svd2(float a, float b, float c, float d, out float l1, out float l2, out vec2 e1)
{
    float amax = max(max(abs(a), abs(b)), max(abs(c), abs(d)));
    if (amax == 0.0) {
        l1 = 0.0;
        l2 = 0.0;
        e1 = vec2(1.0, 0.0);
        return;
    }
    int ex = clamp(fourtex_floor_log2(amax), -126, 126);
    float k = intBitsToFloat((127 - ex) << 23);  // 2^-ex, exact
    a *= k;
    b *= k;
    c *= k;
    d *= k;
    float E = 0.5 * (a + d), F = 0.5 * (a - d), G = 0.5 * (c + b), H = 0.5 * (c - b);
    float Q = sqrt(E * E + H * H), R = sqrt(F * F + G * G);
    vec2 r1 = R > 0.0 ? vec2(F, G) / R : vec2(1.0, 0.0);
    vec2 r2 = Q > 0.0 ? vec2(E, H) / Q : vec2(1.0, 0.0);
    float cs = r1.x * r2.x - r1.y * r2.y;
    float ss = r1.y * r2.x + r1.x * r2.y;
    vec2 h;
    if (cs >= 0.0) {
        h.x = sqrt(0.5 * (1.0 + cs));
        h.y = 0.5 * ss / h.x;
    } else {
        h.y = sqrt(0.5 * (1.0 - cs));
        h.x = 0.5 * ss / h.y;
    }
    e1 = normalize(h);
    float s1 = Q + R;
    l1 = s1 / k;
    l2 = min(abs(fourtex_det2(a, b, c, d)) / s1, s1) / k;
}

// Bilinear lookup of MIP level L at the level-0 position texel + fraction
// (texel in [0, W) x [0, H), fraction in [0, 1)); both axes wrap.
vec4 fourtex_bilinear(sampler2D tex, int level, ivec2 texel, vec2 fraction)
{
    // OpenGL's chain, max(1, floor(W / 2^L)); not textureSize(tex, level), which llvmpipe
    // evaluates once per 2x2 quad when the level varies between its fragments.
    ivec2 size = max(ftx_size.xy >> level, ivec2(1));
    vec2 x = vec2(texel) + fraction;
    if (level > 0) {
        x = (x + 0.5) * (vec2(size) / vec2(ftx_size.xy)) - 0.5;
    }
    vec2 fl = floor(x);
    vec2 f = x - fl;
    ivec2 i0 = ivec2(fl);
    i0 = ivec2(i0.x < 0 ? i0.x + size.x : (i0.x >= size.x ? i0.x - size.x : i0.x),
               i0.y < 0 ? i0.y + size.y : (i0.y >= size.y ? i0.y - size.y : i0.y));
    ivec2 i1 = ivec2(i0.x + 1 == size.x ? 0 : i0.x + 1, i0.y + 1 == size.y ? 0 : i0.y + 1);
    vec4 t00 = texelFetch(tex, i0, level);
    vec4 t01 = texelFetch(tex, ivec2(i1.x, i0.y), level);
    vec4 t10 = texelFetch(tex, ivec2(i0.x, i1.y), level);
    vec4 t11 = texelFetch(tex, i1, level);
    vec4 top = t00 + f.x * (t01 - t00);
    vec4 bot = t10 + f.x * (t11 - t10);
    return top + f.y * (bot - top);
}

// Row of bin (a, L, S).
int fourtex_row(int a, int level, int sub)
{
    int K = ftx_bins.y;
    return ftx_bins.x * ((level * (level + 1) - K * (K + 1)) / 2 + sub) + a;
}

// wgt * sum over the first m entries of row r of S_k (Re cos(phi) - Im sin(phi)).
vec4 fourtex_terms(sampler2D sets, int row, int m, float wgt, mat2 J, ivec2 texel, vec2 fraction)
{
    int W = ftx_size.x, H = ftx_size.y, tpf = ftx_bins.w;
    vec2 inv = 1.0 / vec2(ftx_size.xy);
    vec4 acc = vec4(0.0);
    for (int i = 0; i < m; ++i) {
        vec4 t0 = texelFetch(sets, ivec2(i * tpf, row), 0);
        int kx = int(t0.x), ky = int(t0.y);  // stored exactly (|k| <= W / 2 < 2^24), signs kept
        // Phase in turns: integer part by exact modular products, fraction part in float.
        int mx = ((kx < 0 ? kx + W : kx) * texel.x) % W;
        int my = ((ky < 0 ? ky + H : ky) * texel.y) % H;
        float turns = float(mx) * inv.x + float(my) * inv.y + dot(t0.xy * fraction, inv);
        turns -= floor(turns + 0.5);
        float phi = FOURTEX_TWO_PI * turns;
        vec2 jt = (FOURTEX_TWO_PI * t0.xy * inv) * J;  // J^T omega
        float sk = wgt * exp(-ftx_filter.y * dot(jt, jt));
        float cp = cos(phi) * sk, sp = sin(phi) * sk;
        acc.x += t0.z * cp - t0.w * sp;
        if (tpf > 1) {
            vec4 t1 = texelFetch(sets, ivec2(i * tpf + 1, row), 0);
            acc.y += t1.x * cp - t1.y * sp;
            acc.z += t1.z * cp - t1.w * sp;
            if (tpf > 2) {
                vec4 t2 = texelFetch(sets, ivec2(i * tpf + 2, row), 0);
                acc.w += t2.x * cp - t2.y * sp;
            }
        }
    }
    return acc;
}

vec4 fourtex_fourier_texel(sampler2D harsh, sampler2D sets, ivec2 texel, vec2 fraction, mat2 J)
{
    // Normalise: fraction in [0, 1), texel wrapped exactly into [0, W) x [0, H).
    vec2 fl = floor(fraction);
    fraction -= fl;
    texel = ivec2(fourtex_mod(texel.x, ftx_size.x) + int(fl.x), fourtex_mod(texel.y, ftx_size.y) + int(fl.y));
    texel = ivec2(fourtex_mod(texel.x, ftx_size.x), fourtex_mod(texel.y, ftx_size.y));

    // Footprint of 2 sigma J: LOD from the major axis, sub-level from the minor one.
    float l1, l2;
    vec2 e1;
    mat2 F = (2.0 * ftx_filter.x) * J;
    fourtex_svd2(F[0][0], F[1][0], F[0][1], F[1][1], l1, l2, e1);
    l1 = max(l1, FOURTEX_MIN_AXIS);
    l2 = max(l2, FOURTEX_MIN_AXIS);
    int levels = ftx_size.z;
    float lod = clamp(log2(l1), 0.0, float(levels - 1));
    int L0 = int(floor(lod));
    float frac = lod - float(L0);
    if (L0 >= levels - 1) {
        L0 = levels - 1;
        frac = 0.0;
    }
    int L1 = min(L0 + 1, levels - 1);
    int sub = fourtex_floor_log2(l2);
    int S0 = clamp(sub, 0, L0), S1 = clamp(sub, 0, L1);
    // Sector of the major-axis angle in [0, 180) degrees; sector a is centred on a * 180 / A.
    int A = ftx_bins.x;
    float width = 180.0 / float(A);
    float theta = degrees(atan(e1.y, e1.x));
    theta -= 180.0 * floor(theta / 180.0);
    if (theta >= 180.0) {
        theta = 0.0;
    }
    int a = int(floor((theta + 0.5 * width) / width));
    a = a >= A ? a - A : a;

    vec4 acc = (1.0 - frac) * fourtex_bilinear(harsh, L0, texel, fraction);
    if (frac > 0.0) {
        acc += frac * fourtex_bilinear(harsh, L1, texel, fraction);
    }
    int K = ftx_bins.y, n = ftx_bins.z;
    if (L0 >= K && n > 0) {
        int r = fourtex_row(a, L0, S0);
        acc += fourtex_terms(sets, r, min(ftx_count[r / 4][r % 4], n), 1.0 - frac, J, texel, fraction);
    }
    if (frac > 0.0 && L1 != L0 && L1 >= K && n > 0) {
        int r = fourtex_row(a, L1, S1);
        acc += fourtex_terms(sets, r, min(ftx_count[r / 4][r % 4], n), frac, J, texel, fraction);
    }
    // Channels beyond C read texelFetch's defaults (alpha 1): zero them.
    int C = ftx_size.w;
    return vec4(acc.x, C > 1 ? acc.y : 0.0, C > 2 ? acc.z : 0.0, C > 3 ? acc.w : 0.0);
}

vec4 fourtex_fourier(sampler2D harsh, sampler2D sets, vec2 st, vec2 dst_dx, vec2 dst_dy)
{
    vec2 size = vec2(ftx_size.xy);
    vec2 u = fract(st) * size - 0.5;
    vec2 fl = floor(u);
    return fourtex_fourier_texel(harsh, sets, ivec2(fl), u - fl, mat2(dst_dx * size, dst_dy * size));
}
