#include "render/cpu/tiled.h"

#include <atomic>
#include <chrono>

#include <glm/matrix.hpp>

#include "core/parallel.h"
#include "meso/error.h"

namespace meso::cpu {

namespace {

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

// Where one level's sample reads: a layered brick's layer table along w (texture fetches of fog and
// other layered media stay in the L1 cache), else the trilinear cell. The same values either way.
struct LevelFetch {
    bool layered = false;
    LayerCell lc{};
    TrilinearCell cell{};
    LevelFetch() = default;
    LevelFetch(const VolumeLevel& l, uint8_t brick, glm::vec3 p) : layered(brick == kBrickLayered) {
        if (layered)
            lc = layer_cell(l, p.z);
        else
            cell = trilinear_cell(l, p);
    }
    glm::vec4 rgba(const VolumeLevel& l) const {
        return layered ? layer_rgba(l, lc) : trilinear(l.rgba, cell);
    }
    glm::vec3 normal(const VolumeLevel& l) const {
        return layered ? layer_normal(l, lc) : trilinear_normals(l, cell);
    }
};

// Three components of 8 samples, one array each (so that 8-lane code loads them whole).
struct Lanes3 {
    alignas(32) float x[8], y[8], z[8];
    void set(int j, glm::vec3 v) { x[j] = v.x, y[j] = v.y, z[j] = v.z; }
    glm::vec3 get(int j) const { return {x[j], y[j], z[j]}; }
};

#if defined(MESO_SIMD8)
// shade for 8 samples of a batch (texture normals nt, depths t along the ray), lane by lane the same
// operations as shade and shading::lighting.
void shade8(const RenderSettings& s, const ShadingFrame& frame, const Lanes3& premul, const float* a,
            const Lanes3& nt, const float* t, glm::vec3 eye, glm::vec3 dir, Lanes3& out) {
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
    const V3 tn = load(nt), gu = set(frame.gu), gv = set(frame.gv), gw = set(frame.gw);
    V3 n{_mm256_fmadd_ps(tn.z, gw.x, _mm256_fmadd_ps(tn.y, gv.x, _mm256_mul_ps(tn.x, gu.x))),
         _mm256_fmadd_ps(tn.z, gw.y, _mm256_fmadd_ps(tn.y, gv.y, _mm256_mul_ps(tn.x, gu.y))),
         _mm256_fmadd_ps(tn.z, gw.z, _mm256_fmadd_ps(tn.y, gv.z, _mm256_mul_ps(tn.x, gu.z)))};
    const __m256 l2 = dot(n, n);
    const __m256 has = _mm256_cmp_ps(l2, _mm256_set1_ps(1e-20f), _CMP_GT_OQ);
    const __m256 inv_len = _mm256_div_ps(one, _mm256_sqrt_ps(_mm256_blendv_ps(one, l2, has)));
    n = {_mm256_and_ps(has, _mm256_mul_ps(n.x, inv_len)), _mm256_and_ps(has, _mm256_mul_ps(n.y, inv_len)),
         _mm256_and_ps(has, _mm256_mul_ps(n.z, inv_len))};
    const __m256 oriented = _mm256_cmp_ps(dot(n, n), zero, _CMP_GT_OQ);
    const V3 view = set(-dir);
    V3 diffuse = set(s.ambient), spec{zero, zero, zero};
    const __m256 all = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
    for (const Light& l : s.lights) {
        V3 to_light = set(l.vector), radiance = set(l.colour);
        __m256 valid = all;
        if (l.type == Light::Type::Point) {
            const __m256 tt = _mm256_loadu_ps(t);
            const V3 pos{_mm256_fmadd_ps(tt, _mm256_set1_ps(dir.x), _mm256_set1_ps(eye.x)),
                         _mm256_fmadd_ps(tt, _mm256_set1_ps(dir.y), _mm256_set1_ps(eye.y)),
                         _mm256_fmadd_ps(tt, _mm256_set1_ps(dir.z), _mm256_set1_ps(eye.z))};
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
    const TetSetup& ts = tets_[t];
    const glm::vec3 d = sc.dir[i], eye = in.camera.eye;
    ++counters.segments;
    const glm::vec3 ad = ts.A * d;
    const float lod = segment_lod(in, ts, 0.5f * (t_in + t_out));
    const int k0 = int(lod), last = in.volume.level_count() - 1;
    const float frac = lod - float(k0);
    const bool blend = frac > 1.0f / 256.0f && k0 < last;
    const VolumeLevel& L0 = in.volume.levels[size_t(k0)];
    const VolumeLevel& L1 = in.volume.levels[size_t(blend ? k0 + 1 : k0)];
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
        // steps: when no brick in that box holds anything, every sample is exactly zero.
        const glm::vec3 q0 = ts.eye_tex + t_in * ad, q1 = ts.eye_tex + t_out * ad;
        const glm::vec3 reach = glm::max(glm::abs(q0), glm::abs(q1)) + glm::abs(step) + 1.0f;
        const glm::vec3 pad = reach * (float(N + 8) * 2.4e-7f);
        const glm::vec3 lo = glm::min(q0, q1) - pad, hi = glm::max(q0, q1) + pad;
        if (!box_maybe_occupied(L0, lo, hi) && !(blend && box_maybe_occupied(L1, lo, hi))) {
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
    auto fetch = [&](float t, glm::vec3* normal) {
        const glm::vec3 q = ts.eye_tex + t * ad;
        if (empty_at(q)) {
            if (normal) *normal = glm::vec3(0.0f);
            return glm::vec4(0.0f);
        }
        TrilinearCell h0, h1{};
        cells_at(q, h0, h1);
        glm::vec4 r = trilinear(L0.rgba, h0);
        if (normal) *normal = trilinear_normals(L0, h0);
        if (blend) {
            r = glm::mix(r, trilinear(L1.rgba, h1), frac);
            if (normal) *normal = glm::mix(*normal, trilinear_normals(L1, h1), frac);
        }
        return r;
    };
    // Opaque mode searches alpha8 (the surface's colour and normal come from the full texels).
    const bool alpha8 = !L0.alpha8.empty() && !L1.alpha8.empty();
    auto alpha_at = [&](const TrilinearCell& h0, const TrilinearCell& h1) {
        if (!alpha8) {
            float a = trilinear(L0.rgba, h0).w;
            return blend ? glm::mix(a, trilinear(L1.rgba, h1).w, frac) : a;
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
        const glm::vec4 ch = fetch(t_hit, lit ? &nh : nullptr);
        sc.t_limit[i] = t_hit;
        sc.base_hit[i] = 0;
        if (lit) need_frame();
        sc.colour[i] = shade(s, frame, glm::vec3(ch), 1.0f, nh, eye + t_hit * d, d);
        sc.alpha[i] = 1.0f;
    };
    if (!s.opaque && !glow) {
        // Semi-transparent: fetch a batch of samples, correct their opacities together (the latency of
        // one sample's log2 and exp2 otherwise dominates), then composite them in order. A batch may
        // fetch up to 7 samples past an early termination.
        constexpr int kBatch = 8;
        // shade8's light for samples without orientation when every light is directional: the ambient
        // plus each light whole, summed in shade8's order.
        glm::vec3 k_unoriented = s.ambient;
        bool unoriented_light = true;
        for (const Light& l : s.lights) {
            unoriented_light = unoriented_light && l.type == Light::Type::Directional;
            k_unoriented += l.colour;
        }
        alignas(32) float at0[kBatch], at1[kBatch], a0[kBatch], a1[kBatch], a[kBatch], tb[kBatch];
        Lanes3 col0, col1, nrm, premul, lit_colour;
        for (int n0 = 0; n0 < N; n0 += kBatch) {
            const int m = std::min(kBatch, N - n0);
            bool any = false, oriented = false;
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
                const glm::vec4 c = f0.rgba(L0);
                const glm::vec4 c1 = blend ? f1.rgba(L1) : glm::vec4(0.0f);
                if (c.w <= 0.0f && c1.w <= 0.0f) continue;  // empty space: nothing to shade
                at0[j] = c.w, at1[j] = c1.w;
                col0.set(j, glm::vec3(c)), col1.set(j, glm::vec3(c1));
                if (lit) {
                    glm::vec3 nt = f0.normal(L0);
                    if (blend) nt = glm::mix(nt, f1.normal(L1), frac);
                    nrm.set(j, nt);
                    oriented = oriented || nt != glm::vec3(0.0f);
                }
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
            if (lit && !oriented && unoriented_light) {
                // No sample has an orientation and every light is directional: shade8's light is
                // the same factor for all (ambient plus each light whole, no specular).
                for (int j = 0; j < kBatch; ++j) {
                    lit_colour.x[j] = premul.x[j] * k_unoriented.x,
                    lit_colour.y[j] = premul.y[j] * k_unoriented.y;
                    lit_colour.z[j] = premul.z[j] * k_unoriented.z;
                }
            } else if (lit) {
                need_frame();
                shade8(s, frame, premul, a, nrm, tb, eye, d, lit_colour);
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
        glm::vec4 c = trilinear(L0.rgba, cell0), c1(0.0f);
        if (blend) c1 = trilinear(L1.rgba, cell1);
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

RenderStats TiledRenderer::render(const FrameInput& in, Framebuffer& out) {
    auto start = std::chrono::steady_clock::now();
    const Shell& shell = in.shell;
    const Camera& cam = in.camera;
    const RenderSettings& s = in.settings;
    const size_t T = shell.tet_count();
    if (in.volume.levels.empty()) throw Error("texture", "has no levels");
    if (!(s.unit_length > 0.0f) || !std::isfinite(s.unit_length))
        throw Error("unit length", "must be positive");
    if (s.samples < 1 || s.samples > 4096) throw Error("--samples", "must be in [1, 4096]");
    out.resize(cam.width, cam.height);

    const VolumeLevel& l0 = in.volume.base();
    const glm::vec3 res(float(l0.nx), float(l0.ny), float(l0.nz));
    const glm::vec3 eye = cam.eye;
    tets_.resize(T);
    bin_items(tet_bins_, cam, T, tet_sequence(in), [&](size_t t, PixelRect& rect) {
        TetSetup& ts = tets_[t];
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
        return pixel_rect(cam, p, 4, rect);
    });
    const size_t B = s.draw_base ? shell.base_triangles.size() : 0;
    base_.resize(B);
    bin_items(base_bins_, cam, B, nullptr, [&](size_t b, PixelRect& rect) {
        const auto& tri = shell.base_triangles[b];
        glm::vec3 p[3] = {shell.vertices[tri[0]], shell.vertices[tri[1]], shell.vertices[tri[2]]};
        base_[b] = {
            eye - p[0],           p[1] - p[0], p[2] - p[0], shell.normals[tri[0]], shell.normals[tri[1]],
            shell.normals[tri[2]]};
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
                sc.dir[i] = cam.ray_dir(x, y);
                sc.colour[i] = glm::vec3(0.0f);
                sc.alpha[i] = 0.0f;
                sc.t_limit[i] = INFINITY;
                sc.base_hit[i] = 0;
            }

        // The base surface first: its depth clips the shell's segments (visual masking).
        for_each_binned_pixel(base_bins_, tile, tr, [&](uint32_t b, int, int, size_t i) {
            const BaseSetup& bs = base_[b];
            const glm::vec3 d = sc.dir[i];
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
        });

        march_tile(in, tile, tr, sc, counters);

        for (int y = tr.y0; y <= tr.y1; ++y)
            for (int x = tr.x0; x <= tr.x1; ++x) {
                const size_t i = local(x, y);
                shading::Accum acc{sc.colour[i], sc.alpha[i]};
                if (acc.alpha > 0.0f) ++counters.covered;
                if (sc.base_hit[i]) {
                    const glm::vec3 d = sc.dir[i];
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
    return st;
}

}  // namespace meso::cpu
