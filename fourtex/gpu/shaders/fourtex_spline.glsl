// fourtex_spline.glsl -- Fourier texture filtering of a spline-scheme fourtex bundle (fourtex docs/spline.md, docs/gpu.md).
//
// Include after "#version 450 core" or "#version 300 es" (the same file serves both). It
// declares one uniform block and the function below; it has no main(), and it does not
// need fourtex_fourier.glsl (its helpers are prefixed ftxs_, so both may be included).
//
//   vec4 fourtex_spline_texel(sampler2D coefs, sampler2D sets, isampler2D bins, sampler2D resp,
//                             ivec2 texel, vec2 fraction, mat2 J)
//
// Returns the filtered texel: channels 0..C-1 in x, y, z, w (the rest 0), linear light,
// colour premultiplied by alpha as the bundle stores it. Arguments as fourtex_fourier_texel:
// the level-0 texel coordinate split into an integer texel (any int, wrapped exactly) and a
// fraction, and J = d(u, v)/d(X, Y) in level-0 texels per pixel (columns d/dX, d/dY).
//
// Textures (texelFetch only; bind them to any units):
//   coefs  the B-spline coefficients of every level of mip.exr (R32F..RGBA32F, every MIP
//          level uploaded, level L max(1, floor(W / 2^L)) wide). mip.exr stores the
//          spline's knot values: per level and channel, coefficients are the periodic cubic
//          B-spline prefilter of the values (scipy.ndimage.spline_filter(level, order=3,
//          mode="grid-wrap"); fourtex docs/formats.md, "Spline bundles").
//   sets   freqsets.exr: RGBA32F, entries packed entry_per_row to a row, texels_per_frequency
//          texels each: (kx, ky, Re0, Im0), (Re1, Im1, Re2, Im2), (Re3, Im3, 0, 0).
//   bins   RG32I, bin r at texel (r mod 1024, r / 1024): (offset, count) of its entries.
//   resp   R32F, the responses R_L(k) = resp(kx mod W, 2L) * resp(ky mod H, 2L + 1): the
//          prefilter's Gaussian times the B-spline's b^2 / A per axis, 0 outside the level's
//          band (fourtex docs/spline.md §1; fourtex.preprocess.spline.response_tables).
//
// Uniform block FourtexSpline (std140; binding FOURTEX_SPLINE_BINDING, default 1, in GLSL 4.5;
// on ES 3.0 call glUniformBlockBinding):
//   ivec4 sps_size     W, H (level-0 texels), number of levels, channels C (1..4)
//   ivec4 sps_bins     angle sectors A, elongation classes (5), terms used per bin n, texels per frequency
//   vec4  sps_filter   sigma (pixels), sigma^2 / 2, the LOD map's shift, anisotropy
//   ivec4 sps_layout   most probes (<= 16), entries per row of sets, 0, 0
//   vec4  sps_level[16]  per level: the prefilter variances along x and y (level-0 texels^2), 0, 0
//
// The filter (the CPU fourier filter on spline bundles, docs/spline.md §2-§4): on the
// footprint of 2 sigma J (closed-form SVD), the base level from the minor axis widened to
// l1 / anisotropy through the LOD map, up to sps_layout.x probes along the major axis with
// Gaussian weights, each reading two levels' cubic B-splines (16 coefficients each) blended
// by frac(LOD); then the entries of bin (sector, L0, elongation), each term
// (S_k - ((1 - f) R_L0 + f R_L1) Q(p)) (Re cos phi - Im sin phi) with the probes' response
// Q(p) = sum_i w_i cos(t_i p). Phases are exact modular products, as fourtex_fourier's. The
// base's sample positions are float32 level-0 coordinates (texel + fraction + probe offset):
// they keep 2^-8 texel up to 32768 texels.

#define FOURTEX_SPLINE_LAYOUT_VERSION 1
#define FTXS_MAX_LEVELS 16
#define FTXS_MAX_PROBES 16
#define FTXS_BIN_ROW 1024

#ifndef FOURTEX_SPLINE_BINDING
#define FOURTEX_SPLINE_BINDING 1
#endif

