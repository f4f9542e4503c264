// One pixel's segment through one tet (DESIGN sections 6-8): N samples with opacity correction,
// shading and front-to-back compositing (semi-transparent, in batches of 8; glowing, one by one), or
// opaque mode's search for the first alpha of 1/2, its bisection and shading.
#include "render/cpu/packet.h"

namespace meso::cpu {

namespace {

// A segment set up for its march: its levels and their blend, its samples and step in texture space,
// and the reads each mode makes of the two levels.
struct Segment {
    const FrameInput& in;
    const shading::ShadeParams& sp;
    const shading::LightShadows& shadows;
    const TetSetup& ts;
    glm::vec3 d, origin, ad;  // the ray's direction, origin, and the direction in texture space (A d)
    glm::vec3 origin_tex;     // the origin in texture space
    float t_in, t_out;
    float frac = 0.0f;  // weight of L1 where the segment blends two levels
    bool blend = false;
    const CpuLevel* L0 = nullptr;
    const CpuLevel* L1 = nullptr;
    int N = 0;
    float ds = 0.0f;                // the step along the ray
    glm::vec3 step{0.0f}, p{0.0f};  // the step in texture space, the first sample
    float e0 = 0.0f, e1 = 0.0f;     // ds over each level's unit length: opacity correction's exponents
    bool lit = false;
    // The segment's shading frame, made when a sample first needs it (opaque mode: at its hit; fog and
    // other media without orientation: never).
    ShadingFrame frame{};
    bool have_frame = false;

