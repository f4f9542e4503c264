// What the CPU renderer and the exact reference renderer share: per-frame tet and base-surface set-up,
// 32x32 tiles each owned by one task, the base surface raster, the ray segment through a tet (DESIGN
// section 5), the sampling of a segment with opacity correction, shading and front-to-back compositing
// (sections 6-8), and the final composite over base and background. They differ only in which tets a
// pixel visits in which order, and how many samples a segment gets.
#pragma once
#include <tbb/enumerable_thread_specific.h>
#include <glm/geometric.hpp>
#include <glm/mat3x3.hpp>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <vector>

#include "meso/render.h"
#include "render/cpu/texels.h"
#include "render/shading.h"
#include "view/binning.h"

namespace meso::cpu {

constexpr int kTilePixels = kTileSize * kTileSize;
#if defined(MESO_SIMD8)
constexpr bool kPackets = true;  // TiledRenderer::march_packet has its 8 lanes
#else
constexpr bool kPackets = false;
#endif

// Corners of a tet or triangle on the screen, in pixel coordinates with pixel centres at integers (as
// pixel_rect), when all lie well in front of the eye (`projected`): what row_span narrows a row to.
// A triangle repeats its last corner.
struct ScreenHull {
    std::array<float, 4> sx, sy;
    bool projected;
};
// The hull of points p[0..n) (n = 3 or 4) seen by cam; zmin and zmax their depths along its axis.
ScreenHull screen_hull(const Camera& cam, const glm::vec3* p, int n, float& zmin, float& zmax);

struct TetSetup {
    std::array<glm::vec3, 4> n;
    std::array<float, 4> num;  // d - n . eye: the ray meets plane f at t = num / (n . dir)
    glm::mat3 A;
    glm::vec3 eye_tex;  // M applied to the eye
    float lod_scale;    // level-0 voxels (u, v) per object unit across the screen
    // Smooth shading frame: barycentric coordinates of a point are B (x - x0) (for corners 1..3), and
    // the gradient of w, whose direction is faceted per tet, is replaced by |grad w| times the
    // interpolated vertex normal (the paper's per-vertex frame).
    glm::mat3 B{0.0f};
    glm::vec3 x0{0.0f};
    std::array<glm::vec3, 4> vn{};
    float grad_w = 0.0f;
    ScreenHull hull;  // its corners on the screen
    // No point of the tet is nearer the eye along the view axis than this (its nearest corner's depth,
    // less a margin for rounding; -infinity when not projected): a ray whose limit is nearer, at
    // depth t_limit * (dir . f), misses it, the same as tet_segment finds.
    float z_near;
};

// Whether pixel i's ray surely misses a tet of near depth z_near before its limit (`limit_depth`: its
// t_limit times dir . f). False where unsure (NaN included), so that only misses are skipped.
inline bool surely_behind(float limit_depth, float z_near) {
    return limit_depth < z_near;
}

// The per-frame set-up of tet t for a camera (res: the texture's level-0 size, for the level of detail).
// `frame`: also the smooth shading frame (B, x0, vn, grad_w), which only shading reads (an unlit frame
// or a light pass leaves it out).
TetSetup tet_setup(const Shell& shell, const Camera& camera, uint32_t t, glm::vec3 res, bool frame = true);

#if defined(MESO_SIMD8)
// The least and the greatest of 8 lanes (no NaN among them).
inline float min_across8(__m256 v) {
    v = _mm256_min_ps(v, _mm256_permute2f128_ps(v, v, 1));
    v = _mm256_min_ps(v, _mm256_shuffle_ps(v, v, _MM_SHUFFLE(1, 0, 3, 2)));
    return _mm256_cvtss_f32(_mm256_min_ps(v, _mm256_shuffle_ps(v, v, _MM_SHUFFLE(2, 3, 0, 1))));
}
inline float max_across8(__m256 v) {
    v = _mm256_max_ps(v, _mm256_permute2f128_ps(v, v, 1));
    v = _mm256_max_ps(v, _mm256_shuffle_ps(v, v, _MM_SHUFFLE(1, 0, 3, 2)));
    return _mm256_cvtss_f32(_mm256_max_ps(v, _mm256_shuffle_ps(v, v, _MM_SHUFFLE(2, 3, 0, 1))));
}
#endif

// The pixels [x0, x1] of row y whose centres the tet's projection may cover (a convex hull of its 4
// corners): its crossings with the lines y -+ 1/64 and the corners between them, widened by 1/64 pixel
// (the exact test happens per pixel). False when none; unchanged where the tet is not `projected`.
inline bool row_span(const ScreenHull& ts, int y, int& x0, int& x1) {
    if (!ts.projected) return x0 <= x1;
    constexpr float m = 1.0f / 64.0f;
    float lo = INFINITY, hi = -INFINITY;
#if defined(MESO_SIMD8)
    {  // the 6 edges in 8 lanes (the last two repeat edge 0-1), the same operations and tests
        const __m256i ia = _mm256_setr_epi32(0, 0, 0, 1, 1, 2, 0, 0),
                      ib = _mm256_setr_epi32(1, 2, 3, 2, 3, 3, 1, 1);
        const __m256 sx = _mm256_castps128_ps256(_mm_loadu_ps(ts.sx.data())),
                     sy = _mm256_castps128_ps256(_mm_loadu_ps(ts.sy.data()));
        const __m256 xa = _mm256_permutevar8x32_ps(sx, ia), xb = _mm256_permutevar8x32_ps(sx, ib),
                     ya0 = _mm256_permutevar8x32_ps(sy, ia), yb0 = _mm256_permutevar8x32_ps(sy, ib);
        const __m256 zero = _mm256_setzero_ps();
        __m256 vlo = _mm256_set1_ps(INFINITY), vhi = _mm256_set1_ps(-INFINITY);
        for (const float line : {float(y) - m, float(y) + m}) {
            const __m256 l = _mm256_set1_ps(line);
            const __m256 ya = _mm256_sub_ps(ya0, l), yb = _mm256_sub_ps(yb0, l);
            const __m256 skip = _mm256_or_ps(
                _mm256_or_ps(
                    _mm256_and_ps(_mm256_cmp_ps(ya, zero, _CMP_GT_OQ), _mm256_cmp_ps(yb, zero, _CMP_GT_OQ)),
                    _mm256_and_ps(_mm256_cmp_ps(ya, zero, _CMP_LT_OQ), _mm256_cmp_ps(yb, zero, _CMP_LT_OQ))),
                _mm256_cmp_ps(ya, yb, _CMP_EQ_OQ));
            const __m256 x = _mm256_add_ps(
                xa, _mm256_mul_ps(_mm256_sub_ps(xb, xa), _mm256_div_ps(ya, _mm256_sub_ps(ya, yb))));
            // std::min(lo, x) and std::max(hi, x): x where it is below lo (above hi)
            vlo = _mm256_blendv_ps(vlo, x, _mm256_andnot_ps(skip, _mm256_cmp_ps(x, vlo, _CMP_LT_OQ)));
            vhi = _mm256_blendv_ps(vhi, x, _mm256_andnot_ps(skip, _mm256_cmp_ps(vhi, x, _CMP_LT_OQ)));
        }
        // across the lanes (no NaN: a NaN crossing never passes the blends' compares)
        lo = min_across8(vlo), hi = max_across8(vhi);
    }
#else
    for (const float line : {float(y) - m, float(y) + m}) {
        for (int a = 0; a < 4; ++a)
            for (int b = a + 1; b < 4; ++b) {
                const float ya = ts.sy[size_t(a)] - line, yb = ts.sy[size_t(b)] - line;
                if ((ya > 0.0f && yb > 0.0f) || (ya < 0.0f && yb < 0.0f) || ya == yb) continue;
                const float x = ts.sx[size_t(a)] + (ts.sx[size_t(b)] - ts.sx[size_t(a)]) * (ya / (ya - yb));
                lo = std::min(lo, x), hi = std::max(hi, x);
            }
    }
#endif
    for (int a = 0; a < 4; ++a)
        if (std::abs(ts.sy[size_t(a)] - float(y)) <= m)
            lo = std::min(lo, ts.sx[size_t(a)]), hi = std::max(hi, ts.sx[size_t(a)]);
    if (!(lo <= hi)) return false;
    x0 = std::max(x0, int(std::ceil(lo - m)));
    x1 = std::min(x1, int(std::floor(hi + m)));
    return x0 <= x1;
}

struct BaseSetup {
    glm::vec3 v0_to_eye, e1, e2;  // Moller-Trumbore terms relative to the eye
    glm::vec3 n0, n1, n2;         // vertex normals
    ScreenHull hull;              // its corners on the screen
};

// A light ray's optical depth, sample by sample (the light pass of a shadow map): each absorbing
// sample's interval [t0, t1] of the ray and optical depth as the march composites it; `nodes` then makes
// them a piecewise-linear tau(t): one node where a sample's interval starts (if it does not continue
// the last) and one where it ends. In a conforming tet mesh a ray's segments are disjoint, so samples
// over depths already counted are a second tet claiming the same stretch (a ray lying in the face two
// tets share, as a light straight above a plane's diagonals sees it): sorted by depth, only what lies
// past the counted depths is added, so no stretch absorbs twice, whatever order ties came in.
struct OpticalDepth {
    // tau is capped here (a transmittance below 1e-3): as far as a frame's rays go, whose march stops at
    // an opacity of 0.999.
    static constexpr float kStop = 7.0f;
    // A sample's optical depth -ln(1 - a) from its opacity (kStop for an opaque one).
    static float depth_of(float a) { return a >= 1.0f ? kStop : -0.69314718f * shading::fast_log2(1.0f - a); }
    // The samples as runs along the ray: a run's samples lie end to end, sample j spanning
    // [start + j ds, start + (j + 1) ds] with optical depth d[first + j] (0: nothing there). A
    // packet's lane gives one run a segment, the one-pixel march one a stretch of samples with matter.
    struct Run {
        float start, ds;
        float t_next;  // the centre after the last sample (where add() extends the run)
        uint32_t first, count;
    };
    std::vector<Run> runs;
    std::vector<float> d;
    void clear() { runs.clear(), d.clear(); }
    // One sample centred at tc, ds long.
    void add(float tc, float ds, float tau) {
        if (!(tau > 0.0f && ds > 0.0f)) return;
        if (!runs.empty() && runs.back().ds == ds && runs.back().t_next == tc) {
            Run& r = runs.back();
            ++r.count, r.t_next = tc + ds;
        } else {
            runs.push_back({tc - 0.5f * ds, ds, tc + ds, uint32_t(d.size()), 1});
        }
        d.push_back(tau);
    }
    // `count` samples, the first centred at tc, ds apart, their optical depths `stride` floats apart
    // from src.
    void add_run(float tc, float ds, const float* src, int stride, int count) {
        if (!(ds > 0.0f) || count <= 0) return;
        const size_t at = d.size();
        d.resize(at + size_t(count));
        for (int j = 0; j < count; ++j) d[at + size_t(j)] = src[size_t(j) * size_t(stride)];
        runs.push_back({tc - 0.5f * ds, ds, NAN, uint32_t(at), uint32_t(count)});
    }
    // The nodes (t, tau) of the samples into out[0 .. count) (out grown as needed, never shrunk):
    // tau from the first sample with matter on, linear within a sample, what overlaps an earlier
    // sample not counted twice, capped at kStop (nothing after). The runs come in the light's order,
    // nearly always, each past the last sample's start of the one before; otherwise their samples
    // are sorted first (through `scratch`). Returns count, 0 where nothing absorbs.
    size_t nodes(std::vector<glm::vec2>& out, std::vector<glm::vec3>& scratch) const {
        for (size_t r = 1; r < runs.size(); ++r) {
            const Run &a = runs[r - 1], &b = runs[r];
            if (b.start < a.start + float(a.count - 1) * a.ds) return sorted_nodes(out, scratch);
        }
        if (out.size() < 2 * d.size() + 2) out.resize(2 * d.size() + 2);
        Nodes w{out.data()};
        for (const Run& r : runs) {
            const float* dr = d.data() + r.first;
            uint32_t j = 0;
            // Before anything is counted, or overlapping what is: sample by sample.
            for (; j < r.count && (w.n == 0 || r.start + float(j) * r.ds < w.reach); ++j) {
                if (dr[j] > 0.0f) w.add(r.start + float(j) * r.ds, r.start + float(j + 1) * r.ds, dr[j]);
                if (w.tau >= kStop) return w.n;
            }
            if (j == r.count) continue;
            // The rest lie end to end past what is counted.
            const float t = r.start + float(j) * r.ds;
            if (w.reach < t) w.out[w.n++] = {t, w.tau};
            float tau = w.tau;
            for (; j < r.count; ++j) {
                tau += dr[j];
                w.out[w.n++] = {r.start + float(j + 1) * r.ds, std::min(tau, kStop)};
                if (tau >= kStop) break;
            }
            w.tau = std::min(tau, kStop), w.reach = w.out[w.n - 1].x;
            if (w.tau >= kStop) return w.n;
        }
        return w.n;
    }

