#include "render/cpu/tiled.h"

#include <atomic>
#include <chrono>

#include <glm/matrix.hpp>

#include "core/parallel.h"
#include "meso/error.h"

namespace meso::cpu {

namespace {

// A segment of opaque mode this short (relative to its depth) is the rounding of a ray that ends at the
// base surface on a tet's face (seen from the side the shell is not on, through a tube's open end, say):
// it finds no surface, or matter at w = 0 would be hit at its entry and speckle the base it lies on.
constexpr float kVanishing = 1e-5f;
inline bool vanishing(float t_in, float t_out) {
    return t_out - t_in <= kVanishing * t_out;
}

// Level of detail of a tet segment: log2 of the level-0 voxels one pixel spans at depth t.
float segment_lod(const FrameInput& in, const TetSetup& ts, float t) {
    const int last = in.volume.level_count() - 1;
    if (in.settings.mip_level >= 0) return float(std::min(in.settings.mip_level, last));
    float footprint = t * in.camera.pixel_angle() * ts.lod_scale;
    float l = footprint > 0.0f ? shading::fast_log2(footprint) + in.settings.lod_bias : 0.0f;
    return std::clamp(l, 0.0f, float(last));
}

// The object-space gradients of u, v and (smoothed) w at a point of the tet: a texture-space normal
// n_t goes to object space as normalize(n_t.x grad_u + n_t.y grad_v + n_t.z grad_w) (DESIGN section 8).
struct ShadingFrame {
    glm::vec3 gu, gv, gw;
    glm::vec3 normal(glm::vec3 nt) const {
        glm::vec3 n = nt.x * gu + nt.y * gv + nt.z * gw;
        float l2 = glm::dot(n, n);
        return l2 > 1e-20f ? n / std::sqrt(l2) : glm::vec3(0.0f);
    }
};

ShadingFrame shading_frame(const TetSetup& ts, glm::vec3 pos) {
    const glm::vec3 l = ts.B * (pos - ts.x0);
    glm::vec3 n = (1.0f - l.x - l.y - l.z) * ts.vn[0] + l.x * ts.vn[1] + l.y * ts.vn[2] + l.z * ts.vn[3];
    const float len = glm::length(n);
    const glm::vec3 gu(ts.A[0].x, ts.A[1].x, ts.A[2].x), gv(ts.A[0].y, ts.A[1].y, ts.A[2].y);
    const glm::vec3 gw_tet(ts.A[0].z, ts.A[1].z, ts.A[2].z);
    return {gu, gv, len > 0.0f ? ts.grad_w / len * n : gw_tet};
}

// Lit premultiplied colour of a sample of opacity a (premultiplied albedo in, specular scaled by a).
glm::vec3 shade(const RenderSettings& s, const ShadingFrame& frame, glm::vec3 premul, float a, glm::vec3 nt,
                glm::vec3 pos, glm::vec3 dir) {
    if (s.unlit) return premul;
    glm::vec3 spec(0.0f);
    glm::vec3 light = shading::lighting(s, pos, frame.normal(nt), -dir, spec);
    return premul * light + a * spec;
}

// False when the texture-space box [lo, hi] holds only empty bricks on the levels a segment samples (L1
// only where it blends): every sample in it is then exactly zero.
bool levels_maybe_occupied(const CpuLevel& L0, const CpuLevel& L1, bool blend, glm::vec3 lo,
                           glm::vec3 hi) {
    return box_maybe_occupied(L0, lo, hi) || (blend && box_maybe_occupied(L1, lo, hi));
}
// False when no cell of the box is dense on the levels a segment samples: opaque mode's search of
// alpha8 finds no surface there.
bool levels_maybe_dense(const CpuLevel& L0, const CpuLevel& L1, bool blend, glm::vec3 lo,
                        glm::vec3 hi) {
    return box_maybe_dense(L0, lo, hi) || (blend && box_maybe_dense(L1, lo, hi));
}

// Colour and (when `normal` is given) texture normal at point q of texture space: each level's cell,
// mixed by frac where the segment blends; zero where both levels' bricks are empty. What opaque mode
// shades its hit with.
glm::vec3 surface_texel(const CpuLevel& L0, const CpuLevel& L1, bool blend, float frac, glm::vec3 q,
                        glm::vec3* normal) {
    if (normal) *normal = glm::vec3(0.0f);
    const TrilinearCell h0 = trilinear_cell(L0, q), h1 = blend ? trilinear_cell(L1, q) : h0;
    if (!maybe_occupied(L0, h0) && !(blend && maybe_occupied(L1, h1))) return glm::vec3(0.0f);
    glm::vec3 r = trilinear_surface8(L0, h0, normal);
    if (blend) {
        glm::vec3 n1;
        r = glm::mix(r, trilinear_surface8(L1, h1, normal ? &n1 : nullptr), frac);
        if (normal) *normal = glm::mix(*normal, n1, frac);
    }
    return r;
}

// Where one level's sample reads: a layered brick's layer table along w (texture fetches of fog and
// other layered media stay in the L1 cache), else the trilinear cell. The same values either way.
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
    glm::vec4 rgba(const CpuLevel& l) const {
        return layered ? layer_rgba(l, lc) : fetch_rgba(l, cell);
    }
    glm::vec3 normal(const CpuLevel& l) const {
        return layered ? layer_normal(l, lc) : trilinear_normals(l, cell);
    }
};

#if defined(MESO_SIMD8)
// The bricks of 8 sample points on one level and, for the layered ones, their layer cells: brick_at and
// layer_cell on 8 lanes (a batch in fog then needs no per-sample set-up). Bit k of `layered` / `empty`
// is lane k's brick kind.
struct Bricks8 {
    alignas(32) int iz[8], iz1[8];
    alignas(32) float tz[8];
    unsigned layered = 0, empty = 0;
    LayerCell layer(int j) const { return {iz[j], iz1[j], tz[j]}; }
};
// Lanes a packet does not use may hold any coordinate (a ray nearly parallel to a face divides by almost
// nothing): NaN and huge values become 2^20, so that every lane's texel index stays inside the level
// (min and max return their second operand where the first is NaN; w is clamped to the layers anyway).
inline __m256 finite_coordinate(__m256 u) {
    return _mm256_max_ps(_mm256_min_ps(u, _mm256_set1_ps(1048576.0f)), _mm256_set1_ps(-1048576.0f));
}

// Voxel coordinate of the cell's lower corner along a wrapping axis of n voxels (as trilinear_cell).
inline __m256i wrapped_corner8(const float* q, int n) {
    const __m256 u = finite_coordinate(_mm256_load_ps(q));
    const __m256 x = _mm256_sub_ps(
        _mm256_mul_ps(_mm256_sub_ps(u, _mm256_floor_ps(u)), _mm256_set1_ps(float(n))), _mm256_set1_ps(0.5f));
    __m256i i = _mm256_cvttps_epi32(_mm256_floor_ps(x));
    const __m256i vn = _mm256_set1_epi32(n);
    i = _mm256_add_epi32(i, _mm256_and_si256(_mm256_cmpgt_epi32(_mm256_setzero_si256(), i), vn));
    return _mm256_sub_epi32(i, _mm256_andnot_si256(_mm256_cmpgt_epi32(vn, i), vn));
}
// The cell's continuous coordinate along w, clamped (cell_z).
inline __m256 clamped_z8(const float* q, int nz) {
    return _mm256_min_ps(
        _mm256_max_ps(
            _mm256_sub_ps(_mm256_mul_ps(_mm256_load_ps(q), _mm256_set1_ps(float(nz))), _mm256_set1_ps(0.5f)),
            _mm256_setzero_ps()),
        _mm256_set1_ps(float(nz - 1)));
}

void bricks8(const CpuLevel& l, const float* px, const float* py, const float* pz, Bricks8& out) {
    const __m256i ix = wrapped_corner8(px, l.nx), iy = wrapped_corner8(py, l.ny);
    const __m256 z = clamped_z8(pz, l.nz);
    const __m256 fz = _mm256_floor_ps(z);
    const __m256i iz = _mm256_cvttps_epi32(fz);
    _mm256_store_si256(reinterpret_cast<__m256i*>(out.iz), iz);
    _mm256_store_si256(
        reinterpret_cast<__m256i*>(out.iz1),
        _mm256_min_epi32(_mm256_add_epi32(iz, _mm256_set1_epi32(1)), _mm256_set1_epi32(l.nz - 1)));
    _mm256_store_ps(out.tz, _mm256_sub_ps(z, fz));
    const __m256i b = _mm256_add_epi32(
        _mm256_mullo_epi32(
            _mm256_add_epi32(_mm256_mullo_epi32(_mm256_srai_epi32(iz, kBrickShift), _mm256_set1_epi32(l.by)),
                             _mm256_srai_epi32(iy, kBrickShift)),
            _mm256_set1_epi32(l.bx)),
        _mm256_srai_epi32(ix, kBrickShift));
    const __m256i kind =
        _mm256_and_si256(_mm256_i32gather_epi32(reinterpret_cast<const int*>(l.occupied.data()), b, 1),
                         _mm256_set1_epi32(0xff));
    out.layered = unsigned(
        _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(kind, _mm256_set1_epi32(kBrickLayered)))));
    out.empty = unsigned(
        _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(kind, _mm256_set1_epi32(kBrickEmpty)))));
}
#endif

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

// One sample of each level into lane j of a batch: texel alphas, colours and (lit) the normal mixed
// between the levels; false (lane left as it was, zero) where both alphas are zero: nothing to shade.
inline bool read_sample(const CpuLevel& L0, const CpuLevel& L1, bool blend, const LevelFetch& f0,
                        const LevelFetch& f1, float frac, bool lit, int j, float* at0, float* at1,
                        Lanes3& col0, Lanes3& col1, Lanes3& nrm) {
    const glm::vec4 c = f0.rgba(L0);
    const glm::vec4 c1 = blend ? f1.rgba(L1) : glm::vec4(0.0f);
    if (c.w <= 0.0f && c1.w <= 0.0f) return false;
    at0[j] = c.w, at1[j] = c1.w;
    col0.set(j, glm::vec3(c)), col1.set(j, glm::vec3(c1));
    if (lit) {
        glm::vec3 nt = f0.normal(L0);
        if (blend) nt = glm::mix(nt, f1.normal(L1), frac);
        nrm.set(j, nt);
    }
    return true;
}

