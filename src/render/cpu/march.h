// What the CPU renderer's marches share (one pixel at a time and in packets of 8): the level of
// detail and two-level mip blend of a segment, the shading frame, shading, the box tests that skip
// empty space, the per-level fetch, and the batch of 8 samples.
#pragma once
#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>

#include "render/cpu/tiled.h"

namespace meso::cpu {
// (Internal linkage, as when these lived in one file: each marching file inlines what it calls, as the
// compiler chose when all of it was one translation unit.)
namespace {

// A segment of opaque mode this short (relative to its depth) is the rounding of a ray that ends at the
// base surface on a tet's face (seen from the side the shell is not on, through a tube's open end, say):
// it finds no surface, or matter at w = 0 would be hit at its entry and speckle the base it lies on.
constexpr float kVanishing = 1e-5f;
inline bool vanishing(float t_in, float t_out) {
    return t_out - t_in <= kVanishing * t_out;
}

// Level of detail of a tet segment: log2 of the level-0 voxels one pixel spans at depth t.
inline float segment_lod(const FrameInput& in, const TetSetup& ts, float t) {
    return shading::segment_lod(in.camera.pixel_size(t), ts.lod_scale, in.settings.lod_bias,
                                in.volume.finer_levels, in.settings.mip_level, in.volume.level_count() - 1,
                                !in.settings.blend_levels);
}

// The object-space gradients of u, v and (smoothed) w at a point of the tet: a texture-space normal
// n_t goes to object space as normalize(n_t.x grad_u + n_t.y grad_v + n_t.z grad_w) (DESIGN section 8).
struct ShadingFrame {
    glm::vec3 gu, gv, gw;
    glm::vec3 normal(glm::vec3 nt) const { return shading::object_normal(gu, gv, gw, nt); }
};

inline ShadingFrame shading_frame(const TetSetup& ts, glm::vec3 pos) {
    const glm::vec3 gu(ts.A[0].x, ts.A[1].x, ts.A[2].x), gv(ts.A[0].y, ts.A[1].y, ts.A[2].y);
    const glm::vec3 gw_tet(ts.A[0].z, ts.A[1].z, ts.A[2].z);
    return {
        gu, gv,
        shading::smooth_grad_w(ts.B, ts.x0, ts.vn[0], ts.vn[1], ts.vn[2], ts.vn[3], ts.grad_w, gw_tet, pos)};
}

// Lit premultiplied colour of a sample of opacity a (premultiplied albedo in, specular scaled by a).
// With shadow maps, each light's share at pos first (`surface`: an opaque hit, filtered and biased as a
// surface; else a sample in a medium).
inline glm::vec3 shade(const shading::ShadeParams& p, const ShadingFrame& frame, glm::vec3 premul, float a,
                       glm::vec3 nt, glm::vec3 pos, glm::vec3 dir, const shading::LightShadows& shadows,
                       bool surface) {
    if (p.unlit) return premul;
    const glm::vec3 n = frame.normal(nt);
    if (!shadows.any) return shading::shade_sample(p, premul, a, n, pos, dir);
    float vis[MESO_MAX_LIGHTS];
    shadows.visibility(p, pos, n, surface, vis);
    return shading::shade_sample_shadowed(p, premul, a, n, pos, dir, vis);
}

// False when the texture-space box [lo, hi] holds only empty bricks on the levels a segment samples (L1
// only where it blends): every sample in it is then exactly zero.
inline bool levels_maybe_occupied(const CpuLevel& L0, const CpuLevel& L1, bool blend, glm::vec3 lo,
                                  glm::vec3 hi) {
    return box_maybe_occupied(L0, lo, hi) || (blend && box_maybe_occupied(L1, lo, hi));
}
// False when no cell of the box is dense on the levels a segment samples: opaque mode's search of
// alpha8 finds no surface there.
inline bool levels_maybe_dense(const CpuLevel& L0, const CpuLevel& L1, bool blend, glm::vec3 lo,
                               glm::vec3 hi) {
    return box_maybe_dense(L0, lo, hi) || (blend && box_maybe_dense(L1, lo, hi));
}

// Whether a segment's samples in layered bricks may go as runs of fog: one level read (no blend), its
// table of one colour, and a light that is then the same everywhere along the run (a table without
// normals, no shadow map and every light directional: shading::k_unoriented) or none (unlit); not in
// a light pass, whose map wants each sample's optical depth.
// `run_light`: the caller knows a run's light (the same everywhere: unoriented_light_; or its
// samples' visibility from the knots, in the packets).
inline bool fog_runs(const RenderSettings& s, const CpuLevel& L0, bool blend, bool lit, bool not_light_pass,
                     bool run_light) {
    return s.fog_runs && !blend && not_light_pass && L0.layer_one_colour && !L0.layer_g.empty() &&
           (!lit || (run_light && L0.layer_no_normals));
}
// The layer table's coordinate (cell_z's, before its clamp) of texture coordinate w.
inline float layer_z(const CpuLevel& l, float w) {
    return w * float(l.nz) - 0.5f;
}

// Colour and (when `normal` is given) texture normal at point q of texture space: each level's cell,
// mixed by frac where the segment blends; zero where both levels' bricks are empty. What opaque mode
// shades its hit with.
inline glm::vec3 surface_texel(const CpuLevel& L0, const CpuLevel& L1, bool blend, float frac, glm::vec3 q,
                               glm::vec3* normal) {
    if (normal) *normal = glm::vec3(0.0f);
    const TrilinearCell h0 = trilinear_cell(L0, q), h1 = blend ? trilinear_cell(L1, q) : h0;
    if (!maybe_occupied(L0, h0) && !(blend && maybe_occupied(L1, h1))) return glm::vec3(0.0f);
    const Bytes8 b0 = trilinear_bytes8(L0, h0);
    glm::vec3 r(texel8_rgba(b0));
    if (normal) *normal = texel8_normal(b0);
    if (blend) {
        const Bytes8 b1 = trilinear_bytes8(L1, h1);
        r = glm::mix(r, glm::vec3(texel8_rgba(b1)), frac);
        if (normal) *normal = glm::mix(*normal, texel8_normal(b1), frac);
    }
    return r;
}

// Where one level's sample reads: a layered brick's layer table along w (texture fetches of fog and
// other layered media stay in the L1 cache), else the trilinear cell's texel8 words.
struct LevelFetch {
    bool layered = false;
    LayerCell lc{};
    TrilinearCell cell{};
    LevelFetch() = default;
    LevelFetch(const CpuLevel& l, uint8_t brick, glm::vec3 p) : layered(brick == kBrickLayered) {
        if (layered)
            lc = layer_cell(l, p.z);
        else
            cell = trilinear_cell(l, p);
    }
    // The colour and alpha, and the normal (one read of the words for both).
    glm::vec4 word(const CpuLevel& l, glm::vec3& n) const {
        if (layered) return n = layer_normal(l, lc), layer_rgba(l, lc);
        if (!live_cell(l, cell.i000)) return n = glm::vec3(0.0f), glm::vec4(0.0f);  // no alpha at all
        return texel8_rgba(trilinear_bytes8(l, cell), n);
    }
};

// Three components of 8 samples, one array each (so that 8-lane code loads them whole).
struct Lanes3 {
    alignas(32) float x[8], y[8], z[8];
    void set(int j, glm::vec3 v) { x[j] = v.x, y[j] = v.y, z[j] = v.z; }
    glm::vec3 get(int j) const { return {x[j], y[j], z[j]}; }
#if defined(__AVX__)
    // Whether any lane is non-zero (after the loop that fills the lanes: no branch on each load).
    bool any_nonzero() const {
        const __m256 zero = _mm256_setzero_ps();
        const __m256 nz = _mm256_or_ps(_mm256_or_ps(_mm256_cmp_ps(_mm256_load_ps(x), zero, _CMP_NEQ_UQ),
                                                    _mm256_cmp_ps(_mm256_load_ps(y), zero, _CMP_NEQ_UQ)),
                                       _mm256_cmp_ps(_mm256_load_ps(z), zero, _CMP_NEQ_UQ));
        return _mm256_movemask_ps(nz) != 0;
    }
#endif
};

// One sample of each level in 8 lanes (8 pixels, or a segment's 8 samples): texel alphas, colours and
// (lit) the normal mixed between the levels; zero in the lanes not read.
struct PacketTexels {
    alignas(32) float at0[8], at1[8];
    Lanes3 col0, col1, nrm;
};

// One sample of each level into lane j of a batch: texel alphas, colours and (lit) the normal mixed
// between the levels; false (lane left as it was, zero) where both alphas are zero: nothing to shade.
inline bool read_sample(const CpuLevel& L0, const CpuLevel& L1, bool blend, const LevelFetch& f0,
                        const LevelFetch& f1, float frac, bool lit, int j, float* at0, float* at1,
                        Lanes3& col0, Lanes3& col1, Lanes3& nrm) {
    glm::vec3 n0(0.0f), n1(0.0f);
    const glm::vec4 c = f0.word(L0, n0);
    const glm::vec4 c1 = !blend ? glm::vec4(0.0f) : f1.word(L1, n1);
    if (c.w <= 0.0f && c1.w <= 0.0f) return false;
    at0[j] = c.w, at1[j] = c1.w;
    col0.set(j, glm::vec3(c)), col1.set(j, glm::vec3(c1));
    if (lit) nrm.set(j, blend ? glm::mix(n0, n1, frac) : n0);
    return true;
}

}  // namespace
}  // namespace meso::cpu