  private:
    // The nodes of samples in order: each one's part past what is counted, tau capped at kStop.
    struct Nodes {
        glm::vec2* out;
        size_t n = 0;
        float tau = 0.0f, reach = 0.0f;
        void add(float t0, float t1, float d) {
            if (n) {
                if (tau >= kStop || t1 <= reach) return;
                if (t0 < reach) d *= (t1 - reach) / (t1 - t0), t0 = reach;
            }
            if (n == 0 || reach < t0) out[n++] = {t0, tau};
            tau = std::min(tau + d, kStop);
            out[n++] = {t1, tau};
            reach = t1;
        }
    };
    size_t sorted_nodes(std::vector<glm::vec2>& out, std::vector<glm::vec3>& scratch) const {
        scratch.clear();
        for (const Run& r : runs)
            for (uint32_t j = 0; j < r.count; ++j)
                if (d[r.first + j] > 0.0f)
                    scratch.push_back(
                        {r.start + float(j) * r.ds, r.start + float(j + 1) * r.ds, d[r.first + j]});
        std::sort(scratch.begin(), scratch.end(),
                  [](const glm::vec3& p, const glm::vec3& q) { return p.x != q.x ? p.x < q.x : p.y < q.y; });
        if (out.size() < 2 * scratch.size()) out.resize(2 * scratch.size());
        Nodes w{out.data()};
        for (const glm::vec3& sm : scratch) w.add(sm.x, sm.y, sm.z);
        return w.n;
    }
};

// A transmittance texel's layers from its nodes (t, tau) [0, count), count > 0, increasing in t (as
// OpticalDepth::nodes makes them): L layers spaced evenly from the first node to where tau comes within
// 0.01 of its last value (a long faint tail past it would only spread them; a ray fainter than that
// throughout, to where it reaches 99% of its last value), tau linear between nodes
// and the last value past them; the last layer that value. Returns the layers' start and spacing.
struct LayerRange {
    float start, spacing;
};
LayerRange resample_layers(const glm::vec2* nodes, size_t count, int L, float* layer);

struct TileScratch {
    // Each pixel's ray direction, a component an array (packets load 8 at once).
    std::array<float, kTilePixels> dir_x, dir_y, dir_z;
    glm::vec3 dir(size_t i) const { return {dir_x[i], dir_y[i], dir_z[i]}; }
    // An orthographic view's rays start on the eye's plane: each pixel's origin less the eye (zero, and
    // not read, in a perspective view).
    bool ortho = false;
    std::array<float, kTilePixels> off_x, off_y, off_z;
    PixelRect rect{};  // the tile's pixels (pixel i is (x0 + i % width, y0 + i / width))
    glm::vec3 off(size_t i) const {
        return ortho ? glm::vec3(off_x[i], off_y[i], off_z[i]) : glm::vec3(0.0f);
    }
    std::array<glm::vec3, kTilePixels> colour, base_normal;
    std::array<float, kTilePixels> alpha, t_limit;
    std::array<float, kTilePixels> depth_per_t;  // dir . f: the view depth of the ray's t = 1
    // The largest limit depth of the tile's pixels after the base surface (infinite where a ray has no
    // base): a tet whose z_near lies past it is behind every pixel of the tile.
    float far_depth = INFINITY;
    float limit_depth(size_t i) const { return t_limit[i] * depth_per_t[i]; }
    std::array<uint8_t, kTilePixels> base_hit;  // an opaque surface (the base, an object) ends the ray
    std::array<uint32_t, kTilePixels> surface;  // which surface triangle, where base_hit
    std::array<glm::vec2, kTilePixels> bary;    // and where on it (barycentric u, v)
    // The light pass of a shadow map: each pixel's samples' opacities, as the marches composite them
    // (null in a frame).
    OpticalDepth* capture = nullptr;
    std::vector<float> capture_stage;  // a packet's samples' optical depths, 8 lanes a sample
    // A light pass wants each pixel's depth and opacity only: opaque hits and the base go unshaded.
    bool light_pass = false;
    // Each base hit's lit colour (base_colours8), where base_shaded.
    std::array<glm::vec3, kTilePixels> base_colour;
    bool base_shaded = false;
};

struct TileCounters {
    uint64_t segments = 0, samples = 0, tests = 0, covered = 0;
};

// Entry and exit of the ray e + t d through a tet, clipped to [0, t_limit]; false when it misses.
inline bool tet_segment(const TetSetup& ts, glm::vec3 d, float t_limit, float& t_in, float& t_out) {
    const glm::vec2 r = shading::tet_segment(ts.n.data(), ts.num.data(), d, t_limit);
    t_in = r.x, t_out = r.y;
    return t_in < t_out;
}
// The same for pixel i of a tile, from its own origin in an orthographic view.
inline bool pixel_segment(const TetSetup& ts, const TileScratch& sc, size_t i, float& t_in, float& t_out) {
    if (!sc.ortho) return tet_segment(ts, sc.dir(i), sc.t_limit[i], t_in, t_out);
    const glm::vec3 off = sc.off(i);
    const float num[4] = {ts.num[0] - glm::dot(ts.n[0], off), ts.num[1] - glm::dot(ts.n[1], off),
                          ts.num[2] - glm::dot(ts.n[2], off), ts.num[3] - glm::dot(ts.n[3], off)};
    const glm::vec2 r = shading::tet_segment(ts.n.data(), num, sc.dir(i), sc.t_limit[i]);
    t_in = r.x, t_out = r.y;
    return t_in < t_out;
}

class TiledRenderer : public Renderer {
  public:
    RenderStats render(const FrameInput& in, Framebuffer& out) final;
    // The light pass: the frame's own march (march_tile, in the order the input gives), unlit, the
    // opaque surfaces first, with every sample's opacity captured on the way (TileScratch::capture).
    double render_shadow_view(const FrameInput& in, bool transmittance, ShadowView& out) final;