#if defined(MESO_SIMD8)
// shade for 8 samples of a batch (texture normals nt, depths t along the ray), lane by lane the same
// operations as shade and shading::lighting.
// Each lane has its own gradient of w (`gw`) and ray direction (`dir`): the 8 samples may be along one
// ray or across 8 pixels.
void shade8(const RenderSettings& s, glm::vec3 frame_gu, glm::vec3 frame_gv, const Lanes3& gw_lanes,
            const Lanes3& premul, const float* a, const Lanes3& nt, const float* t, glm::vec3 eye,
            const Lanes3& dir, Lanes3& out) {
    struct V3 {
        __m256 x, y, z;
    };
    auto set = [](glm::vec3 v) { return V3{_mm256_set1_ps(v.x), _mm256_set1_ps(v.y), _mm256_set1_ps(v.z)}; };
    auto load = [](const Lanes3& v) {
        return V3{_mm256_load_ps(v.x), _mm256_load_ps(v.y), _mm256_load_ps(v.z)};
    };
    auto dot = [](const V3& p, const V3& q) {
        return _mm256_fmadd_ps(p.z, q.z, _mm256_fmadd_ps(p.y, q.y, _mm256_mul_ps(p.x, q.x)));
    };
    auto madd = [](const V3& acc, __m256 k, const V3& v, __m256 mask) {  // acc + k v where mask
        return V3{_mm256_add_ps(acc.x, _mm256_and_ps(mask, _mm256_mul_ps(k, v.x))),
                  _mm256_add_ps(acc.y, _mm256_and_ps(mask, _mm256_mul_ps(k, v.y))),
                  _mm256_add_ps(acc.z, _mm256_and_ps(mask, _mm256_mul_ps(k, v.z)))};
    };
    const __m256 zero = _mm256_setzero_ps(), one = _mm256_set1_ps(1.0f);
    // Object-space unit normal (zero where the texture has no orientation).
    const V3 tn = load(nt), gu = set(frame_gu), gv = set(frame_gv), gw = load(gw_lanes), dl = load(dir);
    V3 n{_mm256_fmadd_ps(tn.z, gw.x, _mm256_fmadd_ps(tn.y, gv.x, _mm256_mul_ps(tn.x, gu.x))),
         _mm256_fmadd_ps(tn.z, gw.y, _mm256_fmadd_ps(tn.y, gv.y, _mm256_mul_ps(tn.x, gu.y))),
         _mm256_fmadd_ps(tn.z, gw.z, _mm256_fmadd_ps(tn.y, gv.z, _mm256_mul_ps(tn.x, gu.z)))};
    const __m256 l2 = dot(n, n);
    const __m256 has = _mm256_cmp_ps(l2, _mm256_set1_ps(1e-20f), _CMP_GT_OQ);
    const __m256 inv_len = _mm256_div_ps(one, _mm256_sqrt_ps(_mm256_blendv_ps(one, l2, has)));
    n = {_mm256_and_ps(has, _mm256_mul_ps(n.x, inv_len)), _mm256_and_ps(has, _mm256_mul_ps(n.y, inv_len)),
         _mm256_and_ps(has, _mm256_mul_ps(n.z, inv_len))};
    const __m256 oriented = _mm256_cmp_ps(dot(n, n), zero, _CMP_GT_OQ);
    const V3 view{_mm256_sub_ps(zero, dl.x), _mm256_sub_ps(zero, dl.y), _mm256_sub_ps(zero, dl.z)};
    V3 diffuse = set(s.ambient), spec{zero, zero, zero};
    const __m256 all = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
    for (const Light& l : s.lights) {
        V3 to_light = set(l.vector), radiance = set(l.colour);
        __m256 valid = all;
        if (l.type == Light::Type::Point) {
            const __m256 tt = _mm256_loadu_ps(t);
            const V3 pos{_mm256_fmadd_ps(tt, dl.x, _mm256_set1_ps(eye.x)),
                         _mm256_fmadd_ps(tt, dl.y, _mm256_set1_ps(eye.y)),
                         _mm256_fmadd_ps(tt, dl.z, _mm256_set1_ps(eye.z))};
            to_light = {_mm256_sub_ps(to_light.x, pos.x), _mm256_sub_ps(to_light.y, pos.y),
                        _mm256_sub_ps(to_light.z, pos.z)};
            const __m256 d2 = dot(to_light, to_light);
            valid = _mm256_cmp_ps(d2, zero, _CMP_GT_OQ);
            const __m256 safe = _mm256_blendv_ps(one, d2, valid),
                         inv = _mm256_div_ps(one, _mm256_sqrt_ps(safe));
            to_light = {_mm256_mul_ps(to_light.x, inv), _mm256_mul_ps(to_light.y, inv),
                        _mm256_mul_ps(to_light.z, inv)};
            radiance = {_mm256_div_ps(radiance.x, safe), _mm256_div_ps(radiance.y, safe),
                        _mm256_div_ps(radiance.z, safe)};
        }
        // Unoriented samples take the light whole (an isotropic medium).
        diffuse = madd(diffuse, one, radiance, _mm256_andnot_ps(oriented, valid));
        const __m256 ndl = dot(n, to_light);
        const __m256 lit =
            _mm256_and_ps(_mm256_and_ps(oriented, valid), _mm256_cmp_ps(ndl, zero, _CMP_GT_OQ));
        diffuse = madd(diffuse, ndl, radiance, lit);
        if (!(s.specular > 0.0f)) continue;
        const V3 h{_mm256_add_ps(to_light.x, view.x), _mm256_add_ps(to_light.y, view.y),
                   _mm256_add_ps(to_light.z, view.z)};
        const __m256 hl = dot(h, h), hl_ok = _mm256_cmp_ps(hl, zero, _CMP_GT_OQ);
        const __m256 ndh = _mm256_div_ps(dot(n, h), _mm256_sqrt_ps(_mm256_blendv_ps(one, hl, hl_ok)));
        const __m256 shiny = _mm256_and_ps(_mm256_and_ps(lit, hl_ok), _mm256_cmp_ps(ndh, zero, _CMP_GT_OQ));
        const __m256 pw = shading::fast_exp2_8(_mm256_mul_ps(
            _mm256_set1_ps(s.shininess), shading::fast_log2_8(_mm256_blendv_ps(one, ndh, shiny))));
        spec = madd(spec, _mm256_mul_ps(_mm256_set1_ps(s.specular), pw), radiance, shiny);
    }
    const V3 pm = load(premul);
    const __m256 av = _mm256_loadu_ps(a);
    _mm256_store_ps(out.x, _mm256_fmadd_ps(av, spec.x, _mm256_mul_ps(pm.x, diffuse.x)));
    _mm256_store_ps(out.y, _mm256_fmadd_ps(av, spec.y, _mm256_mul_ps(pm.y, diffuse.y)));
    _mm256_store_ps(out.z, _mm256_fmadd_ps(av, spec.z, _mm256_mul_ps(pm.z, diffuse.z)));
}
#endif

}  // namespace