#ifdef GL_ES
precision highp float;
precision highp int;
precision highp sampler2D;
precision highp isampler2D;
layout(std140) uniform FourtexSpline {
#else
layout(std140, binding = FOURTEX_SPLINE_BINDING) uniform FourtexSpline {
#endif
    ivec4 sps_size;
    ivec4 sps_bins;
    vec4 sps_filter;
    ivec4 sps_layout;
    vec4 sps_level[FTXS_MAX_LEVELS];
};

const float FTXS_TWO_PI = 6.28318530717958647692;
const float FTXS_MIN_AXIS = 1e-6;

int ftxs_floor_log2(float x)
{
    return ((floatBitsToInt(x) >> 23) & 255) - 127;
}

int ftxs_mod(int x, int n)
{
    int q = (x >= 0 ? x : -x) % n;
    return (x >= 0 || q == 0) ? q : n - q;
}

float ftxs_det2(float a, float b, float c, float d)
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

// Singular values l1 >= l2 of [[a, b], [c, d]] and the major-axis direction (fourtex._kernels.linalg.svd2).
void ftxs_svd2(float a, float b, float c, float d, out float l1, out float l2, out vec2 e1)
{
    float amax = max(max(abs(a), abs(b)), max(abs(c), abs(d)));
    if (amax == 0.0) {
        l1 = 0.0;
        l2 = 0.0;
        e1 = vec2(1.0, 0.0);
        return;
    }
    int ex = clamp(ftxs_floor_log2(amax), -126, 126);
    float k = intBitsToFloat((127 - ex) << 23);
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
    l2 = min(abs(ftxs_det2(a, b, c, d)) / s1, s1) / k;
}

// The LOD map (docs/spline.md §2).
float ftxs_lod(float len)
{
    float lg = log2(len);
    float shift = sps_filter.z;
    float lod = lg < 2.0 * shift ? 0.5 * lg : lg - shift;
    return clamp(lod, 0.0, float(sps_size.z - 1));
}

// The cubic B-spline of level L at level-0 position texel + pos (pos any float offset), weight wt.
vec4 ftxs_spline(sampler2D coefs, int level, ivec2 texel, vec2 pos, float wt)
{
    ivec2 size = max(sps_size.xy >> level, ivec2(1));
    vec2 scale = vec2(size) / vec2(sps_size.xy);
    vec2 x = (vec2(texel) + pos + 0.5) * scale - 0.5;
    x -= vec2(size) * floor(x / vec2(size));
    vec2 fl = floor(x);
    vec2 t = x - fl;
    ivec2 i0 = ivec2(fl);
    vec2 s = 1.0 - t;
    vec2 t2 = t * t;
    vec2 t3 = t2 * t;
    vec4 wx = vec4(s.x * s.x * s.x, 3.0 * t3.x - 6.0 * t2.x + 4.0, 3.0 * (t2.x - t3.x + t.x) + 1.0, t3.x) / 6.0;
    vec4 wy = vec4(s.y * s.y * s.y, 3.0 * t3.y - 6.0 * t2.y + 4.0, 3.0 * (t2.y - t3.y + t.y) + 1.0, t3.y) / 6.0;
    vec4 acc = vec4(0.0);
    for (int j = 0; j < 4; ++j) {
        int y = ftxs_mod(i0.y - 1 + j, size.y);
        vec4 row = vec4(0.0);
        for (int i = 0; i < 4; ++i) {
            row += wx[i] * texelFetch(coefs, ivec2(ftxs_mod(i0.x - 1 + i, size.x), y), level);
        }
        acc += wy[j] * row;
    }
    return wt * acc;
}

float ftxs_response(sampler2D resp, int level, int kx, int ky)
{
    int W = sps_size.x, H = sps_size.y;
    return texelFetch(resp, ivec2(ftxs_mod(kx, W), 2 * level), 0).r * texelFetch(resp, ivec2(ftxs_mod(ky, H), 2 * level + 1), 0).r;
}

vec4 fourtex_spline_texel(sampler2D coefs, sampler2D sets, isampler2D bins, sampler2D resp, ivec2 texel, vec2 fraction,
                          mat2 J)
{
    int W = sps_size.x, H = sps_size.y, levels = sps_size.z;
    vec2 fl0 = floor(fraction);
    fraction -= fl0;
    texel = ivec2(ftxs_mod(texel.x, W) + int(fl0.x), ftxs_mod(texel.y, H) + int(fl0.y));
    texel = ivec2(ftxs_mod(texel.x, W), ftxs_mod(texel.y, H));

    // Footprint of 2 sigma J: axes, major direction, sector, elongation class.
    float l1, l2;
    vec2 e1;
    mat2 F = (2.0 * sps_filter.x) * J;
    ftxs_svd2(F[0][0], F[1][0], F[0][1], F[1][1], l1, l2, e1);
    l1 = max(l1, FTXS_MIN_AXIS);
    l2 = max(l2, FTXS_MIN_AXIS);
    int A = sps_bins.x;
    float width = 180.0 / float(A);
    float theta = degrees(atan(e1.y, e1.x));
    theta -= 180.0 * floor(theta / 180.0);
    if (theta >= 180.0) {
        theta = 0.0;
    }
    int a = int(floor((theta + 0.5 * width) / width));
    a = a >= A ? a - A : a;
    int E = int(clamp(floor(log2(l1 / l2)), 0.0, float(sps_bins.y - 1)));

    // The base: levels from the widened minor axis, probes along the major axis (docs/spline.md §2).
    float lod = ftxs_lod(max(l2, l1 / sps_filter.w));
    int L0 = min(int(floor(lod)), levels - 1);
    int L1 = min(L0 + 1, levels - 1);
    float frac = L1 != L0 ? lod - float(L0) : 0.0;
    vec2 e2 = e1 * e1;
    float v0 = dot(sps_level[L0].xy, e2);
    float v1 = dot(sps_level[L1].xy, e2);
    float vb = (1.0 - frac) * v0 + frac * v1;
    float extra = 0.25 * l1 * l1 - vb;
    int P = sps_layout.x;
    int count = 1;
    float spacing = 0.0;
    if (extra > 0.0 && P > 1 && vb > 0.0 && L0 < levels - 1 && extra < 3.0e38) {
        float half_width = 1.5 * sqrt(extra);
        float need = ceil(2.0 * half_width / (2.0 * sqrt(vb))) + 1.0;
        count = int(min(float(P), need));
        if (count > 1) {
            spacing = 2.0 * half_width / float(count - 1);
        }
    }
    float weights[FTXS_MAX_PROBES];
    float coef[FTXS_MAX_PROBES];
    for (int i = 0; i < FTXS_MAX_PROBES; ++i) {
        weights[i] = 0.0;
        coef[i] = 0.0;
    }
    if (count == 1) {
        weights[0] = 1.0;
        coef[0] = 1.0;
    } else {
        float total = 0.0;
        for (int i = 0; i < count; ++i) {
            float t = (float(i) - 0.5 * float(count - 1)) * spacing;
            weights[i] = exp(-0.5 * t * t / extra);
            total += weights[i];
        }
        for (int i = 0; i < count; ++i) {
            weights[i] /= total;
            int j = 2 * i - (count - 1);
            coef[j < 0 ? -j : j] += weights[i];
        }
    }
    vec4 acc = vec4(0.0);
    for (int i = 0; i < count; ++i) {
        vec2 pos = fraction + ((float(i) - 0.5 * float(count - 1)) * spacing) * e1;
        acc += ftxs_spline(coefs, L0, texel, pos, (1.0 - frac) * weights[i]);
        if (frac > 0.0) {
            acc += ftxs_spline(coefs, L1, texel, pos, frac * weights[i]);
        }
    }

    // The terms of bin (a, L0, E): what the base gives each frequency replaced by its Gaussian response.
    int r = A * (L0 * sps_bins.y + E) + a;
    ivec2 oc = texelFetch(bins, ivec2(r % FTXS_BIN_ROW, r / FTXS_BIN_ROW), 0).xy;
    int m = min(oc.y, sps_bins.z);
    int tpf = sps_bins.w, per_row = sps_layout.y;
    vec2 inv = 1.0 / vec2(sps_size.xy);
    for (int i = 0; i < m; ++i) {
        int e = oc.x + i;
        ivec2 at = ivec2((e % per_row) * tpf, e / per_row);
        vec4 t0 = texelFetch(sets, at, 0);
        int kx = int(t0.x), ky = int(t0.y);
        int mx = ((kx < 0 ? kx + W : kx) * texel.x) % W;
        int my = ((ky < 0 ? ky + H : ky) * texel.y) % H;
        float turns = float(mx) * inv.x + float(my) * inv.y + dot(t0.xy * fraction, inv);
        turns -= floor(turns + 0.5);
        float phi = FTXS_TWO_PI * turns;
        vec2 omega = FTXS_TWO_PI * t0.xy * inv;
        vec2 jt = omega * J;  // J^T omega
        float sk = exp(-sps_filter.y * dot(jt, jt));
        float q = 1.0;
        if (count > 1) {  // Q = sum_m coef[m] T_m(c), c = cos(spacing p / 2)
            float c = cos(0.5 * spacing * dot(e1, omega));
            float tp = 1.0, tc = c;
            q = coef[0] + coef[1] * c;
            for (int o = 2; o < count; ++o) {
                float tn = 2.0 * c * tc - tp;
                q += coef[o] * tn;
                tp = tc;
                tc = tn;
            }
        }
        float rb = (1.0 - frac) * ftxs_response(resp, L0, kx, ky) + frac * ftxs_response(resp, L1, kx, ky);
        float fac = sk - rb * q;
        float cp = cos(phi) * fac, sp = sin(phi) * fac;
        acc.x += t0.z * cp - t0.w * sp;
        if (tpf > 1) {
            vec4 t1 = texelFetch(sets, at + ivec2(1, 0), 0);
            acc.y += t1.x * cp - t1.y * sp;
            acc.z += t1.z * cp - t1.w * sp;
            if (tpf > 2) {
                vec4 t2 = texelFetch(sets, at + ivec2(2, 0), 0);
                acc.w += t2.x * cp - t2.y * sp;
            }
        }
    }
    int C = sps_size.w;
    return vec4(acc.x, C > 1 ? acc.y : 0.0, C > 2 ? acc.z : 0.0, C > 3 ? acc.w : 0.0);
}