  protected:
    // The tets in the order each tile should list them (nullptr: index order).
    virtual const uint32_t* tet_sequence(const FrameInput& in) = 0;
    // Composites the shell into the tile's pixels (scratch holds rays, base depth and the accumulators).
    virtual void march_tile(const FrameInput& in, size_t tile, const PixelRect& rect, TileScratch& sc,
                            TileCounters& counters) = 0;

    // The sample count of pixel i's segment [t_in, t_out] through tet t (the CPU renderer: N; the
    // exact reference: by the voxels crossed).
    virtual int segment_samples(const FrameInput& in, const TileScratch&, uint32_t, size_t, float,
                                float) const {
        return in.settings.samples;
    }
    // Samples [t_in, t_out] of pixel i's ray through tet t with N samples; transparent mode composites
    // into the accumulators, opaque mode stops at the first sample with a_t >= 0.5.
    void march_segment(const FrameInput& in, uint32_t t, size_t i, float t_in, float t_out, int N,
                       TileScratch& sc, TileCounters& counters) const;

    // Semi-transparent mode without glow, 8 pixels of one tile row at once (pixel indices i0 .. i0 + 7,
    // those with their bit in `lanes`) through tet t: the same segments, samples, shading and
    // compositing as march_segment on each, in 8 lanes. Returns the lanes it left to march_segment (a
    // packet whose pixels pick different mip levels). Only with MESO_SIMD8; elsewhere returns `lanes`.
    unsigned march_packet(const FrameInput& in, uint32_t t, size_t i0, unsigned lanes, TileScratch& sc,
                          TileCounters& counters) const;