void TiledRenderer::march_segment(const FrameInput& in, uint32_t t, size_t i, float t_in, float t_out, int N,
                                  TileScratch& sc, TileCounters& counters) const {
    const RenderSettings& s = in.settings;
    if (s.opaque && vanishing(t_in, t_out)) return;
    const TetSetup& ts = tets_[t];
    const glm::vec3 d = sc.dir(i), eye = in.camera.eye;
    ++counters.segments;
    const glm::vec3 ad = ts.A * d;
    const float lod = segment_lod(in, ts, 0.5f * (t_in + t_out));
    const int k0 = int(lod), last = in.volume.level_count() - 1;
    const float frac = lod - float(k0);
    const bool blend = frac > 1.0f / 256.0f && k0 < last;
    const CpuLevel& L0 = cache_->levels[size_t(k0)];
    const CpuLevel& L1 = cache_->levels[size_t(blend ? k0 + 1 : k0)];
    // Both levels' bricks are empty at q: the sample there is exactly zero (no cell needed).
    auto empty_at = [&](glm::vec3 q) {
        return !maybe_occupied_at(L0, q) && !(blend && maybe_occupied_at(L1, q));
    };
    auto cells_at = [&](glm::vec3 q, TrilinearCell& h0, TrilinearCell& h1) {
        h0 = trilinear_cell(L0, q);
        if (blend) h1 = trilinear_cell(L1, q);
    };
    if (s.min_samples_per_voxel > 0.0f) {  // voxels of the finer level crossed, times the density
        const float voxels =
            (t_out - t_in) * glm::length(glm::vec3(float(L0.nx), float(L0.ny), float(L0.nz)) * ad);
        N = std::max(N, int(std::min(std::ceil(s.min_samples_per_voxel * voxels), 4096.0f)));
    }
    const float ds = (t_out - t_in) / float(N);
    const glm::vec3 step = ds * ad;
    glm::vec3 p = ts.eye_tex + (t_in + 0.5f * ds) * ad;
    {
        // Every point the segment may sample lies between its ends, give or take the rounding of N
        // steps: when no brick in that box holds anything, every sample is exactly zero; in opaque
        // mode's search of alpha8, when none holds a dense cell, no sample is a surface.
        const glm::vec3 q0 = ts.eye_tex + t_in * ad, q1 = ts.eye_tex + t_out * ad;
        const glm::vec3 reach = glm::max(glm::abs(q0), glm::abs(q1)) + glm::abs(step) + 1.0f;
        const glm::vec3 pad = reach * (float(N + 8) * 2.4e-7f);
        const glm::vec3 lo = glm::min(q0, q1) - pad, hi = glm::max(q0, q1) + pad;
        const bool dense = s.opaque && !L0.alpha8.empty() && !L1.alpha8.empty();
        if (dense ? !levels_maybe_dense(L0, L1, blend, lo, hi)
                  : !levels_maybe_occupied(L0, L1, blend, lo, hi)) {
            counters.samples += uint64_t(N);
            return;
        }
    }
    const float e0 = ds / (s.unit_length * L0.layer_length), e1 = ds / (s.unit_length * L1.layer_length);
    const bool lit = !s.unlit, glow = in.volume.emissive();
    // The segment's shading frame, made when a sample first needs it (opaque mode: at its hit; fog and
    // other media without orientation: never).
    ShadingFrame frame{};
    bool have_frame = false;
    auto need_frame = [&] {
        if (!have_frame) frame = shading_frame(ts, eye + (0.5f * (t_in + t_out)) * d), have_frame = true;
    };
    shading::Accum acc{sc.colour[i], sc.alpha[i]};
    float t_sample = t_in + 0.5f * ds;
    // Opaque mode: alpha of the previous sample of this segment (-1: none). Only within the segment:
    // opaque mode's tet order is only roughly front to back, so the pixel's previous segment may lie
    // anywhere.
    float prev_alpha = -1.0f;
    // Opaque mode (DESIGN section 6: the first a_t >= 0.5 is the surface): the surface lies between a
    // sample below 0.5 (or the segment's entry) and the next one at or above it. It is found by
    // bisection, then linear interpolation, and shaded there, so that an opaque texture's surface and
    // silhouette do not step with the sample spacing. A segment that enters inside matter hits at its
    // entry; the z-buffer keeps the nearest hit over all tets.
    // Opaque mode searches alpha8 (the surface's colour and normal come from the full texels).
    const bool alpha8 = !L0.alpha8.empty() && !L1.alpha8.empty();
    auto alpha_at = [&](const TrilinearCell& h0, const TrilinearCell& h1) {
        if (!alpha8) {
            float a = fetch_rgba(L0, h0).w;
            return blend ? glm::mix(a, fetch_rgba(L1, h1).w, frac) : a;
        }
        float a = trilinear_alpha8(L0, h0);
        return blend ? glm::mix(a, trilinear_alpha8(L1, h1), frac) : a;
    };
    auto fetch_alpha = [&](float t) {
        const glm::vec3 q = ts.eye_tex + t * ad;
        if (empty_at(q)) return 0.0f;
        TrilinearCell h0, h1{};
        cells_at(q, h0, h1);
        return alpha_at(h0, h1);
    };
    auto surface_hit = [&](float t0, float a0, float t1, float a1) {
        float t_hit = t0;
        if (a0 < 0.5f) {
            for (int b = 0; b < 4; ++b) {
                const float tm = 0.5f * (t0 + t1), am = fetch_alpha(tm);
                if (am >= 0.5f)
                    t1 = tm, a1 = am;
                else
                    t0 = tm, a0 = am;
            }
            t_hit = t0 + (t1 - t0) * (0.5f - a0) / std::max(a1 - a0, 1e-12f);
        }
        glm::vec3 nh(0.0f);
        const glm::vec3 ch = surface_texel(L0, L1, blend, frac, ts.eye_tex + t_hit * ad, lit ? &nh : nullptr);
        sc.t_limit[i] = t_hit;
        sc.base_hit[i] = 0;
        if (lit) need_frame();
        sc.colour[i] = shade(s, frame, ch, 1.0f, nh, eye + t_hit * d, d);
        sc.alpha[i] = 1.0f;
    };
    if (!s.opaque && !glow) {
        // Semi-transparent: fetch a batch of samples, correct their opacities together (the latency of
        // one sample's log2 and exp2 otherwise dominates), then composite them in order. A batch may
        // fetch up to 7 samples past an early termination.
        constexpr int kBatch = 8;
        // shade8's light for samples without orientation when every light is directional: the ambient
        // plus each light whole, summed in shade8's order.
        alignas(32) float at0[kBatch], at1[kBatch], a0[kBatch], a1[kBatch], a[kBatch], tb[kBatch];
        Lanes3 col0, col1, nrm, premul;
        [[maybe_unused]] Lanes3 lit_colour, gw, dir;
        [[maybe_unused]] bool have_lanes = false;
        for (int n0 = 0; n0 < N; n0 += kBatch) {
            const int m = std::min(kBatch, N - n0);
            bool any = false;
            for (int j = 0; j < kBatch; ++j) {
                at0[j] = at1[j] = 0.0f, tb[j] = t_sample;
                col0.set(j, glm::vec3(0.0f)), col1.set(j, glm::vec3(0.0f)), nrm.set(j, glm::vec3(0.0f));
            }
            for (int j = 0; j < m; ++j, p += step, t_sample += ds) {
                ++counters.samples;
                tb[j] = t_sample;
                const uint8_t b0 = brick_at(L0, p), b1 = blend ? brick_at(L1, p) : kBrickEmpty;
                if (b0 == kBrickEmpty && b1 == kBrickEmpty) continue;
                LevelFetch f0(L0, b0, p), f1;
                if (blend) f1 = LevelFetch(L1, b1, p);
                if (!read_sample(L0, L1, blend, f0, f1, frac, lit, j, at0, at1, col0, col1, nrm)) continue;
                any = true;
            }
            if (!any) continue;
            shading::corrected_opacity8(at0, e0, a0);
            if (blend) shading::corrected_opacity8(at1, e1, a1);
            for (int j = 0; j < kBatch; ++j) {
                a[j] = a0[j];
                premul.x[j] = col0.x[j] * a0[j], premul.y[j] = col0.y[j] * a0[j],
                premul.z[j] = col0.z[j] * a0[j];
            }
            if (blend)
                for (int j = 0; j < kBatch; ++j) {
                    premul.x[j] += frac * (col1.x[j] * a1[j] - premul.x[j]);
                    premul.y[j] += frac * (col1.y[j] * a1[j] - premul.y[j]);
                    premul.z[j] += frac * (col1.z[j] * a1[j] - premul.z[j]);
                    a[j] += frac * (a1[j] - a[j]);
                }
#if defined(MESO_SIMD8)
            if (lit && !nrm.any_nonzero() && unoriented_light_) {
                // No sample has an orientation and every light is directional: shade8's light is
                // the same factor for all (ambient plus each light whole, no specular).
                for (int j = 0; j < kBatch; ++j) {
                    lit_colour.x[j] = premul.x[j] * k_unoriented_.x,
                    lit_colour.y[j] = premul.y[j] * k_unoriented_.y;
                    lit_colour.z[j] = premul.z[j] * k_unoriented_.z;
                }
            } else if (lit) {
                if (!have_lanes) {  // the segment's frame and ray in every lane, once
                    need_frame();
                    for (int j = 0; j < kBatch; ++j) gw.set(j, frame.gw), dir.set(j, d);
                    have_lanes = true;
                }
                shade8(s, frame.gu, frame.gv, gw, premul, a, nrm, tb, eye, dir, lit_colour);
            }
#else
            if (lit) need_frame();
#endif
            for (int j = 0; j < m; ++j) {
                if (at0[j] <= 0.0f && at1[j] <= 0.0f) continue;
                if (a[j] <= 0.0f) continue;
#if defined(MESO_SIMD8)
                const glm::vec3 colour = lit ? lit_colour.get(j) : premul.get(j);
#else
                const glm::vec3 colour = shade(s, frame, premul.get(j), a[j],
                                               lit ? nrm.get(j) : glm::vec3(0.0f), eye + tb[j] * d, d);
#endif
                acc.add(colour, a[j]);
                if (acc.alpha > s.termination) {
                    sc.colour[i] = acc.colour, sc.alpha[i] = acc.alpha;
                    return;
                }
            }
        }
        sc.colour[i] = acc.colour, sc.alpha[i] = acc.alpha;
        return;
    }
    for (int n = 0; n < N; ++n, p += step, t_sample += ds) {
        ++counters.samples;
        if (empty_at(p)) {
            prev_alpha = 0.0f;
            continue;
        }
        TrilinearCell cell0, cell1{};
        cells_at(p, cell0, cell1);
        if (s.opaque) {
            const float a = alpha_at(cell0, cell1);
            if (a >= 0.5f) {
                const float t0 = prev_alpha >= 0.0f ? t_sample - ds : t_in;
                surface_hit(t0, prev_alpha >= 0.0f ? prev_alpha : fetch_alpha(t0), t_sample, a);
                return;
            }
            prev_alpha = a;
            continue;
        }
        // Transparent with glow (the batched loop above has the rest).
        glm::vec4 c = fetch_rgba(L0, cell0), c1(0.0f);
        if (blend) c1 = fetch_rgba(L1, cell1);
        if (glow) {
            // Glow: (1 - A) e ds / L_k, opacity unchanged.
            glm::vec3 e = trilinear(L0.emission, cell0) * e0;
            if (blend) e = glm::mix(e, trilinear(L1.emission, cell1) * e1, frac);
            acc.colour += (1.0f - acc.alpha) * e;
        }
        if (c.w <= 0.0f && c1.w <= 0.0f) {  // empty space: nothing to shade
            prev_alpha = 0.0f;
            continue;
        }
        glm::vec3 nt(0.0f);
        if (lit) {
            nt = trilinear_normals(L0, cell0);
            if (blend) nt = glm::mix(nt, trilinear_normals(L1, cell1), frac);
        }
        float a = shading::corrected_opacity(c.w, e0);
        glm::vec3 premul = glm::vec3(c) * a;
        if (blend) {
            float a1 = shading::corrected_opacity(c1.w, e1);
            premul = glm::mix(premul, glm::vec3(c1) * a1, frac);
            a = glm::mix(a, a1, frac);
        }
        if (a <= 0.0f) continue;
        if (lit) need_frame();
        acc.add(shade(s, frame, premul, a, nt, eye + t_sample * d, d), a);
        if (acc.alpha > s.termination) break;
    }
    if (!s.opaque) {
        sc.colour[i] = acc.colour, sc.alpha[i] = acc.alpha;
        return;
    }
    // The surface may also lie between the last sample and the segment's exit.
    const float a_exit = fetch_alpha(t_out);
    if (a_exit >= 0.5f) surface_hit(t_in + (float(N) - 0.5f) * ds, std::max(prev_alpha, 0.0f), t_out, a_exit);
}