    const ShadingFrame& need_frame() {
        if (!have_frame) frame = shading_frame(ts, origin + (0.5f * (t_in + t_out)) * d), have_frame = true;
        return frame;
    }
    // Both levels' bricks are empty at q: the sample there is exactly zero (no cell needed).
    bool empty_at(glm::vec3 q) const {
        return !maybe_occupied_at(*L0, q) && !(blend && maybe_occupied_at(*L1, q));
    }
    void cells_at(glm::vec3 q, TrilinearCell& h0, TrilinearCell& h1) const {
        h0 = trilinear_cell(*L0, q);
        if (blend) h1 = trilinear_cell(*L1, q);
    }
    // What opaque mode searches: alpha8 of both levels, mixed.
    float alpha_at(const TrilinearCell& h0, const TrilinearCell& h1) const {
        float a = trilinear_alpha8(*L0, h0);
        return blend ? glm::mix(a, trilinear_alpha8(*L1, h1), frac) : a;
    }
    float fetch_alpha(float t) const {
        const glm::vec3 q = origin_tex + t * ad;
        if (empty_at(q)) return 0.0f;
        TrilinearCell h0, h1{};
        cells_at(q, h0, h1);
        return alpha_at(h0, h1);
    }
};

// The levels, sample count and step of pixel i's segment [t_in, t_out] through the tet; false when
// the box the segment may sample holds nothing (every sample exactly zero; in opaque mode no surface).
// `rules`: the settings' floor, ceiling and fewer samples at the pixel's transmittance T (not the exact
// reference's own counts).
bool start_segment(Segment& sg, const VolumeCache& cache, int N, bool rules, float T) {
    const RenderSettings& s = sg.in.settings;
    const float lod = segment_lod(sg.in, sg.ts, 0.5f * (sg.t_in + sg.t_out));
    const int k0 = int(lod), last = sg.in.volume.level_count() - 1;
    sg.frac = shading::level_weight(lod - float(k0));
    sg.blend = sg.frac > 0.0f && k0 < last;
    sg.L0 = &cache.levels[size_t(k0)];
    sg.L1 = &cache.levels[size_t(sg.blend ? k0 + 1 : k0)];
    const CpuLevel &L0 = *sg.L0, &L1 = *sg.L1;
    const bool ceiling = rules && s.max_samples_per_voxel > 0.0f && !s.opaque;  // (opaque mode keeps N)
    const bool raised = rules && s.min_samples_per_voxel > 0.0f;                // (a floor)
    if (raised || ceiling) {  // voxels of the finer level crossed, times the density
        const float voxels =
            (sg.t_out - sg.t_in) * glm::length(glm::vec3(float(L0.nx), float(L0.ny), float(L0.nz)) * sg.ad);
        if (raised) N = std::max(N, int(std::min(std::ceil(s.min_samples_per_voxel * voxels), 4096.0f)));
        if (ceiling) N = std::min(N, std::max(int(std::ceil(s.max_samples_per_voxel * voxels)), 1));
    }
    if (rules && !s.opaque && T < s.fewer_samples_below)  // (march_packet's operations, lane by lane)
        N = std::min(N, std::max(int(std::ceil(float(N) * T * (1.0f / s.fewer_samples_below))), 1));
    sg.N = N;
    sg.ds = (sg.t_out - sg.t_in) / float(N);
    sg.step = sg.ds * sg.ad;
    sg.p = sg.origin_tex + (sg.t_in + 0.5f * sg.ds) * sg.ad;
    // Every point the segment may sample lies between its ends, give or take the rounding of N steps:
    // when no brick in that box holds anything, every sample is exactly zero; in opaque mode's search of
    // alpha8, when none holds a dense cell, no sample is a surface.
    const glm::vec3 q0 = sg.origin_tex + sg.t_in * sg.ad, q1 = sg.origin_tex + sg.t_out * sg.ad;
    const glm::vec3 reach = glm::max(glm::abs(q0), glm::abs(q1)) + glm::abs(sg.step) + 1.0f;
    const glm::vec3 pad = reach * (float(N + 8) * 2.4e-7f);
    const glm::vec3 lo = glm::min(q0, q1) - pad, hi = glm::max(q0, q1) + pad;
    if (s.opaque ? !levels_maybe_dense(L0, L1, sg.blend, lo, hi)
                 : !levels_maybe_occupied(L0, L1, sg.blend, lo, hi))
        return false;
    sg.e0 = sg.ds / (s.unit_length * L0.layer_length), sg.e1 = sg.ds / (s.unit_length * L1.layer_length);
    sg.lit = !s.unlit;
    return true;
}

// Opaque mode (DESIGN section 6: the first a_t >= 0.5 is the surface): the surface lies between a sample
// below 0.5 (or the segment's entry) and the next one at or above it. It is found by bisection, then
// linear interpolation, and shaded there, so that an opaque texture's surface and silhouette do not step
// with the sample spacing. A segment that enters inside matter hits at its entry; the z-buffer keeps the
// nearest hit over all tets.
void surface_hit(Segment& sg, float t0, float a0, float t1, float a1, size_t i, TileScratch& sc) {
    float t_hit = t0;
    if (a0 < 0.5f) {
        for (int b = 0; b < 4; ++b) {
            const float tm = 0.5f * (t0 + t1), am = sg.fetch_alpha(tm);
            if (am >= 0.5f)
                t1 = tm, a1 = am;
            else
                t0 = tm, a0 = am;
        }
        t_hit = t0 + (t1 - t0) * (0.5f - a0) / std::max(a1 - a0, 1e-12f);
    }
    if (sc.light_pass) {  // the depth alone
        sc.t_limit[i] = t_hit, sc.base_hit[i] = 0, sc.alpha[i] = 1.0f;
        return;
    }
    glm::vec3 nh(0.0f);
    const glm::vec3 ch = surface_texel(*sg.L0, *sg.L1, sg.blend, sg.frac, sg.origin_tex + t_hit * sg.ad,
                                       sg.lit ? &nh : nullptr);
    sc.t_limit[i] = t_hit;
    sc.base_hit[i] = 0;
    if (sg.lit) sg.need_frame();
    sc.colour[i] = shade(sg.sp, sg.frame, ch, 1.0f, nh, sg.origin + t_hit * sg.d, sg.d, sg.shadows, true);
    sc.alpha[i] = 1.0f;
}

void find_surface(Segment& sg, size_t i, TileScratch& sc, TileCounters& counters) {
    // Alpha of the previous sample of this segment (-1: none). Only within the segment: opaque mode's tet
    // order is only roughly front to back, so the pixel's previous segment may lie anywhere.
    float prev_alpha = -1.0f;
    float t_sample = sg.t_in + 0.5f * sg.ds;
    for (int n = 0; n < sg.N; ++n, sg.p += sg.step, t_sample += sg.ds) {
        ++counters.samples;
        if (sg.empty_at(sg.p)) {
            prev_alpha = 0.0f;
            continue;
        }
        TrilinearCell cell0, cell1{};
        sg.cells_at(sg.p, cell0, cell1);
        const float a = sg.alpha_at(cell0, cell1);
        if (a >= 0.5f) {
            const float t0 = prev_alpha >= 0.0f ? t_sample - sg.ds : sg.t_in;
            surface_hit(sg, t0, prev_alpha >= 0.0f ? prev_alpha : sg.fetch_alpha(t0), t_sample, a, i, sc);
            return;
        }
        prev_alpha = a;
    }
    // The surface may also lie between the last sample and the segment's exit.
    const float a_exit = sg.fetch_alpha(sg.t_out);
    if (a_exit >= 0.5f)
        surface_hit(sg, sg.t_in + (float(sg.N) - 0.5f) * sg.ds, std::max(prev_alpha, 0.0f), sg.t_out, a_exit,
                    i, sc);
}

// Semi-transparent with glow: one sample at a time, emission (1 - A) e ds / L_k added without opacity.
void composite_glowing(Segment& sg, size_t i, TileScratch& sc, TileCounters& counters) {
    const RenderSettings& s = sg.in.settings;
    const CpuLevel &L0 = *sg.L0, &L1 = *sg.L1;
    shading::Accum acc{sc.colour[i], sc.alpha[i]};
    float t_sample = sg.t_in + 0.5f * sg.ds;
    for (int n = 0; n < sg.N; ++n, sg.p += sg.step, t_sample += sg.ds) {
        ++counters.samples;
        if (sg.empty_at(sg.p)) continue;
        TrilinearCell cell0, cell1{};
        sg.cells_at(sg.p, cell0, cell1);
        glm::vec3 nt(0.0f), nt1(0.0f);
        glm::vec4 c = texel8_rgba(trilinear_bytes8(L0, cell0), nt), c1(0.0f);
        if (sg.blend) c1 = texel8_rgba(trilinear_bytes8(L1, cell1), nt1);
        const float frac = sg.blend ? sg.frac : 0.0f;
        const glm::vec3 e =
            shading::blend_emission(trilinear_emission(L0, cell0), sg.e0,
                                    sg.blend ? trilinear_emission(L1, cell1) : glm::vec3(0.0f), sg.e1, frac);
        const glm::vec4 emitted = shading::add_emission(glm::vec4(acc.colour, acc.alpha), e);
        acc.colour = glm::vec3(emitted);
        if (c.w <= 0.0f && c1.w <= 0.0f) continue;  // empty space: nothing to shade
        if (sg.blend) nt = glm::mix(nt, nt1, sg.frac);
        const glm::vec4 pa = shading::blend_levels(c, sg.e0, c1, sg.e1, frac);  // the two-level mip rule
        const glm::vec3 premul(pa);
        const float a = pa.w;
        if (a <= 0.0f) continue;
        if (sg.lit) sg.need_frame();
        acc.add(shade(sg.sp, sg.frame, premul, a, nt, sg.origin + t_sample * sg.d, sg.d, sg.shadows, false),
                a);
        if (sc.capture)  // a shadow map's light pass
            sc.capture[i].add(t_sample, sg.ds, OpticalDepth::depth_of(a));
        if (acc.alpha > s.termination) break;
    }
    sc.colour[i] = acc.colour, sc.alpha[i] = acc.alpha;
}

// A batch of up to 8 samples of a semi-transparent segment: texel reads, then the corrected opacities
// and premultiplied colours of both levels blended (each level corrected with its own unit length
// before the blend: what keeps a uniform medium's transmittance exact at any level).
struct Batch : PacketTexels {  // the texels of the batch's samples, then:
    static constexpr int kSize = 8;
    alignas(32) float a[kSize], tb[kSize];
    Lanes3 premul;
    int m = 0;             // samples in the batch
    unsigned layered = 0;  // with runs of fog: the samples in layered bricks, left unread