    // Opaque mode, 8 pixels of one tile row through tet t: march_segment's search for alpha >= 0.5,
    // bisection and shading of the hit, in 8 lanes (the same within float rounding). Returns the lanes
    // it left to march_segment (different mip levels, a density floor, a ray that misses the tet by a
    // hair). Only with MESO_SIMD8; elsewhere returns `lanes`.
    unsigned opaque_packet(const FrameInput& in, uint32_t t, size_t i0, unsigned lanes, TileScratch& sc,
                           TileCounters& counters) const;

    // Calls f(tet, i0, x0, x1) for every row of the tile inside each binned tet's rectangle, narrowed to
    // its projected span (row_span): the row's pixels x0..x1 have tile indices i0 + (x - x0); tets in
    // their binned order. Tets surely behind `far_depth` (the tile's TileScratch::far_depth) are skipped,
    // and with `skip_clear` (opaque mode's frame) those where no surface can be found
    // (tet_may_hold_surface).
    template <typename F>
    void for_each_tet_row(size_t tile, const PixelRect& tr, F f, float far_depth = INFINITY,
                          const FrameInput* skip_clear = nullptr) const {
        const int tw = tr.x1 - tr.x0 + 1;
        for (uint32_t k = tet_bins_.offsets[tile]; k < tet_bins_.offsets[tile + 1]; ++k) {
            const uint32_t t = tet_bins_.items[k];
            if (surely_behind(far_depth, tets_[t].z_near)) continue;
            if (skip_clear && !tet_may_hold_surface(*skip_clear, t)) continue;
            const PixelRect& r = tet_bins_.rects[t];
            for (int y = std::max(r.y0, tr.y0); y <= std::min(r.y1, tr.y1); ++y) {
                int x0 = std::max(r.x0, tr.x0), x1 = std::min(r.x1, tr.x1);
                if (row_span(tets_[t].hull, y, x0, x1))
                    f(t, size_t(y - tr.y0) * size_t(tw) + size_t(x0 - tr.x0), x0, x1);
            }
        }
    }
    // Calls f(tet, pixel index in the tile) for every pixel for_each_tet_row visits.
    template <typename F>
    void for_each_tet_pixel(size_t tile, const PixelRect& tr, F f) const {
        for_each_tet_row(tile, tr, [&](uint32_t t, size_t i0, int x0, int x1) {
            for (int x = x0; x <= x1; ++x) f(t, i0 + size_t(x - x0));
        });
    }