#if defined(MESO_SIMD8)
namespace {
// Lane k's read of level l for a packet: its layer cell from the 8-lane brick look-up where layered,
// else its trilinear cell at p.
LevelFetch lane_fetch(const CpuLevel& l, const Bricks8& b, int k, glm::vec3 p) {
    LevelFetch f;
    f.layered = (b.layered >> k) & 1u;
    if (f.layered)
        f.lc = b.layer(k);
    else
        f.cell = trilinear_cell(l, p);
    return f;
}

// The bricks of 8 points on the levels a packet samples (L1 only when it blends: otherwise every lane
// counts as empty there); returns the lanes not empty on both.
unsigned level_bricks8(const CpuLevel& L0, const CpuLevel& L1, bool blend, const float (*ps)[8],
                       Bricks8& b0, Bricks8& b1) {
    bricks8(L0, ps[0], ps[1], ps[2], b0);
    if (blend)
        bricks8(L1, ps[0], ps[1], ps[2], b1);
    else
        b1.empty = ~0u;
    return ~(b0.empty & b1.empty) & 0xffu;
}

// What both packet marches share: 8 pixels' rays through one tet and the tet's level of detail.
using V8 = __m256;
inline V8 set8(float v) {
    return _mm256_set1_ps(v);
}
inline V8 mask_of(unsigned bits) {  // lane k all ones where bit k is set
    const __m256i bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    return _mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(int(bits)), bit), bit));
}
inline unsigned bits_of(V8 m) {
    return unsigned(_mm256_movemask_ps(m));
}

struct PacketRays {
    Lanes3 dir;  // lanes outside the packet get a harmless (0, 0, 1)
    V8 dx, dy, dz, t_in, t_out;
    V8 ax, ay, az;           // the direction in texture space (A d)
    unsigned hit = 0;        // lanes whose ray meets the tet: t_in < t_out, as tet_segment
    unsigned near_miss = 0;  // lanes that miss by a hair, which tet_segment may see otherwise
};
PacketRays packet_rays(const TetSetup& ts, const TileScratch& sc, size_t i0, unsigned lanes) {
    PacketRays r;
    // The lanes' directions and limits, whole from the tile's arrays (lanes off: not read).
    const V8 on = mask_of(lanes);
    const __m256i load = _mm256_castps_si256(on);
    r.dx = _mm256_maskload_ps(sc.dir_x.data() + i0, load),
    r.dy = _mm256_maskload_ps(sc.dir_y.data() + i0, load);
    r.dz = _mm256_blendv_ps(set8(1.0f), _mm256_maskload_ps(sc.dir_z.data() + i0, load), on);
    _mm256_store_ps(r.dir.x, r.dx), _mm256_store_ps(r.dir.y, r.dy), _mm256_store_ps(r.dir.z, r.dz);
    V8 miss = _mm256_setzero_ps();
    r.t_in = _mm256_setzero_ps(), r.t_out = _mm256_maskload_ps(sc.t_limit.data() + i0, load);
    for (size_t f = 0; f < 4; ++f) {
        const V8 den =
            _mm256_fmadd_ps(set8(ts.n[f].z), r.dz,
                            _mm256_fmadd_ps(set8(ts.n[f].y), r.dy, _mm256_mul_ps(set8(ts.n[f].x), r.dx)));
        const V8 q = _mm256_div_ps(set8(ts.num[f]), den);
        r.t_out = _mm256_blendv_ps(r.t_out, _mm256_min_ps(r.t_out, q),
                                   _mm256_cmp_ps(den, _mm256_setzero_ps(), _CMP_GT_OQ));
        r.t_in = _mm256_blendv_ps(r.t_in, _mm256_max_ps(r.t_in, q),
                                  _mm256_cmp_ps(den, _mm256_setzero_ps(), _CMP_LT_OQ));
        if (ts.num[f] < 0.0f) miss = _mm256_or_ps(miss, _mm256_cmp_ps(den, _mm256_setzero_ps(), _CMP_EQ_OQ));
    }
    r.hit = lanes & bits_of(_mm256_andnot_ps(miss, _mm256_cmp_ps(r.t_in, r.t_out, _CMP_LT_OQ)));
    r.near_miss =
        lanes & ~r.hit & ~bits_of(miss) &
        bits_of(_mm256_cmp_ps(_mm256_sub_ps(r.t_in, r.t_out),
                              _mm256_mul_ps(set8(1e-5f), _mm256_add_ps(r.t_out, set8(1.0f))), _CMP_LE_OQ));
    const glm::mat3& A = ts.A;
    auto row = [&](int c) {
        return _mm256_fmadd_ps(set8(A[2][c]), r.dz,
                               _mm256_fmadd_ps(set8(A[1][c]), r.dy, _mm256_mul_ps(set8(A[0][c]), r.dx)));
    };
    r.ax = row(0), r.ay = row(1), r.az = row(2);
    return r;
}

// The packet's levels (segment_lod per lane): the finer level k0 of its first active lane; lanes on
// another leave `active` for `rejected` (they go one by one). frac is each lane's weight of level
// k0 + 1, zero where march_segment would not blend.
struct PacketLevels {
    int k0 = 0;
    bool blend = false;
    alignas(32) float frac[8] = {};
};
PacketLevels packet_levels(const FrameInput& in, const TetSetup& ts, V8 t_mid, unsigned& active,
                           unsigned& rejected) {
    const RenderSettings& s = in.settings;
    const int last = in.volume.level_count() - 1;
    alignas(32) float lods[8];
    if (s.mip_level >= 0) {
        _mm256_store_ps(lods, set8(float(std::min(s.mip_level, last))));
    } else {
        const V8 footprint =
            _mm256_mul_ps(_mm256_mul_ps(t_mid, set8(in.camera.pixel_angle())), set8(ts.lod_scale));
        const V8 pos = _mm256_cmp_ps(footprint, _mm256_setzero_ps(), _CMP_GT_OQ);
        const V8 l = _mm256_and_ps(
            pos, _mm256_add_ps(shading::fast_log2_8(_mm256_blendv_ps(set8(1.0f), footprint, pos)),
                               set8(s.lod_bias)));
        _mm256_store_ps(lods, _mm256_min_ps(_mm256_max_ps(l, _mm256_setzero_ps()), set8(float(last))));
    }
    PacketLevels pl;
    if (!active) return pl;
    pl.k0 = int(lods[__builtin_ctz(active)]);
    for (int k = 0; k < 8; ++k) {
        if (!((active >> k) & 1u)) continue;
        if (int(lods[k]) != pl.k0) {
            rejected |= 1u << k, active &= ~(1u << k);
            continue;
        }
        const float frac = lods[k] - float(pl.k0);
        const bool b = frac > 1.0f / 256.0f && pl.k0 < last;
        pl.frac[k] = b ? frac : 0.0f;  // a lane that does not blend mixes in nothing of the next level
        pl.blend = pl.blend || b;
    }
    return pl;
}

// The set-up both packet marches share: the rays through the tet, the lanes that meet it on one finer
// level, and that level and the next.
struct Packet {
    PacketRays rays;
    PacketLevels pl;
    V8 t_mid;
    const CpuLevel* L0 = nullptr;
    const CpuLevel* L1 = nullptr;
    unsigned active = 0, rejected = 0;  // lanes the packet marches; lanes it leaves to march_segment
};
Packet start_packet(const FrameInput& in, const VolumeCache& cache, const TetSetup& ts, const TileScratch& sc,
                    size_t i0, unsigned lanes) {
    Packet pk;
    pk.rays = packet_rays(ts, sc, i0, lanes);
    pk.active = pk.rays.hit, pk.rejected = pk.rays.near_miss;
    if (!pk.active) return pk;
    pk.t_mid = _mm256_mul_ps(set8(0.5f), _mm256_add_ps(pk.rays.t_in, pk.rays.t_out));
    pk.pl = packet_levels(in, ts, pk.t_mid, pk.active, pk.rejected);
    pk.L0 = &cache.levels[size_t(pk.pl.k0)];
    pk.L1 = &cache.levels[size_t(pk.pl.blend ? pk.pl.k0 + 1 : pk.pl.k0)];
    return pk;
}

// As march_segment's box test, for the union of the active lanes' segments (their ends, widened by
// what the rounding of `steps` steps may move a sample): false when it holds only empty bricks, or
// (`dense`, opaque mode's search) no dense cell.
bool packet_may_hold(const Packet& pk, const TetSetup& ts, int steps, bool dense) {
    if (!dense && !has_empty_bricks(*pk.L0) && !(pk.pl.blend && has_empty_bricks(*pk.L1))) return true;
    alignas(32) float q[2][3][8];
    const V8 ends[2] = {pk.rays.t_in, pk.rays.t_out};
    for (int e = 0; e < 2; ++e) {
        _mm256_store_ps(q[e][0], _mm256_fmadd_ps(ends[e], pk.rays.ax, set8(ts.eye_tex.x)));
        _mm256_store_ps(q[e][1], _mm256_fmadd_ps(ends[e], pk.rays.ay, set8(ts.eye_tex.y)));
        _mm256_store_ps(q[e][2], _mm256_fmadd_ps(ends[e], pk.rays.az, set8(ts.eye_tex.z)));
    }
    glm::vec3 lo(INFINITY), hi(-INFINITY), reach(0.0f);
    for (unsigned rest = pk.active; rest; rest &= rest - 1) {
        const int k = __builtin_ctz(rest);
        for (int e = 0; e < 2; ++e) {
            const glm::vec3 v(q[e][0][k], q[e][1][k], q[e][2][k]);
            lo = glm::min(lo, v), hi = glm::max(hi, v), reach = glm::max(reach, glm::abs(v));
        }
    }
    const glm::vec3 pad = (reach + 1.0f) * (float(steps + 8) * 4.8e-7f);
    return dense ? levels_maybe_dense(*pk.L0, *pk.L1, pk.pl.blend, lo - pad, hi + pad)
                 : levels_maybe_occupied(*pk.L0, *pk.L1, pk.pl.blend, lo - pad, hi + pad);
}
}  // namespace
#endif

