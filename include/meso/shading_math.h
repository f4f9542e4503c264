// The maths both renderers share (DESIGN sections 5-9), in one header that compiles as C++ (the CPU
// renderer calls it) and as GLSL 4.50 (the OpenGL renderer's shaders include it), the way NanoVDB's
// PNanoVDB.h serves C, HLSL and GLSL: plain functions over vec3 / vec4 and float, results returned (no
// references), a fixed-size light array, nothing from std::. The CPU renderer's 8-lane AVX2 versions
// (render/shading.h, render/cpu/simd8.h) are tested lane by lane against these.
//
// The one rule a port most easily gets wrong is here as blend_levels: where a segment's level of
// detail falls between mip levels k and k+1, each level's texel is opacity-corrected with ITS OWN
// unit length (L_k = L0 layer_length_k: the exponents e_k = ds / L_k differ by the factor the pyramid's
// depth halves), and only then are the corrected opacities and premultiplied colours blended. Blending
// the texels first (a hardware-filtered alpha between levels) and correcting once gives a uniform
// medium a transmittance that depends on the level, which the exact closed form forbids
// (Integration.EveryMipLevelGivesTheSameTransmittance).
#ifndef MESO_SHADING_MATH_H
#define MESO_SHADING_MATH_H

#define MESO_MAX_LIGHTS 16

#ifdef __cplusplus
#include <glm/geometric.hpp>
#include <glm/mat3x3.hpp>
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>
#include <glm/vec4.hpp>

#include <cmath>
#include <cstdint>
#include <cstring>