    // Reads samples n0 .. n0 + m - 1 (advancing sg.p and t_sample); false when all are empty (or, with
    // `runs`, in layered bricks: those are marked in `layered` and not read).
    bool read(Segment& sg, int n0, float& t_sample, TileCounters& counters, bool runs) {
        m = std::min(kSize, sg.N - n0);
        layered = 0;
#if defined(MESO_SIMD8)
        // The batch's samples as the packets read 8 pixels' (fetch8), the 8 lanes along the ray.
        if (level_fits_lanes(*sg.L0) && level_fits_lanes(*sg.L1)) {
            alignas(32) float ps[3][8] = {};
            for (int j = 0; j < kSize; ++j) tb[j] = t_sample;
            for (int j = 0; j < m; ++j, sg.p += sg.step, t_sample += sg.ds) {
                ps[0][j] = sg.p.x, ps[1][j] = sg.p.y, ps[2][j] = sg.p.z;
                tb[j] = t_sample;
            }
            counters.samples += uint64_t(m);
            Cells8 c0, c1;
            Bricks8 b0, b1;
            const unsigned lanes = (1u << m) - 1u;
            unsigned fetch = lanes & level_cells8(*sg.L0, *sg.L1, sg.blend, ps, c0, c1, b0, b1);
            if (runs) layered = fetch & b0.layered, fetch &= ~layered;
            if (!fetch) return false;  // (the texels are not read then)
            return fetch8(*sg.L0, *sg.L1, sg.blend, set8(sg.blend ? sg.frac : 0.0f), sg.lit, c0, c1, b0, b1,
                          fetch, *this) != 0;
        }
#endif
        bool any = false;
        for (int j = 0; j < kSize; ++j) {
            at0[j] = at1[j] = 0.0f, tb[j] = t_sample;
            col0.set(j, glm::vec3(0.0f)), col1.set(j, glm::vec3(0.0f)), nrm.set(j, glm::vec3(0.0f));
        }
        const CpuLevel &L0 = *sg.L0, &L1 = *sg.L1;
        for (int j = 0; j < m; ++j, sg.p += sg.step, t_sample += sg.ds) {
            ++counters.samples;
            tb[j] = t_sample;
            const uint8_t b0 = brick_at(L0, sg.p), b1 = sg.blend ? brick_at(L1, sg.p) : kBrickEmpty;
            if (b0 == kBrickEmpty && b1 == kBrickEmpty) continue;
            if (runs && b0 == kBrickLayered) {
                layered |= 1u << j;
                continue;
            }
            LevelFetch f0(L0, b0, sg.p), f1;
            if (sg.blend) f1 = LevelFetch(L1, b1, sg.p);
            if (!read_sample(L0, L1, sg.blend, f0, f1, sg.frac, sg.lit, j, at0, at1, col0, col1, nrm))
                continue;
            any = true;
        }
        return any;
    }
    void correct(const Segment& sg) {
        alignas(32) float a0[kSize], a1[kSize];
        shading::corrected_opacity8(at0, sg.e0, a0);
        if (sg.blend) shading::corrected_opacity8(at1, sg.e1, a1);
        for (int j = 0; j < kSize; ++j) {
            a[j] = a0[j];
            premul.x[j] = col0.x[j] * a0[j], premul.y[j] = col0.y[j] * a0[j], premul.z[j] = col0.z[j] * a0[j];
        }
        if (sg.blend)
            for (int j = 0; j < kSize; ++j) {
                premul.x[j] += sg.frac * (col1.x[j] * a1[j] - premul.x[j]);
                premul.y[j] += sg.frac * (col1.y[j] * a1[j] - premul.y[j]);
                premul.z[j] += sg.frac * (col1.z[j] * a1[j] - premul.z[j]);
                a[j] += sg.frac * (a1[j] - a[j]);
            }
    }
};

// A run of fog's exponent and transmittance for one pixel: the packets' 8-lane arithmetic in lane 0
// where there are lanes (so that both come out the same), else its scalar form.
float fog_run_log2(const CpuLevel& l, float za, float zb, float dt, float inv_unit) {
#if defined(MESO_SIMD8)
    return _mm256_cvtss_f32(fog_run_log2(l, set8(za), set8(zb), set8(dt), inv_unit));
#else
    return std::min(layer_log2_integral(l, za, zb, dt) * inv_unit, 0.0f);
#endif
}
float fog_run_exp2(float e) {
#if defined(MESO_SIMD8)
    return _mm256_cvtss_f32(shading::fast_exp2_8(set8(e)));
#else
    return std::exp2(e);
#endif
}

// Semi-transparent without glow: fetch a batch of samples, correct their opacities together (the
// latency of one sample's log2 and exp2 otherwise dominates), shade them in 8 lanes, then composite them
// in order. A batch may fetch up to 7 samples past an early termination. `k_unoriented`: shade8's light
// for samples without orientation when every light is directional (`unoriented_light`).
void composite_batched(Segment& sg, size_t i, TileScratch& sc, TileCounters& counters,
                       [[maybe_unused]] glm::vec3 k_unoriented, [[maybe_unused]] bool unoriented_light) {
    const RenderSettings& s = sg.in.settings;
    shading::Accum acc{sc.colour[i], sc.alpha[i]};
    float t_sample = sg.t_in + 0.5f * sg.ds;
    Batch b;
    [[maybe_unused]] Lanes3 lit_colour, gw, dir, origin;
    [[maybe_unused]] bool have_lanes = false;
    // Runs of fog (as the packets: fog_runs): the samples in layered bricks in a row composite as one.
    const CpuLevel& L0 = *sg.L0;
    const bool runs = fog_runs(s, L0, sg.blend, sg.lit, !sc.capture, unoriented_light);
    // A light pass's samples in layered bricks: their optical depth from the layer table's g, as the
    // packets' (PacketComposite::add_fog_depth).
    const bool fog_depths = sc.capture && !sg.lit && !sg.blend && s.fog_runs && !L0.layer_g.empty();
    const glm::vec3 fog_colour =
        runs ? glm::vec3(L0.layer_rgba[0]) * (sg.lit ? k_unoriented : glm::vec3(1.0f)) : glm::vec3(0.0f);
    const float inv_unit = 1.0f / (s.unit_length * L0.layer_length);
    bool open = false;
    float run_t0 = 0.0f;
    auto end_run = [&](float t_end) {  // true when the pixel is then past the termination
        const float e =
            fog_run_log2(L0, layer_z(L0, sg.origin_tex.z + run_t0 * sg.ad.z),
                         layer_z(L0, sg.origin_tex.z + t_end * sg.ad.z), t_end - run_t0, inv_unit);
        const float a = 1.0f - fog_run_exp2(e);
        acc.add(fog_colour * a, a);
        open = false;
        return acc.alpha > s.termination;
    };
    auto finish = [&] { sc.colour[i] = acc.colour, sc.alpha[i] = acc.alpha; };
    for (int n0 = 0; n0 < sg.N; n0 += Batch::kSize) {
        const bool any = b.read(sg, n0, t_sample, counters, runs || fog_depths);
        if (!any && !b.layered) {
            if (open && end_run(b.tb[0] - 0.5f * sg.ds)) return finish();
            continue;
        }
        if (any) b.correct(sg);
#if defined(MESO_SIMD8)
        if (!any) {
            // (only fog in this batch: nothing to shade)
        } else if (sg.lit && !b.nrm.any_nonzero() && unoriented_light) {
            // No sample has an orientation and every light is directional: shade8's light is the same
            // factor for all (ambient plus each light whole, no specular).
            for (int j = 0; j < Batch::kSize; ++j) {
                lit_colour.x[j] = b.premul.x[j] * k_unoriented.x,
                lit_colour.y[j] = b.premul.y[j] * k_unoriented.y;
                lit_colour.z[j] = b.premul.z[j] * k_unoriented.z;
            }
        } else if (sg.lit) {
            if (!have_lanes) {  // the segment's frame and ray in every lane, once
                sg.need_frame();
                for (int j = 0; j < Batch::kSize; ++j)
                    gw.set(j, sg.frame.gw), dir.set(j, sg.d), origin.set(j, sg.origin);
                have_lanes = true;
            }
            shade8(sg.sp, sg.frame.gu, sg.frame.gv, gw, b.premul, b.a, b.nrm, b.tb, origin, dir, lit_colour,
                   sg.shadows, false);
        }
#else
        if (sg.lit) sg.need_frame();
#endif
        for (int j = 0; j < b.m; ++j) {
            if (((b.layered >> j) & 1u) && fog_depths) {
                const float z =
                    std::clamp(layer_z(L0, sg.origin_tex.z + b.tb[j] * sg.ad.z), 0.0f, float(L0.nz - 1));
                const float g = sg.e0 * layer_g_at(L0, z), a = 1.0f - std::exp2(g);
                if (a <= 0.0f) continue;
                acc.add(glm::vec3(0.0f), a);  // (a light pass keeps only the depths)
                sc.capture[i].add(b.tb[j], sg.ds, -0.69314718f * g);
                if (acc.alpha > s.termination) return finish();
                continue;
            }
            if ((b.layered >> j) & 1u) {
                if (!open) open = true, run_t0 = b.tb[j] - 0.5f * sg.ds;
                continue;
            }
            if (open && end_run(b.tb[j] - 0.5f * sg.ds)) return finish();
            if (!any) continue;
            if (b.at0[j] <= 0.0f && b.at1[j] <= 0.0f) continue;
            if (b.a[j] <= 0.0f) continue;
#if defined(MESO_SIMD8)
            const glm::vec3 colour = sg.lit ? lit_colour.get(j) : b.premul.get(j);
#else
            const glm::vec3 colour =
                shade(sg.sp, sg.frame, b.premul.get(j), b.a[j], sg.lit ? b.nrm.get(j) : glm::vec3(0.0f),
                      sg.origin + b.tb[j] * sg.d, sg.d, sg.shadows, false);
#endif
            acc.add(colour, b.a[j]);
            if (sc.capture) sc.capture[i].add(b.tb[j], sg.ds, OpticalDepth::depth_of(b.a[j]));
            if (acc.alpha > s.termination) return finish();
        }
    }
    if (open) end_run(sg.t_out);  // (the last sample's stretch ends at the exit)
    finish();
}

}  // namespace

void TiledRenderer::march_segment(const FrameInput& in, uint32_t t, size_t i, float t_in, float t_out, int N,
                                  TileScratch& sc, TileCounters& counters) const {
    const RenderSettings& s = in.settings;
    if (s.opaque && vanishing(t_in, t_out)) return;
    const TetSetup& ts = tets_[t];
    const glm::vec3 d = sc.dir(i);
    const glm::vec3 off = sc.off(i);
    Segment sg{in,       shade_params_,
               shadows_, ts,
               d,        in.camera.eye + off,
               ts.A * d, sc.ortho ? ts.eye_tex + ts.A * off : ts.eye_tex,
               t_in,     t_out};
    ++counters.segments;
    if (!start_segment(sg, *cache_, N, !own_sample_counts_, 1.0f - sc.alpha[i])) {
        counters.samples += uint64_t(sg.N);
        return;
    }
    if (s.opaque)
        find_surface(sg, i, sc, counters);
    else if (in.volume.emissive())
        composite_glowing(sg, i, sc, counters);
    else
        composite_batched(sg, i, sc, counters, k_unoriented_, unoriented_light_);
}

}  // namespace meso::cpu