unsigned TiledRenderer::march_packet(const FrameInput& in, uint32_t t, size_t i0, unsigned lanes,
                                     TileScratch& sc, TileCounters& counters) const {
#if !defined(MESO_SIMD8)
    (void)in, (void)t, (void)i0, (void)sc, (void)counters;
    return lanes;
#else
    const RenderSettings& s = in.settings;
    const TetSetup& ts = tets_[t];
    const glm::vec3 eye = in.camera.eye;
    using V = __m256;
    const Packet pk = start_packet(in, *cache_, ts, sc, i0, lanes);
    const unsigned active = pk.active, rejected = pk.rejected;
    if (!active) return rejected;
    const Lanes3& dir = pk.rays.dir;
    const V t_in = pk.rays.t_in, t_out = pk.rays.t_out, adx = pk.rays.ax, ady = pk.rays.ay, adz = pk.rays.az;
    const V t_mid = pk.t_mid;
    const bool blend = pk.pl.blend;
    const float* fracs = pk.pl.frac;
    const CpuLevel &L0 = *pk.L0, &L1 = *pk.L1;
    counters.segments += uint64_t(__builtin_popcount(active));
    // Sample count, step and first sample per lane.
    const V len = _mm256_sub_ps(t_out, t_in);
    V n_lane = set8(float(s.samples));
    if (s.min_samples_per_voxel > 0.0f) {  // as march_segment: voxels of the finer level crossed
        const V vx = _mm256_mul_ps(adx, set8(float(L0.nx))), vy = _mm256_mul_ps(ady, set8(float(L0.ny))),
                vz = _mm256_mul_ps(adz, set8(float(L0.nz)));
        const V voxels = _mm256_mul_ps(
            len, _mm256_sqrt_ps(_mm256_fmadd_ps(vz, vz, _mm256_fmadd_ps(vy, vy, _mm256_mul_ps(vx, vx)))));
        const V want = _mm256_min_ps(_mm256_ceil_ps(_mm256_mul_ps(set8(s.min_samples_per_voxel), voxels)),
                                     set8(4096.0f));
        n_lane = _mm256_max_ps(n_lane, _mm256_and_ps(mask_of(active), want));
    }
    alignas(32) float ns[8];
    _mm256_store_ps(ns, n_lane);
    int n_max = 0;
    for (int k = 0; k < 8; ++k)
        if ((active >> k) & 1u) n_max = std::max(n_max, int(ns[k]));
    // The accumulators, lane by lane.
    Lanes3 colour;
    alignas(32) float alpha[8];
    for (int k = 0; k < 8; ++k) {
        const bool on = (active >> k) & 1u;
        colour.set(k, on ? sc.colour[i0 + size_t(k)] : glm::vec3(0.0f));
        alpha[k] = on ? sc.alpha[i0 + size_t(k)] : 0.0f;
    }
    const V ds = _mm256_div_ps(len, n_lane);
    const V sx = _mm256_mul_ps(ds, adx), sy = _mm256_mul_ps(ds, ady), sz = _mm256_mul_ps(ds, adz);
    const V t_first = _mm256_fmadd_ps(set8(0.5f), ds, t_in);
    V px = _mm256_fmadd_ps(t_first, adx, set8(ts.eye_tex.x)),
      py = _mm256_fmadd_ps(t_first, ady, set8(ts.eye_tex.y)),
      pz = _mm256_fmadd_ps(t_first, adz, set8(ts.eye_tex.z));
    V t_sample = t_first;
    const V e0 = _mm256_div_ps(ds, set8(s.unit_length * L0.layer_length)),
            e1 = _mm256_div_ps(ds, set8(s.unit_length * L1.layer_length));
    const V frac = _mm256_load_ps(fracs);
    const bool lit = !s.unlit;
    // Shading frames, per lane when a lane first needs one.
    glm::vec3 gu(0.0f), gv(0.0f);
    Lanes3 gw{};
    unsigned framed = 0;
    alignas(32) float tmids[8];
    _mm256_store_ps(tmids, t_mid);
    V C[3] = {_mm256_load_ps(colour.x), _mm256_load_ps(colour.y), _mm256_load_ps(colour.z)};
    V Aacc = _mm256_load_ps(alpha);
    const V termination = set8(s.termination);
    unsigned done = 0;
    alignas(32) float at0[8], at1[8], ps[3][8], tb[8];
    Lanes3 col0, col1, nrm, premul, lit_colour;
    for (int n = 0; n < n_max; ++n) {
        const unsigned live = active & ~done & bits_of(_mm256_cmp_ps(set8(float(n)), n_lane, _CMP_LT_OQ));
        if (!live) break;
        counters.samples += uint64_t(__builtin_popcount(live));
        _mm256_store_ps(ps[0], px), _mm256_store_ps(ps[1], py), _mm256_store_ps(ps[2], pz);
        Bricks8 b0, b1;
        const unsigned fetch = live & level_bricks8(L0, L1, blend, ps, b0, b1);
        unsigned contrib = 0;
        const unsigned all_layered = blend ? b0.layered & b1.layered : b0.layered;
        if (fetch && (fetch & ~all_layered) == 0) {
            // Every lane that reads is in layered bricks (fog): gathers from the small layer tables.
            const V keep = mask_of(fetch);
            auto layer8 = [&](const CpuLevel& l, const Bricks8& b, float* a_out, Lanes3& c_out, V* n_out) {
                const __m256i iz = _mm256_load_si256(reinterpret_cast<const __m256i*>(b.iz)),
                              iz1 = _mm256_load_si256(reinterpret_cast<const __m256i*>(b.iz1));
                const V tz = _mm256_load_ps(b.tz);
                // Texel indices of the two layers in the tables (4 floats a colour, 3 a normal).
                const __m256i c_lo = _mm256_slli_epi32(iz, 2), c_hi = _mm256_slli_epi32(iz1, 2);
                auto lerp = [&](const float* base, __m256i lo_i, __m256i hi_i) {
                    const V lo = _mm256_i32gather_ps(base, lo_i, 4), hi = _mm256_i32gather_ps(base, hi_i, 4);
                    return _mm256_add_ps(lo, _mm256_mul_ps(tz, _mm256_sub_ps(hi, lo)));  // as layer_sse
                };
                const float* rgba = &l.layer_rgba.data()->x;
                _mm256_store_ps(a_out, _mm256_and_ps(keep, lerp(rgba + 3, c_lo, c_hi)));
                float* out[3] = {c_out.x, c_out.y, c_out.z};
                for (int c = 0; c < 3; ++c)  // a lerp between equal colours returns the colour
                    _mm256_store_ps(
                        out[c],
                        _mm256_and_ps(keep, l.layer_one_colour ? set8(rgba[c]) : lerp(rgba + c, c_lo, c_hi)));
                if (n_out && l.layer_no_normals) {
                    for (int c = 0; c < 3; ++c) n_out[c] = _mm256_setzero_ps();
                } else if (n_out) {
                    const float* nb = &l.layer_normals.data()->x;
                    const __m256i n_lo = _mm256_add_epi32(_mm256_slli_epi32(iz, 1), iz),
                                  n_hi = _mm256_add_epi32(_mm256_slli_epi32(iz1, 1), iz1);
                    for (int c = 0; c < 3; ++c) n_out[c] = _mm256_and_ps(keep, lerp(nb + c, n_lo, n_hi));
                }
            };
            V n0[3], n1[3];
            layer8(L0, b0, at0, col0, lit ? n0 : nullptr);
            if (blend) {
                layer8(L1, b1, at1, col1, lit ? n1 : nullptr);
            } else {
                _mm256_store_ps(at1, _mm256_setzero_ps());
                for (float* c : {col1.x, col1.y, col1.z}) _mm256_store_ps(c, _mm256_setzero_ps());
            }
            const V has = _mm256_or_ps(_mm256_cmp_ps(_mm256_load_ps(at0), _mm256_setzero_ps(), _CMP_GT_OQ),
                                       _mm256_cmp_ps(_mm256_load_ps(at1), _mm256_setzero_ps(), _CMP_GT_OQ));
            contrib = fetch & bits_of(has);
            if (lit) {
                float* dst[3] = {nrm.x, nrm.y, nrm.z};
                for (int c = 0; c < 3; ++c) {
                    V nt = n0[c];
                    if (blend)  // glm::mix: a (1 - t) + b t
                        nt = _mm256_add_ps(_mm256_mul_ps(nt, _mm256_sub_ps(set8(1.0f), frac)),
                                           _mm256_mul_ps(n1[c], frac));
                    _mm256_store_ps(dst[c], _mm256_and_ps(has, nt));
                }
            }
        } else if (fetch) {
            for (int k = 0; k < 8; ++k) {
                at0[k] = at1[k] = 0.0f;
                col0.set(k, glm::vec3(0.0f)), col1.set(k, glm::vec3(0.0f)), nrm.set(k, glm::vec3(0.0f));
            }
            for (unsigned rest = fetch; rest; rest &= rest - 1) {
                const int k = __builtin_ctz(rest);
                const glm::vec3 p(ps[0][k], ps[1][k], ps[2][k]);
                const LevelFetch f0 = lane_fetch(L0, b0, k, p),
                                 f1 = blend ? lane_fetch(L1, b1, k, p) : LevelFetch{};
                if (read_sample(L0, L1, blend, f0, f1, fracs[k], lit, k, at0, at1, col0, col1, nrm))
                    contrib |= 1u << k;
            }
        }
        if (contrib) {
            const V a0 = shading::corrected_opacity8(_mm256_load_ps(at0), e0);
            V a = a0;
            V pm[3] = {_mm256_mul_ps(_mm256_load_ps(col0.x), a0), _mm256_mul_ps(_mm256_load_ps(col0.y), a0),
                       _mm256_mul_ps(_mm256_load_ps(col0.z), a0)};
            if (blend) {
                const V a1 = shading::corrected_opacity8(_mm256_load_ps(at1), e1);
                const float* c1[3] = {col1.x, col1.y, col1.z};
                for (int c = 0; c < 3; ++c)
                    pm[c] = _mm256_add_ps(
                        pm[c],
                        _mm256_mul_ps(frac, _mm256_sub_ps(_mm256_mul_ps(_mm256_load_ps(c1[c]), a1), pm[c])));
                a = _mm256_add_ps(a, _mm256_mul_ps(frac, _mm256_sub_ps(a1, a)));
            }
            V out[3] = {pm[0], pm[1], pm[2]};
            if (lit) {
                if (!nrm.any_nonzero() && unoriented_light_) {
                    for (int c = 0; c < 3; ++c) out[c] = _mm256_mul_ps(pm[c], set8(k_unoriented_[c]));
                } else {
                    for (unsigned need = contrib & ~framed; need; need &= need - 1) {
                        const int k = __builtin_ctz(need);
                        const glm::vec3 d = dir.get(k);
                        const ShadingFrame fr = shading_frame(ts, eye + tmids[k] * d);
                        gu = fr.gu, gv = fr.gv;
                        gw.set(k, fr.gw);
                        framed |= 1u << k;
                    }
                    _mm256_store_ps(premul.x, pm[0]), _mm256_store_ps(premul.y, pm[1]),
                        _mm256_store_ps(premul.z, pm[2]);
                    alignas(32) float av[8];
                    _mm256_store_ps(av, a);
                    _mm256_store_ps(tb, t_sample);
                    shade8(s, gu, gv, gw, premul, av, nrm, tb, eye, dir, lit_colour);
                    out[0] = _mm256_load_ps(lit_colour.x), out[1] = _mm256_load_ps(lit_colour.y),
                    out[2] = _mm256_load_ps(lit_colour.z);
                }
            }
            // Front to back (shading::Accum), in the lanes with a sample of some opacity.
            const V add = _mm256_and_ps(mask_of(contrib), _mm256_cmp_ps(a, _mm256_setzero_ps(), _CMP_GT_OQ));
            const V w = _mm256_sub_ps(set8(1.0f), Aacc);
            for (int c = 0; c < 3; ++c)
                C[c] = _mm256_blendv_ps(C[c], _mm256_add_ps(C[c], _mm256_mul_ps(w, out[c])), add);
            Aacc = _mm256_blendv_ps(Aacc, _mm256_add_ps(Aacc, _mm256_mul_ps(w, a)), add);
            done |= live & bits_of(_mm256_cmp_ps(Aacc, termination, _CMP_GT_OQ));
        }
        px = _mm256_add_ps(px, sx), py = _mm256_add_ps(py, sy), pz = _mm256_add_ps(pz, sz);
        t_sample = _mm256_add_ps(t_sample, ds);
    }
    _mm256_store_ps(colour.x, C[0]), _mm256_store_ps(colour.y, C[1]), _mm256_store_ps(colour.z, C[2]);
    _mm256_store_ps(alpha, Aacc);
    for (unsigned rest = active; rest; rest &= rest - 1) {
        const int k = __builtin_ctz(rest);
        sc.colour[i0 + size_t(k)] = colour.get(k);
        sc.alpha[i0 + size_t(k)] = alpha[k];
    }
    return rejected;
#endif
}