namespace meso::shading {

using vec2 = glm::vec2;
using vec3 = glm::vec3;
using vec4 = glm::vec4;
using mat3 = glm::mat3;
using glm::dot;
using std::abs;
using std::ceil;
using std::floor;
using std::sqrt;
inline float max(float a, float b) {  // GLSL's max and min (std's differ on NaN order)
    return a > b ? a : b;
}
inline float min(float a, float b) {
    return a < b ? a : b;
}
inline float clamp(float x, float lo, float hi) {
    return min(max(x, lo), hi);
}

// log2 and exp2 without libm calls (they were a quarter of the CPU's frame): log2 through atanh's
// series on a mantissa in [sqrt(1/2), sqrt(2)), relative error below 1e-7; exp2 by a degree-6
// polynomial on the fraction taken in [-1/2, 1/2] (relative error below 2e-7; on [0, 1) it was 1.5e-5,
// which for thin media is most of a sample's opacity: Shading.OpacityCorrectionMatchesThePowerLaw...).
// GLSL uses its own log2 and exp2.
inline float fast_log2(float x) {  // x > 0, finite
    uint32_t bits;
    std::memcpy(&bits, &x, 4);
    int e = int((bits >> 23) & 0xff) - 127;
    bits = (bits & 0x007fffffu) | 0x3f800000u;  // mantissa in [1, 2)
    float m;
    std::memcpy(&m, &bits, 4);
    if (m > 1.41421356f) m *= 0.5f, ++e;
    const float s = (m - 1.0f) / (m + 1.0f), s2 = s * s;
    const float ln =
        2.0f * s * (1.0f + s2 * (1.0f / 3.0f + s2 * (1.0f / 5.0f + s2 * (1.0f / 7.0f + s2 * (1.0f / 9.0f)))));
    return float(e) + ln * 1.44269504f;
}
inline float fast_exp2(float y) {  // y <= 0
    if (y < -125.0f) return 0.0f;
    const float n = std::floor(y + 0.5f), f = y - n;  // f in [-1/2, 1/2]: the polynomial is good there
    const float p =
        1.0f +
        f * (0.69314718f +
             f * (0.24022651f + f * (0.05550411f + f * (0.00961813f + f * (0.00133336f + f * 0.00015469f)))));
    uint32_t bits;
    std::memcpy(&bits, &p, 4);
    bits += uint32_t(int32_t(n)) << 23;
    float r;
    std::memcpy(&r, &bits, 4);
    return r;
}
#define MESO_FN inline
#define MESO_LOG2(x) fast_log2(x)
#define MESO_EXP2(x) fast_exp2(x)
#define MESO_ARRAY4(T, name) const T name[4]
#define MESO_LIGHT_ARRAY(T, name) const T name[MESO_MAX_LIGHTS]
#define MESO_IN(T) const T&
#else  // GLSL 4.50
#define MESO_FN
#define MESO_LOG2(x) log2(x)
#define MESO_EXP2(x) exp2(x)
#define MESO_ARRAY4(T, name) T name[4]
#define MESO_LIGHT_ARRAY(T, name) T name[MESO_MAX_LIGHTS]
#define MESO_IN(T) T
#endif

// A light as the shaders read it (std430: 32 bytes). vector: unit, towards the light (directional)
// or its position (point); type 0 directional, 1 point; colour: radiance (a point light's falls off as
// 1 / distance^2).
struct ShadeLight {
    vec3 vector;
    float type;
    vec3 colour;
    float pad;
};
// What Blinn-Phong needs (std430: the lights at offset 32).
struct ShadeParams {
    vec3 ambient;
    float specular;
    float shininess;
    int light_count;  // at most MESO_MAX_LIGHTS
    int unlit;        // 1: emission-absorption only, colour = albedo
    int pad;
    ShadeLight lights[MESO_MAX_LIGHTS];
};

// The direction of the perspective ray through the centre of pixel (i, j), j counted down from the top
// (DESIGN section 9): f, r, u the camera's basis, aspect = W / H, k = tan(fov / 2).
MESO_FN vec3 perspective_ray_dir(vec3 f, vec3 r, vec3 u, float aspect, float k, int width, int height, int i,
                                 int j) {
    float x = (2.0f * (float(i) + 0.5f) / float(width) - 1.0f) * aspect * k;
    float y = (1.0f - 2.0f * (float(j) + 0.5f) / float(height)) * k;
    vec3 d = f + x * r + y * u;
    return d * (1.0f / sqrt(d.x * d.x + d.y * d.y + d.z * d.z));
}

// The origin of the orthographic ray through the centre of pixel (i, j) (its direction is f): on the
// plane through the eye, ortho_height the image's height in object units.
MESO_FN vec3 orthographic_ray_origin(vec3 eye, vec3 r, vec3 u, float aspect, float ortho_height, int width,
                                     int height, int i, int j) {
    float x = (2.0f * (float(i) + 0.5f) / float(width) - 1.0f) * aspect * (0.5f * ortho_height);
    float y = (1.0f - 2.0f * (float(j) + 0.5f) / float(height)) * (0.5f * ortho_height);
    return eye + x * r + y * u;
}

// The ray e + t d through a tet given by its 4 outward face planes n_f . x = d_f, as n_f and
// num_f = d_f - n_f . e (DESIGN section 5), clipped to [0, t_limit]: (t_in, t_out), a hit only where
// t_in < t_out.
MESO_FN vec2 tet_segment(MESO_ARRAY4(vec3, n), MESO_ARRAY4(float, num), vec3 d, float t_limit) {
    float t_in = 0.0f, t_out = t_limit;
    for (int f = 0; f < 4; ++f) {
        const float den = dot(n[f], d);
        if (den > 0.0f)
            t_out = min(t_out, num[f] / den);
        else if (den < 0.0f)
            t_in = max(t_in, num[f] / den);
        else if (num[f] < 0.0f)
            return vec2(0.0f, -1.0f);  // parallel to a face, outside it
    }
    return vec2(t_in, t_out);
}

// A tet's voxels (u, v) per object unit across the screen (segment_lod's lod_scale), from fr and fu,
// the level-0 voxel coordinates' (u, v) move along the camera's right and up: the geometric mean of
// the longer of the two and the side of a square of their parallelogram's area, at most one level
// finer than the longer alone. The longer alone (the paper's reading, and meso's until 2026-12-22)
// blurs a footprint that is long one way (the texture squeezed at a sphere's poles, a shell seen
// obliquely) as much across; the area alone (what surface textures read, through their taps:
// surface_taps) read the volumes too sharply: the mean met issue 12's bound on 38 of 42
// scene/distance pairs against 35 and 38, with the least low-frequency error of the three
// (docs/design-notes.md, "The footprint of a tet's voxels").
MESO_FN float voxel_footprint_scale(vec2 fr, vec2 fu) {
    const float longer = max(sqrt(dot(fr, fr)), sqrt(dot(fu, fu)));
    const float side = sqrt(abs(fr.x * fu.y - fr.y * fu.x));
    return sqrt(longer * max(side, 0.25f * longer));
}

// Level of detail of a segment: log2 of the level-0 voxels one pixel spans there (pixel_size: the
// object length a pixel spans at the segment, t times the angle a pixel subtends in a perspective view,
// the image height over its pixels in an orthographic one; lod_scale: level-0 voxels (u, v) per object
// unit across the screen, per tet), clamped to the pyramid's levels 0..last; mip_level >= 0 forces that
// level. `finer`: how much finer the texture's levels want reading (Volume::finer_levels): a level of
// detail l (with lod_bias) becomes l - finer min(l / 2, 1), half of it below 2 and l - finer beyond.
// `one_level`: the nearest whole level (RenderSettings::blend_levels false: one level read, no blend).
MESO_FN float finer_lod(float l, float finer) {
    return l - finer * clamp(0.5f * l, 0.0f, 1.0f);
}
MESO_FN float segment_lod(float pixel_size, float lod_scale, float lod_bias, float finer, int mip_level,
                          int last, bool one_level) {
    if (mip_level >= 0) return float(mip_level < last ? mip_level : last);
    float footprint = pixel_size * lod_scale;
    float l = footprint > 0.0f ? finer_lod(MESO_LOG2(footprint) + lod_bias, finer) : 0.0f;
    l = clamp(l, 0.0f, float(last));
    return one_level ? floor(l + 0.5f) : l;
}

// How far the spherical mapping's texel coordinates (SurfaceTexture::texel_coords: u = atan2(-z, x) /
// 2 pi, v = acos(y / |q|) / pi, times the image's size) move for a small move dq of the point at q
// from the centre: their derivatives (u's by atan2's, v's as atan2(sqrt(x^2 + z^2), y)), finite on
// the poles' axis too (where u turns fastest: a huge move, the coarsest level).
MESO_FN vec2 spherical_texel_move(vec3 q, vec3 dq, float width, float height) {
    const float rho2 = max(q.x * q.x + q.z * q.z, 1e-20f), rho = sqrt(rho2);
    const float du = (q.z * dq.x - q.x * dq.z) / rho2;
    const float dv = (q.y * (q.x * dq.x + q.z * dq.z) / rho - rho * dq.y) / max(rho2 + q.y * q.y, 1e-20f);
    return vec2(du * (0.5f / 3.14159265f) * width, dv * (1.0f / 3.14159265f) * height);
}

// A surface texture's read of a pixel's footprint, from how far its texel coordinates move between
// the pixel and its neighbours along x and along y (dx, dy, in level-0 texels, unwrapped across the
// texture's seams): the parallelogram they span is read as up to MESO_SURFACE_TAPS trilinear taps
// spread evenly along its longer side (anisotropic filtering, as a GPU's, but the same taps in both
// renderers), each at the level of a square as wide as the parallelogram across, or as long as its
// longer side over the taps where that is more: log2 of that side, less one, since a trilinear read
// at level l weighs texels by a tent 2 2^l wide where the pixel's supersampled truth is a box of that
// side (docs/design-notes.md, "Surface textures read at the pixel's footprint", has the choices
// measured). Returns the longer move (x, y: the taps lie at (k + 1/2) / n - 1/2 of it from the
// centre), the tap count n (z) and the level (w); a forced mip level (>= 0) is one tap at that level.
#define MESO_SURFACE_TAPS 4
#define MESO_SURFACE_LOD_OFFSET (-1.0f)
MESO_FN vec4 surface_taps(vec2 dx, vec2 dy, float lod_bias, int mip_level) {
    if (mip_level >= 0) return vec4(0.0f, 0.0f, 1.0f, float(mip_level));
    const float lx = sqrt(dot(dx, dx)), ly = sqrt(dot(dy, dy));
    const vec2 major = lx > ly ? dx : dy;
    const float longer = max(lx, ly), area = abs(dx.x * dy.y - dx.y * dy.x);
    const float across = longer > 0.0f ? area / longer : 0.0f;
    const float n = clamp(ceil(longer / max(across, 1e-6f)), 1.0f, float(MESO_SURFACE_TAPS));
    const float side = max(across, longer / n);
    return vec4(major.x, major.y, n,
                side > 0.0f ? MESO_LOG2(side) + MESO_SURFACE_LOD_OFFSET + lod_bias : 0.0f);
}

// The weight of level k + 1 in a sample whose level of detail lies `frac` past level k (in [0, 1)):
// none up to 1/256, where the segment reads level k alone (half the texel reads), then rising from 0
// to 1, so that the image is continuous in the level of detail. (A weight that jumped from 0 to 1/256
// at the threshold let two renderers whose levels of detail differ by a rounding, the CPU renderer's
// 8 lanes and its one-pixel march, differ by 1/256 of two levels' difference.)
#define MESO_MIN_LEVEL_WEIGHT (1.0f / 256.0f)
MESO_FN float level_weight(float frac) {
    return frac > MESO_MIN_LEVEL_WEIGHT ? (frac - MESO_MIN_LEVEL_WEIGHT) / (1.0f - MESO_MIN_LEVEL_WEIGHT)
                                        : 0.0f;
}

// Opacity of a sample of length ds from a texel alpha a_t that holds for a path of length L:
// a = 1 - (1 - a_t)^(ds / L), exponent = ds / L (DESIGN section 6).
MESO_FN float corrected_opacity(float a_t, float exponent) {
    if (a_t <= 0.0f) return 0.0f;
    if (a_t >= 1.0f) return 1.0f;
    return 1.0f - MESO_EXP2(exponent * MESO_LOG2(1.0f - a_t));
}

// The two-level mip rule (see the top of this file): texel0 and texel1 (straight colour, alpha) of
// levels k and k+1 at the sample, each corrected with its exponent ds / L_k, blended by frac (the
// weight of level k+1; 0 where the segment reads one level). Returns (premultiplied colour, opacity).
MESO_FN vec4 blend_levels(vec4 texel0, float exponent0, vec4 texel1, float exponent1, float frac) {
    float a = corrected_opacity(texel0.w, exponent0);
    vec3 premul = vec3(texel0.x, texel0.y, texel0.z) * a;
    if (frac > 0.0f) {
        const float a1 = corrected_opacity(texel1.w, exponent1);
        premul = premul + frac * (vec3(texel1.x, texel1.y, texel1.z) * a1 - premul);
        a = a + frac * (a1 - a);
    }
    return vec4(premul.x, premul.y, premul.z, a);
}

// Emission of a sample (glow): each level's emitted radiance times its exponent, blended as above.
MESO_FN vec3 blend_emission(vec3 emission0, float exponent0, vec3 emission1, float exponent1, float frac) {
    vec3 e = emission0 * exponent0;
    if (frac > 0.0f) e = e + frac * (emission1 * exponent1 - e);
    return e;
}

// Front to back compositing of a premultiplied colour and its opacity onto acc = (colour, alpha) (the
// paper's blend factors (1 - a_dst, 1)).
MESO_FN vec4 composite(vec4 acc, vec3 premul, float a) {
    const float w = 1.0f - acc.w;
    return vec4(acc.x + w * premul.x, acc.y + w * premul.y, acc.z + w * premul.z, acc.w + w * a);
}
// Emission adds (1 - A) e to the colour without changing the opacity.
MESO_FN vec4 add_emission(vec4 acc, vec3 e) {
    const float w = 1.0f - acc.w;
    return vec4(acc.x + w * e.x, acc.y + w * e.y, acc.z + w * e.z, acc.w);
}

// The smoothed gradient of w at pos inside a tet (the paper's per-vertex frame): the length of the
// tet's own gradient of w (grad_w, faceted) along the normals of its 4 corners interpolated by the
// barycentric coordinates B (pos - x0) of pos; the tet's own gradient gw_tet where they cancel.
MESO_FN vec3 smooth_grad_w(mat3 B, vec3 x0, vec3 vn0, vec3 vn1, vec3 vn2, vec3 vn3, float grad_w, vec3 gw_tet,
                           vec3 pos) {
    const vec3 l = B * (pos - x0);
    const vec3 n = (1.0f - l.x - l.y - l.z) * vn0 + l.x * vn1 + l.y * vn2 + l.z * vn3;
    const float len = sqrt(dot(n, n));
    return len > 0.0f ? grad_w / len * n : gw_tet;
}

// A texture-space normal n_t in object space: normalize(n_t.x grad u + n_t.y grad v + n_t.z grad w)
// (DESIGN section 8) times the coherence min(|n_t|, 1); zero where the texture has no orientation there.
// A texture normal's length is how well its voxel's normals agree (docs/design-notes.md, "Mip
// filtering"): 1 for one surface, shorter where the normals a texel stands for (a filtered level's,
// or those trilinear sampling mixes) spread.
MESO_FN vec3 object_normal(vec3 gu, vec3 gv, vec3 gw, vec3 nt) {
    const vec3 n = nt.x * gu + nt.y * gv + nt.z * gw;
    const float l2 = dot(n, n);
    return l2 > 1e-20f ? n * (min(sqrt(dot(nt, nt)), 1.0f) / sqrt(l2)) : vec3(0.0f);
}

// The mean of max(0, n . l) over normals n whose mean is m (|m| = r <= 1; m_l = m . l): with
// max(0, x) = (x + |x|) / 2, E[n . l] = m_l, and E|n . l| taken as sqrt(m_l^2 + (1 - r^2) / 4), which is
// |m_l| for one normal (r = 1: max(0, m_l), Lambert) and 1/2 for normals spread evenly over the sphere
// (r = 0: 1/4, their mean). docs/design-notes.md, "Mip filtering", has its error. The spread counts from
// 1 - r^2 = 1e-3 on (normals within about 1.3 degrees of each other are one): the square root's slope is
// infinite where the spread starts, and there the rounding of a unit normal's length would light its
// horizon, differently in every implementation.
MESO_FN float spread_diffuse(float m_l, float r) {
    const float spread = max(1.0f - r * r - 1e-3f, 0.0f) * (0.25f / 0.999f);
    return 0.5f * (m_l + sqrt(m_l * m_l + spread));
}
// Toksvig's exponent for a Blinn-Phong lobe of exponent s about normals of coherence r (the length of
// their mean): r s / (r + s (1 - r)).
MESO_FN float spread_shininess(float s, float r) {
    return r * s / max(r + s * (1.0f - r), 1e-6f);
}

// Blinn-Phong at pos with unit normal n (zero: no orientation, lit as an isotropic medium: each light
// whole, no specular), viewed along view (unit, from the point towards the eye). Returns the factor that
// multiplies the albedo (xyz of diffuse) and the specular radiance.
struct LightTerms {
    vec3 diffuse;
    vec3 specular;
};
// The unit direction from pos towards light l, and the square of its distance in w (1 for a directional
// light: the radiance there is colour / w); w = 0 where pos is at a point light.
MESO_FN vec4 light_direction(MESO_IN(ShadeLight) l, vec3 pos) {
    if (l.type < 0.5f) return vec4(l.vector.x, l.vector.y, l.vector.z, 1.0f);
    vec3 to_light = l.vector - pos;
    const float d2 = dot(to_light, to_light);
    if (!(d2 > 0.0f)) return vec4(0.0f);
    to_light = to_light * (1.0f / sqrt(d2));
    return vec4(to_light.x, to_light.y, to_light.z, d2);
}
// Light l's share of t at pos: its radiance times `visibility` (the share a shadow map lets through).
// n: unit for one surface; of length r < 1 where normals spread (object_normal), lit as their mean
// (spread_diffuse), the highlight r times Toksvig's widened lobe; zero: an isotropic medium, lit by the
// whole light.
MESO_FN LightTerms add_light(LightTerms t, MESO_IN(ShadeParams) p, MESO_IN(ShadeLight) l, vec3 pos, vec3 n,
                             vec3 view, float visibility) {
    const vec4 ld = light_direction(l, pos);
    if (!(ld.w > 0.0f) || !(visibility > 0.0f)) return t;
    const vec3 to_light = vec3(ld.x, ld.y, ld.z), radiance = (l.colour / ld.w) * visibility;
    const float r2 = dot(n, n);
    if (!(r2 > 0.0f)) {
        t.diffuse = t.diffuse + radiance;
        return t;
    }
    const float r = min(sqrt(r2), 1.0f), ndl = dot(n, to_light);
    t.diffuse = t.diffuse + spread_diffuse(ndl, r) * radiance;
    if (ndl <= 0.0f) return t;
    const vec3 h = to_light + view;
    const float hl = dot(h, h);
    if (hl > 0.0f && p.specular > 0.0f) {
        const float ndh = dot(n, h) / (r * sqrt(hl));
        if (ndh > 0.0f)
            t.specular = t.specular + (p.specular * r) *
                                          MESO_EXP2(spread_shininess(p.shininess, r) * MESO_LOG2(ndh)) *
                                          radiance;
    }
    return t;
}
MESO_FN LightTerms blinn_phong(MESO_IN(ShadeParams) p, vec3 pos, vec3 n, vec3 view) {
    LightTerms t;
    t.diffuse = p.ambient;
    t.specular = vec3(0.0f);
    for (int i = 0; i < p.light_count; ++i) t = add_light(t, p, p.lights[i], pos, n, view, 1.0f);
    return t;
}
// The same with each light's visibility from its shadow map (1 where it has none).
MESO_FN LightTerms blinn_phong_shadowed(MESO_IN(ShadeParams) p, vec3 pos, vec3 n, vec3 view,
                                        MESO_LIGHT_ARRAY(float, visibility)) {
    LightTerms t;
    t.diffuse = p.ambient;
    t.specular = vec3(0.0f);
    for (int i = 0; i < p.light_count; ++i) t = add_light(t, p, p.lights[i], pos, n, view, visibility[i]);
    return t;
}

// The lit premultiplied colour of a sample of opacity a: premultiplied albedo times the light, plus
// the specular scaled by a (unlit: the albedo). n: the object-space normal (object_normal); dir: the
// ray's unit direction.
MESO_FN vec3 shade_sample(MESO_IN(ShadeParams) p, vec3 premul, float a, vec3 n, vec3 pos, vec3 dir) {
    if (p.unlit != 0) return premul;
    const LightTerms t = blinn_phong(p, pos, n, -dir);
    return premul * t.diffuse + a * t.specular;
}
MESO_FN vec3 shade_sample_shadowed(MESO_IN(ShadeParams) p, vec3 premul, float a, vec3 n, vec3 pos, vec3 dir,
                                   MESO_LIGHT_ARRAY(float, visibility)) {
    if (p.unlit != 0) return premul;
    const LightTerms t = blinn_phong_shadowed(p, pos, n, -dir, visibility);
    return premul * t.diffuse + a * t.specular;
}

#ifdef __cplusplus
}  // namespace meso::shading
#endif
#undef MESO_FN
#undef MESO_LOG2
#undef MESO_EXP2
#undef MESO_ARRAY4
#undef MESO_LIGHT_ARRAY
#undef MESO_IN
#endif