    // The exact per-pixel order: for the tile's pixels with mask[i] set (all when mask is null), the ray
    // meets every binned tet, the segments are sorted by entry depth and sampled front to back;
    // samples(tet, pixel, t_in, t_out) gives each segment's sample count.
    struct Hit {
        float t_in, t_out;
        uint32_t tet;
    };
    // Every binned tet's segment on each pixel's ray (mask: only where set), sorted by entry.
    std::vector<std::vector<Hit>>& sorted_hits(size_t tile, const PixelRect& tr, TileScratch& sc,
                                               TileCounters& counters, const uint8_t* mask) {
        auto& hits = hits_.local();
        hits.resize(size_t(kTilePixels));
        for (auto& h : hits) h.clear();
        for_each_tet_pixel(tile, tr, [&](uint32_t t, size_t i) {
            if (mask && !mask[i]) return;
            ++counters.tests;
            float t_in, t_out;
            if (pixel_segment(tets_[t], sc, i, t_in, t_out)) hits[i].push_back({t_in, t_out, t});
        });
        for (auto& h : hits)
            std::sort(h.begin(), h.end(), [](const Hit& a, const Hit& b) {
                return a.t_in != b.t_in ? a.t_in < b.t_in : a.tet < b.tet;
            });
        return hits;
    }