#if defined(MESO_SIMD8)
namespace {
// trilinear_alpha8 at 8 points (lanes outside `on_bits` give 0): the cell of each lane in 8 lanes, its
// 8 corners by 32-bit gathers of the padded alpha8 bytes (or byte loads, for a few lanes).
constexpr int kFewGatherLanes = 4;
[[gnu::always_inline]] inline __m256 alpha8_8(const CpuLevel& l, const float* px, const float* py,
                                              const float* pz, unsigned on_bits) {
    const __m256 on = mask_of(on_bits);
    using V = __m256;
    using I = __m256i;
    const V half = _mm256_set1_ps(0.5f);
    auto axis = [&](const float* q, int n, V& t, I& i0, I& i1) {
        const V u = finite_coordinate(_mm256_load_ps(q));
        const V x = _mm256_sub_ps(
            _mm256_mul_ps(_mm256_sub_ps(u, _mm256_floor_ps(u)), _mm256_set1_ps(float(n))), half);
        const V fx = _mm256_floor_ps(x);
        t = _mm256_sub_ps(x, fx);
        I i = _mm256_cvttps_epi32(fx);
        const I vn = _mm256_set1_epi32(n), one = _mm256_set1_epi32(1);
        i = _mm256_add_epi32(i, _mm256_and_si256(_mm256_cmpgt_epi32(_mm256_setzero_si256(), i), vn));
        i = _mm256_sub_epi32(i, _mm256_andnot_si256(_mm256_cmpgt_epi32(vn, i), vn));
        i0 = i;
        const I next = _mm256_add_epi32(i, one);
        i1 = _mm256_andnot_si256(_mm256_cmpeq_epi32(next, vn), next);  // wraps to 0
    };
    V tx, ty;
    I x0, x1, y0, y1;
    axis(px, l.nx, tx, x0, x1);
    axis(py, l.ny, ty, y0, y1);
    const V z = _mm256_min_ps(
        _mm256_max_ps(_mm256_sub_ps(_mm256_mul_ps(_mm256_load_ps(pz), _mm256_set1_ps(float(l.nz))), half),
                      _mm256_setzero_ps()),
        _mm256_set1_ps(float(l.nz - 1)));
    const V fz = _mm256_floor_ps(z), tz = _mm256_sub_ps(z, fz);
    const I z0 = _mm256_cvttps_epi32(fz),
            z1 = _mm256_min_epi32(_mm256_add_epi32(z0, _mm256_set1_epi32(1)), _mm256_set1_epi32(l.nz - 1));
    const I ny = _mm256_set1_epi32(l.ny), nx = _mm256_set1_epi32(l.nx);
    auto row = [&](I zz, I yy) {
        return _mm256_mullo_epi32(_mm256_add_epi32(_mm256_mullo_epi32(zz, ny), yy), nx);
    };
    const I keep = _mm256_castps_si256(on);
    const int* base = reinterpret_cast<const int*>(l.alpha8.data());
    const I byte = _mm256_set1_epi32(0xff);
    // One 32-bit gather reads a row's two corners (x0 and the byte after it); where x wraps (x1 is not
    // x0 + 1) a second, masked gather reads x1.
    const I wraps =
        _mm256_andnot_si256(_mm256_cmpeq_epi32(x1, _mm256_add_epi32(x0, _mm256_set1_epi32(1))), keep);
    const bool any_wrap = !_mm256_testz_si256(wraps, wraps);
    auto lerp = [](V a, V b, V t) { return _mm256_add_ps(a, _mm256_mul_ps(t, _mm256_sub_ps(b, a))); };
    auto pair = [&](I r) {  // lerp in x of the row's two corners
        const I g = _mm256_i32gather_epi32(base, _mm256_and_si256(keep, _mm256_add_epi32(r, x0)), 1);
        I hi = _mm256_and_si256(_mm256_srli_epi32(g, 8), byte);
        if (any_wrap)
            hi = _mm256_blendv_epi8(
                hi,
                _mm256_and_si256(_mm256_mask_i32gather_epi32(
                                     hi, base, _mm256_and_si256(wraps, _mm256_add_epi32(r, x1)), wraps, 1),
                                 byte),
                wraps);
        return lerp(_mm256_cvtepi32_ps(_mm256_and_si256(g, byte)), _mm256_cvtepi32_ps(hi), tx);
    };
    const I r00 = row(z0, y0), r10 = row(z0, y1), r01 = row(z1, y0), r11 = row(z1, y1);
    V c00, c10, c01, c11;
    if (__builtin_popcount(on_bits) <= kFewGatherLanes) {
        // Few lanes: byte loads lane by lane cost less than gathers, which cost the same for one lane
        // as for eight. The same bytes, the same lerps.
        alignas(32) int xs[2][8], rs[4][8], b[2][4][8] = {};
        _mm256_store_si256(reinterpret_cast<__m256i*>(xs[0]), x0);
        _mm256_store_si256(reinterpret_cast<__m256i*>(xs[1]), x1);
        const I rows[4] = {r00, r10, r01, r11};
        for (int j = 0; j < 4; ++j) _mm256_store_si256(reinterpret_cast<__m256i*>(rs[j]), rows[j]);
        const uint8_t* bytes = l.alpha8.data();
        for (unsigned rest = on_bits; rest; rest &= rest - 1) {
            const int k = __builtin_ctz(rest);
            for (int j = 0; j < 4; ++j)
                b[0][j][k] = bytes[rs[j][k] + xs[0][k]], b[1][j][k] = bytes[rs[j][k] + xs[1][k]];
        }
        auto corners = [&](int j) {
            return lerp(_mm256_cvtepi32_ps(_mm256_load_si256(reinterpret_cast<const __m256i*>(b[0][j]))),
                        _mm256_cvtepi32_ps(_mm256_load_si256(reinterpret_cast<const __m256i*>(b[1][j]))), tx);
        };
        c00 = corners(0), c10 = corners(1), c01 = corners(2), c11 = corners(3);
    } else {
        c00 = pair(r00), c10 = pair(r10), c01 = pair(r01), c11 = pair(r11);
    }
    const V a = lerp(lerp(c00, c10, ty), lerp(c01, c11, ty), tz);
    return _mm256_and_ps(on, _mm256_mul_ps(a, _mm256_set1_ps(1.0f / 255.0f)));
}

// dense_cell at 8 points: bit k set where lane k (of `on`) lies in a cell that can sample 0.5 or more.
[[gnu::always_inline]] inline unsigned dense8(const CpuLevel& l, const float* px, const float* py,
                                              const float* pz, unsigned on) {
    using I = __m256i;
    const I x0 = wrapped_corner8(px, l.nx), y0 = wrapped_corner8(py, l.ny);
    const I z0 = _mm256_cvttps_epi32(_mm256_floor_ps(clamped_z8(pz, l.nz)));
    // Every lane's index lies inside the level (finite_coordinate), so none is masked: the gather then
    // waits on no earlier sample's result (the lanes still searching), and successive samples overlap.
    const I i = _mm256_add_epi32(
        _mm256_mullo_epi32(_mm256_add_epi32(_mm256_mullo_epi32(z0, _mm256_set1_epi32(l.ny)), y0),
                           _mm256_set1_epi32(l.nx)),
        x0);
    const I w = _mm256_i32gather_epi32(reinterpret_cast<const int*>(l.dense_cells.data()),
                                       _mm256_srli_epi32(i, 5), 4);
    const I bit = _mm256_and_si256(_mm256_srlv_epi32(w, _mm256_and_si256(i, _mm256_set1_epi32(31))),
                                   _mm256_set1_epi32(1));
    return on & bits_of(_mm256_castsi256_ps(_mm256_cmpeq_epi32(bit, _mm256_set1_epi32(1))));
}
}  // namespace
#endif

unsigned TiledRenderer::opaque_packet(const FrameInput& in, uint32_t t, size_t i0, unsigned lanes,
                                      TileScratch& sc, TileCounters& counters) const {
#if !defined(MESO_SIMD8)
    (void)in, (void)t, (void)i0, (void)sc, (void)counters;
    return lanes;
#else
    const RenderSettings& s = in.settings;
    const TetSetup& ts = tets_[t];
    using V = __m256;
    const Packet pk = start_packet(in, *cache_, ts, sc, i0, lanes);
    const PacketRays& rays = pk.rays;
    // (vanishing, in 8 lanes: those lanes find nothing)
    const unsigned active =
        pk.active & ~bits_of(_mm256_cmp_ps(_mm256_sub_ps(rays.t_out, rays.t_in),
                                           _mm256_mul_ps(set8(kVanishing), rays.t_out), _CMP_LE_OQ));
    const unsigned scalar = pk.rejected;
    if (!active) return scalar;
    const V t_in = rays.t_in, t_out = rays.t_out, adx = rays.ax, ady = rays.ay, adz = rays.az;
    const V t_mid = pk.t_mid;
    const bool blend = pk.pl.blend;
    const float* fracs = pk.pl.frac;
    const CpuLevel &L0 = *pk.L0, &L1 = *pk.L1;
    if (L0.alpha8.empty() || L1.alpha8.empty() || s.min_samples_per_voxel > 0.0f) return scalar | active;
    const int N = s.samples;
    const V ds = _mm256_div_ps(_mm256_sub_ps(t_out, t_in), set8(float(N)));
    const V sx = _mm256_mul_ps(ds, adx), sy = _mm256_mul_ps(ds, ady), sz = _mm256_mul_ps(ds, adz);
    const V t_first = _mm256_fmadd_ps(set8(0.5f), ds, t_in);
    V px = _mm256_fmadd_ps(t_first, adx, set8(ts.eye_tex.x)),
      py = _mm256_fmadd_ps(t_first, ady, set8(ts.eye_tex.y)),
      pz = _mm256_fmadd_ps(t_first, adz, set8(ts.eye_tex.z));
    const V frac = _mm256_load_ps(fracs);
    alignas(32) float ps[3][8];
    // The alpha march_segment searches (alpha8 of both levels mixed), at 8 points (ps unless given).
    auto alpha_at = [&](unsigned on_bits, const float(*q)[8] = nullptr) {
        if (!q) q = ps;
        // (No brick test: the lanes read lie in dense cells or next to a surface, seldom in an empty
        // brick, where alpha8 reads exactly zero anyway.)
        V a = alpha8_8(L0, q[0], q[1], q[2], on_bits);
        if (blend) {  // glm::mix
            const V a1 = alpha8_8(L1, q[0], q[1], q[2], on_bits);
            a = _mm256_add_ps(_mm256_mul_ps(a, _mm256_sub_ps(set8(1.0f), frac)), _mm256_mul_ps(a1, frac));
        }
        return a;
    };
    if (!packet_may_hold(pk, ts, N, true)) {  // as march_segment: no surface to find
        counters.segments += uint64_t(__builtin_popcount(active));
        counters.samples += uint64_t(N) * uint64_t(__builtin_popcount(active));
        return scalar;
    }
    // The search (march_segment's, in 8 lanes): the first sample with alpha >= 0.5, the surface between
    // it and the previous sample (or the entry) found by bisection, then linear interpolation.
    auto at_t = [&](V tt) {  // the positions of depth tt, for alpha_at
        _mm256_store_ps(ps[0], _mm256_fmadd_ps(tt, adx, set8(ts.eye_tex.x)));
        _mm256_store_ps(ps[1], _mm256_fmadd_ps(tt, ady, set8(ts.eye_tex.y)));
        _mm256_store_ps(ps[2], _mm256_fmadd_ps(tt, adz, set8(ts.eye_tex.z)));
    };
    const V half = set8(0.5f);
    // Only lanes in a dense cell of a level they read can reach 0.5 (dense8); the others' alpha is
    // read only once a lane hits, as the alpha of the sample before its hit (prev: those positions).
    auto may_hit = [&](unsigned on_bits) {
        return dense8(L0, ps[0], ps[1], ps[2], on_bits) |
               (blend ? dense8(L1, ps[0], ps[1], ps[2], on_bits) : 0u);
    };
    alignas(32) float prev[3][8];
    V t0 = t_in, a0 = _mm256_setzero_ps(), t1 = t_in, a1 = _mm256_setzero_ps();
    V t_sample = t_first;
    unsigned searching = active, found = 0, from_entry = 0;
    for (int n = 0; n < N && searching; ++n) {
        _mm256_store_ps(ps[0], px), _mm256_store_ps(ps[1], py), _mm256_store_ps(ps[2], pz);
        const unsigned may = may_hit(searching);
        if (may) {
            const V a = alpha_at(may);
            const unsigned hit = may & bits_of(_mm256_cmp_ps(a, half, _CMP_GE_OQ));
            if (hit) {
                const V h = mask_of(hit);
                t1 = _mm256_blendv_ps(t1, t_sample, h), a1 = _mm256_blendv_ps(a1, a, h);
                if (n == 0) {
                    from_entry = hit;  // their a0 is the entry's, fetched below
                } else {
                    t0 = _mm256_blendv_ps(t0, _mm256_sub_ps(t_sample, ds), h);
                    a0 = _mm256_blendv_ps(a0, alpha_at(hit, prev), h);
                }
                found |= hit, searching &= ~hit;
            }
        }
        std::copy(&ps[0][0], &ps[0][0] + 24, &prev[0][0]);
        px = _mm256_add_ps(px, sx), py = _mm256_add_ps(py, sy), pz = _mm256_add_ps(pz, sz);
        t_sample = _mm256_add_ps(t_sample, ds);
    }
    if (searching) {  // the surface may also lie between the last sample and the exit
        at_t(t_out);
        const unsigned may = may_hit(searching);
        const V a = may ? alpha_at(may) : _mm256_setzero_ps();
        const unsigned hit = may & bits_of(_mm256_cmp_ps(a, half, _CMP_GE_OQ));
        if (hit) {
            const V h = mask_of(hit);
            t0 = _mm256_blendv_ps(t0, _mm256_fmadd_ps(set8(float(N) - 0.5f), ds, t_in), h);
            t1 = _mm256_blendv_ps(t1, t_out, h), a1 = _mm256_blendv_ps(a1, a, h);
            a0 = _mm256_blendv_ps(a0, alpha_at(hit, prev), h);  // the last sample's
            found |= hit;
        }
    }
    counters.segments += uint64_t(__builtin_popcount(active));
    counters.samples += uint64_t(N) * uint64_t(__builtin_popcount(active));
    if (!found) return scalar;
    if (from_entry) {
        at_t(t0);
        a0 = _mm256_blendv_ps(a0, alpha_at(from_entry), mask_of(from_entry));
    }
    // Lanes that enter inside matter hit at the entry; the others bisect 4 times.
    const unsigned bisect = found & bits_of(_mm256_cmp_ps(a0, half, _CMP_LT_OQ));
    V t_hit = t0;
    if (bisect) {
        for (int b = 0; b < 4; ++b) {
            const V tm = _mm256_mul_ps(half, _mm256_add_ps(t0, t1));
            at_t(tm);
            const V am = alpha_at(bisect);
            const V up = _mm256_and_ps(mask_of(bisect), _mm256_cmp_ps(am, half, _CMP_GE_OQ)),
                    down = _mm256_andnot_ps(up, mask_of(bisect));
            t1 = _mm256_blendv_ps(t1, tm, up), a1 = _mm256_blendv_ps(a1, am, up);
            t0 = _mm256_blendv_ps(t0, tm, down), a0 = _mm256_blendv_ps(a0, am, down);
        }
        const V lerped =
            _mm256_add_ps(t0, _mm256_div_ps(_mm256_mul_ps(_mm256_sub_ps(t1, t0), _mm256_sub_ps(half, a0)),
                                            _mm256_max_ps(_mm256_sub_ps(a1, a0), set8(1e-12f))));
        t_hit = _mm256_blendv_ps(t0, lerped, mask_of(bisect));
    }
    // Shading at the hits: colour and normal of the cell there (one lane at a time), the lanes' frames,
    // Blinn-Phong in 8 lanes.
    alignas(32) float th[8], tm_[8], one[8];
    _mm256_store_ps(th, t_hit), _mm256_store_ps(tm_, t_mid), _mm256_store_ps(one, set8(1.0f));
    alignas(32) float qx[8], qy[8], qz[8];
    _mm256_store_ps(qx, _mm256_fmadd_ps(t_hit, adx, set8(ts.eye_tex.x)));
    _mm256_store_ps(qy, _mm256_fmadd_ps(t_hit, ady, set8(ts.eye_tex.y)));
    _mm256_store_ps(qz, _mm256_fmadd_ps(t_hit, adz, set8(ts.eye_tex.z)));
    const bool lit = !s.unlit;
    Lanes3 colour{}, nrm{}, gw{}, shaded;
    glm::vec3 gu(0.0f), gv(0.0f);
    const Lanes3& dir = rays.dir;
    for (unsigned rest = found; rest; rest &= rest - 1) {
        const int k = __builtin_ctz(rest);
        glm::vec3 nt;
        colour.set(
            k, surface_texel(L0, L1, blend, fracs[k], glm::vec3(qx[k], qy[k], qz[k]), lit ? &nt : nullptr));
        if (lit) nrm.set(k, nt);
        if (lit) {
            const ShadingFrame fr = shading_frame(ts, in.camera.eye + tm_[k] * dir.get(k));
            gu = fr.gu, gv = fr.gv;
            gw.set(k, fr.gw);
        }
    }
    if (lit) shade8(s, gu, gv, gw, colour, one, nrm, th, in.camera.eye, dir, shaded);
    for (unsigned rest = found; rest; rest &= rest - 1) {
        const int k = __builtin_ctz(rest);
        const size_t i = i0 + size_t(k);
        sc.t_limit[i] = th[k];
        sc.base_hit[i] = 0;
        sc.colour[i] = lit ? shaded.get(k) : colour.get(k);
        sc.alpha[i] = 1.0f;
    }
    return scalar;
#endif
}