    template <typename Samples>
    void march_exact(const FrameInput& in, size_t tile, const PixelRect& tr, TileScratch& sc,
                     TileCounters& counters, const uint8_t* mask, Samples samples) {
        auto& hits = sorted_hits(tile, tr, sc, counters, mask);
        for (size_t i = 0; i < hits.size(); ++i) {
            for (const Hit& hit : hits[i]) {
                if (in.settings.opaque ? hit.t_in >= sc.t_limit[i] : sc.alpha[i] > in.settings.termination)
                    break;
                const float t_out = std::min(hit.t_out, sc.t_limit[i]);
                march_segment(in, hit.tet, i, hit.t_in, t_out, samples(hit.tet, i, hit.t_in, t_out), sc,
                              counters);
            }
        }
    }

    std::vector<TetSetup> tets_;
    std::shared_ptr<const VolumeCache> cache_;  // the frame's volume, as the marches read it
    shading::ShadeParams shade_params_{};       // the frame's lights, as the shared shading maths reads them
    shading::LightShadows shadows_;             // the frame's shadow maps by light
    // shade8's light for samples without orientation, the same for all when every light is
    // directional (`unoriented_light`): the ambient plus each light whole, summed in shade8's order.
    // Set per frame.
    glm::vec3 k_unoriented_{0.0f};
    bool unoriented_light_ = false;
    bool directional_lights_ = false;  // every light directional (with maps or not). Set per frame.
    // The lights with a shadow map (bits), and those among them whose map is one orthographic view (a
    // directional light's), which the 8-lane look-ups read (none without AVX2); with each one's map
    // texels per object unit. Set per frame.
    unsigned map_lights_ = 0, ortho_lights_ = 0;
    std::array<float, MESO_MAX_LIGHTS> map_texels_per_unit_{};
    // The optical depth at which a ray's opacity passes the frame's termination, -ln(1 - termination)
    // (a light pass's packets keep their rays' opacity as optical depth). Set per frame.
    float termination_depth_ = 0.0f;
    // Whether tet t's texture-space box holds a dense cell on level k (box_maybe_dense, padded as the
    // packets' own test for the frame's N steps): false means opaque mode finds no surface in the tet
    // there. Found when first asked and kept for the frame (two bits a level: not asked, may hold,
    // holds none).
    bool tet_may_be_dense(const FrameInput& in, uint32_t t, int level) const;
    // Opaque mode with the paper's fixed N: whether tet t may hold a surface on any level its segments
    // can read from this camera (tet_may_be_dense over the levels of detail of its nearest and
    // farthest points); false skips the tet before any packet is set up. Kept for the frame too.
    bool tet_may_hold_surface(const FrameInput& in, uint32_t t) const;
    mutable std::vector<std::atomic<uint32_t>> dense_memo_;  // per tet; opaque frames only
    // What dense_memo_'s per-level bits were found for: they hold while the tets' texture coordinates
    // (the shell's geometry revision), the texture (its revision) and N stay, so frames and light passes
    // of one pose share them; bits 30 and 31 (the view's levels) are cleared every frame.
    struct MemoKey {
        uint64_t shell = 0, volume = 0;  // revisions (0: never kept)
        int samples = 0;
        bool operator==(const MemoKey&) const = default;
    } memo_key_;
    TileBins tet_bins_;
    // The exact reference takes its own sample counts (segment_samples): the settings' floor, ceiling
    // and fewer samples at low transmittance do not apply to it.
    bool own_sample_counts_ = false;