TetSetup tet_setup(const Shell& shell, const Camera& cam, uint32_t t, glm::vec3 res) {
    TetSetup ts;
    const glm::vec3 eye = cam.eye;
    glm::vec3 p[4];
    for (int c = 0; c < 4; ++c) p[c] = shell.vertex(uint32_t(t), c);
    for (int f = 0; f < 4; ++f) {
        ts.n[size_t(f)] = shell.planes[t][f].n;
        ts.num[size_t(f)] = shell.planes[t][f].d - glm::dot(shell.planes[t][f].n, eye);
    }
    const TexMap& m = shell.maps[t];
    ts.A = m.A;
    ts.eye_tex = m.A * eye + m.b;
    // Footprint across the surface only (u and v): along w the N samples of the ray already
    // integrate, and counting w would blur u and v wherever the shell is seen obliquely.
    const glm::vec3 fr = res * (m.A * cam.r), fu = res * (m.A * cam.u);
    ts.lod_scale = std::max(std::hypot(fr.x, fr.y), std::hypot(fu.x, fu.y));
    ts.x0 = p[0];
    const glm::mat3 E(p[1] - p[0], p[2] - p[0], p[3] - p[0]);
    ts.B = std::abs(glm::determinant(E)) > 0.0f ? glm::inverse(E) : glm::mat3(0.0f);
    for (int c = 0; c < 4; ++c) ts.vn[size_t(c)] = shell.normals[shell.tets[t][c]];
    ts.grad_w = glm::length(glm::vec3(m.A[0].z, m.A[1].z, m.A[2].z));
    float zmin, zmax;
    ts.hull = screen_hull(cam, p, 4, zmin, zmax);
    // The margin: the corners' depths and the pixel's limit depth are each a few roundings off, and
    // tet_segment's entry more (a quotient of plane terms); 1e-4 relative is far above all of them.
    ts.z_near = ts.hull.projected ? zmin * (1.0f - 1e-4f) - 1e-6f * zmax : -INFINITY;
    return ts;
}

ScreenHull screen_hull(const Camera& cam, const glm::vec3* p, int n, float& zmin, float& zmax) {
    ScreenHull h;
    zmin = INFINITY, zmax = -INFINITY;
    for (int c = 0; c < 4; ++c) {  // as pixel_rect projects them
        const glm::vec3 q = p[std::min(c, n - 1)] - cam.eye;
        const float z = glm::dot(q, cam.f);
        zmin = std::min(zmin, z), zmax = std::max(zmax, z);
        h.sx[size_t(c)] =
            (glm::dot(q, cam.r) / (z * cam.aspect * cam.k) + 1.0f) * 0.5f * float(cam.width) - 0.5f;
        h.sy[size_t(c)] = (1.0f - glm::dot(q, cam.u) / (z * cam.k)) * 0.5f * float(cam.height) - 0.5f;
    }
    h.projected = zmax > 0.0f && zmin > 1e-4f * zmax;
    return h;
}

RenderStats TiledRenderer::render(const FrameInput& in, Framebuffer& out) {
    const Shell& shell = in.shell;
    const Camera& cam = in.camera;
    const RenderSettings& s = in.settings;
    const size_t T = shell.tet_count();
    if (in.volume.levels.empty()) throw Error("texture", "has no levels");
    if (!(s.unit_length > 0.0f) || !std::isfinite(s.unit_length))
        throw Error("unit_length", "must be positive");
    if (s.samples < 1 || s.samples > 4096) throw Error("samples", "must be in [1, 4096]");
    double first_use_ms = 0.0;
    // The caches of this volume's texels, built when a renderer first draws it (texels.h).
    if (!cache_ || cache_->revision != in.volume.revision || in.volume.revision == 0 ||
        &cache_->levels.front().texels != &in.volume.levels.front()) {
        const auto t0 = std::chrono::steady_clock::now();
        cache_ = volume_cache(in.volume);
        first_use_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    }
    const auto start = std::chrono::steady_clock::now();
    out.resize(cam.width, cam.height);

    const VolumeLevel& l0 = in.volume.base();
    const glm::vec3 res(float(l0.nx), float(l0.ny), float(l0.nz));
    const glm::vec3 eye = cam.eye;
    tets_.resize(T);
    k_unoriented_ = s.ambient, unoriented_light_ = true;
    for (const Light& l : s.lights) {
        unoriented_light_ = unoriented_light_ && l.type == Light::Type::Directional;
        k_unoriented_ += l.colour;
    }
    bin_items(tet_bins_, cam, T, tet_sequence(in), [&](size_t t, PixelRect& rect) {
        tets_[t] = tet_setup(shell, cam, uint32_t(t), res);
        glm::vec3 p[4];
        for (int c = 0; c < 4; ++c) p[c] = shell.vertex(uint32_t(t), c);
        return pixel_rect(cam, p, 4, rect);
    });
    const size_t B = s.draw_base ? shell.base_triangles.size() : 0;
    base_.resize(B);
    bin_items(base_bins_, cam, B, nullptr, [&](size_t b, PixelRect& rect) {
        const auto& tri = shell.base_triangles[b];
        glm::vec3 p[3] = {shell.vertices[tri[0]], shell.vertices[tri[1]], shell.vertices[tri[2]]};
        float zmin, zmax;
        base_[b] = {eye - p[0],
                    p[1] - p[0],
                    p[2] - p[0],
                    shell.normals[tri[0]],
                    shell.normals[tri[1]],
                    shell.normals[tri[2]],
                    screen_hull(cam, p, 3, zmin, zmax)};
        return pixel_rect(cam, p, 3, rect);
    });

    std::atomic<uint64_t> segments{0}, samples{0}, covered{0}, tests{0};
    const glm::vec3 bg = glm::vec3(s.background) * s.background.w;
    parallel_for(size_t(tet_bins_.tile_count()), [&](size_t tile) {
        TileScratch& sc = scratch_.local();
        TileCounters counters;
        const PixelRect tr = tet_bins_.tile_rect(int(tile), cam.width, cam.height);
        const int tw = tr.x1 - tr.x0 + 1;
        auto local = [&](int x, int y) { return size_t(y - tr.y0) * size_t(tw) + size_t(x - tr.x0); };
        for (int y = tr.y0; y <= tr.y1; ++y)
            for (int x = tr.x0; x <= tr.x1; ++x) {
                const size_t i = local(x, y);
                const glm::vec3 d = cam.ray_dir(x, y);
                sc.dir_x[i] = d.x, sc.dir_y[i] = d.y, sc.dir_z[i] = d.z;
                sc.depth_per_t[i] = glm::dot(d, cam.f);
                sc.colour[i] = glm::vec3(0.0f);
                sc.alpha[i] = 0.0f;
                sc.t_limit[i] = INFINITY;
                sc.base_hit[i] = 0;
            }

        // The base surface first: its depth clips the shell's segments (visual masking).
        auto base_pixel = [&](uint32_t b, size_t i) {
            const BaseSetup& bs = base_[b];
            const glm::vec3 d = sc.dir(i);
            const glm::vec3 p = glm::cross(d, bs.e2);
            const float det = glm::dot(bs.e1, p);
            if (det == 0.0f) return;
            const float inv = 1.0f / det;
            const float u = glm::dot(bs.v0_to_eye, p) * inv;
            if (u < 0.0f || u > 1.0f) return;
            const glm::vec3 q = glm::cross(bs.v0_to_eye, bs.e1);
            const float v = glm::dot(d, q) * inv;
            if (v < 0.0f || u + v > 1.0f) return;
            const float t = glm::dot(bs.e2, q) * inv;
            if (!(t > 0.0f) || t >= sc.t_limit[i]) return;
            sc.t_limit[i] = t;
            sc.base_hit[i] = 1;
            glm::vec3 n = (1.0f - u - v) * bs.n0 + u * bs.n1 + v * bs.n2;
            if (glm::dot(n, d) > 0.0f) n = -n;  // two-sided
            float l2 = glm::dot(n, n);
            sc.base_normal[i] = l2 > 0.0f ? n / std::sqrt(l2) : -d;
        };
        // Each row of a triangle's rectangle narrowed to its projected span, as the tets' rows.
        for (uint32_t k = base_bins_.offsets[tile]; k < base_bins_.offsets[tile + 1]; ++k) {
            const uint32_t b = base_bins_.items[k];
            const PixelRect& r = base_bins_.rects[b];
            for (int y = std::max(r.y0, tr.y0); y <= std::min(r.y1, tr.y1); ++y) {
                int x0 = std::max(r.x0, tr.x0), x1 = std::min(r.x1, tr.x1);
                if (!row_span(base_[b].hull, y, x0, x1)) continue;
                for (int x = x0; x <= x1; ++x) base_pixel(b, local(x, y));
            }
        }

        sc.far_depth = 0.0f;
        for (size_t i = 0, n = size_t(tw) * size_t(tr.y1 - tr.y0 + 1); i < n; ++i)
            sc.far_depth = std::max(sc.far_depth, sc.base_hit[i] ? sc.limit_depth(i) : INFINITY);
        march_tile(in, tile, tr, sc, counters);

        for (int y = tr.y0; y <= tr.y1; ++y)
            for (int x = tr.x0; x <= tr.x1; ++x) {
                const size_t i = local(x, y);
                shading::Accum acc{sc.colour[i], sc.alpha[i]};
                if (acc.alpha > 0.0f) ++counters.covered;
                if (sc.base_hit[i]) {
                    const glm::vec3 d = sc.dir(i);
                    glm::vec3 c = s.base_colour;
                    if (!s.unlit) {
                        glm::vec3 spec(0.0f);
                        c = c * shading::lighting(s, eye + sc.t_limit[i] * d, sc.base_normal[i], -d, spec) +
                            spec;
                    }
                    acc.add(c, 1.0f);
                }
                acc.add(bg, s.background.w);
                out.at(x, y) = glm::vec4(acc.colour, acc.alpha);
            }
        segments += counters.segments;
        samples += counters.samples;
        covered += counters.covered;
        tests += counters.tests;
    });
    RenderStats st;
    st.segments = segments;
    st.samples = samples;
    st.covered_pixels = covered;
    st.pixel_tests = tests;
    st.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    st.ms_first_use = first_use_ms;
    return st;
}

}  // namespace meso::cpu