  private:
    // Checks the input, and builds the caches of a texture drawn for the first time (their time).
    double begin_frame(const FrameInput& in);
    // The frame's set-up: each tet's and surface triangle's per-frame data, binned to tiles (tets in
    // tet_sequence's order).
    void prepare_frame(const FrameInput& in);
    // A tile's rays, cleared accumulators and limits.
    void start_tile(const Camera& cam, const PixelRect& tr, TileScratch& sc) const;
    // The base surface's depth per pixel (the limit that clips the shell), and far_depth.
    void raster_base(size_t tile, const PixelRect& tr, TileScratch& sc) const;
    // The base normal of each pixel whose ray still ends at the base (after the march).
    void base_normals(const PixelRect& tr, TileScratch& sc) const;
    // The lit colour of pixel i's opaque surface (the base or an object), and its albedo.
    glm::vec3 surface_colour(const FrameInput& in, const TileScratch& sc, size_t i) const;
    glm::vec3 surface_albedo(const FrameInput& in, const TileScratch& sc, size_t i) const;
    // surface_colour of every base hit of the tile, its shadow look-ups included, 8 at a time, into
    // base_colour (SIMD builds; else finish_tile shades them one by one).
    void base_colours8(const FrameInput& in, const PixelRect& tr, TileScratch& sc) const;
    // The tile's pixels: the shell's colour over the lit base, over the background.
    void finish_tile(const FrameInput& in, const PixelRect& tr, const TileScratch& sc, TileCounters& counters,
                     Framebuffer& out) const;

    tbb::enumerable_thread_specific<std::vector<std::vector<Hit>>> hits_;
    tbb::enumerable_thread_specific<std::vector<OpticalDepth>> optical_;
    tbb::enumerable_thread_specific<std::vector<glm::vec2>> nodes_;
    tbb::enumerable_thread_specific<std::vector<glm::vec3>> sorted_;
    // The opaque surfaces: the base's triangles (where drawn), then each object's. Per triangle: which
    // (-1: the base, else the object's index) and its corners' uv (where a texture reads them).
    std::vector<BaseSetup> base_;
    std::vector<int32_t> surface_object_;
    std::vector<std::array<glm::vec2, 3>> surface_uv_;
    TileBins base_bins_;
    tbb::enumerable_thread_specific<TileScratch> scratch_;
};

}  // namespace meso::cpu
