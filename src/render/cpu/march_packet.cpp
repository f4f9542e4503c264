// Semi-transparent packets: 8 pixels of a tile row through one tet in AVX2 lanes, the same segments,
// samples, shading and compositing as march_segment on each.
#include "render/cpu/packet.h"

namespace meso::cpu {

#if defined(MESO_SIMD8)
namespace {

using V = __m256;

// Each lane's sample count (N, or more under a density floor, or fewer under a ceiling or where the
// lane's transmittance T is low: as march_segment), and the largest.
V lane_samples(const RenderSettings& s, const Packet& pk, V len, V T, int& n_max) {
    V n_lane = set8(float(s.samples));
    const V on = mask_of(pk.active);
    if (s.min_samples_per_voxel > 0.0f || s.max_samples_per_voxel > 0.0f) {  // voxels of the finer level
        const CpuLevel& L0 = *pk.L0;
        const V vx = _mm256_mul_ps(pk.rays.ax, set8(float(L0.nx))),
                vy = _mm256_mul_ps(pk.rays.ay, set8(float(L0.ny))),
                vz = _mm256_mul_ps(pk.rays.az, set8(float(L0.nz)));
        const V voxels = _mm256_mul_ps(
            len, _mm256_sqrt_ps(_mm256_fmadd_ps(vz, vz, _mm256_fmadd_ps(vy, vy, _mm256_mul_ps(vx, vx)))));
        if (s.min_samples_per_voxel > 0.0f) {
            const V want = _mm256_min_ps(_mm256_ceil_ps(_mm256_mul_ps(set8(s.min_samples_per_voxel), voxels)),
                                         set8(4096.0f));
            n_lane = _mm256_max_ps(n_lane, _mm256_and_ps(on, want));
        }
        if (s.max_samples_per_voxel > 0.0f) {  // (at least one; idle lanes keep N)
            const V most = _mm256_max_ps(_mm256_ceil_ps(_mm256_mul_ps(set8(s.max_samples_per_voxel), voxels)),
                                         set8(1.0f));
            n_lane = _mm256_blendv_ps(n_lane, _mm256_min_ps(n_lane, most), on);
        }
    }
    if (s.fewer_samples_below > 0.0f) {  // ceil(n T / fewer_samples_below), at least one, where T is below it
        const V few = _mm256_max_ps(
            _mm256_ceil_ps(_mm256_mul_ps(_mm256_mul_ps(n_lane, T), set8(1.0f / s.fewer_samples_below))),
            set8(1.0f));
        const V low = _mm256_and_ps(on, _mm256_cmp_ps(T, set8(s.fewer_samples_below), _CMP_LT_OQ));
        n_lane = _mm256_blendv_ps(n_lane, _mm256_min_ps(n_lane, few), low);
    }
    alignas(32) float ns[8];
    _mm256_store_ps(ns, n_lane);
    n_max = 0;
    for (int k = 0; k < 8; ++k)
        if ((pk.active >> k) & 1u) n_max = std::max(n_max, int(ns[k]));
    return n_lane;
}

// -ln(x) in 8 lanes (OpticalDepth::depth_of's operations; x below 1e-30 taken as 1e-30): the optical
// depth of a transmittance x.
inline V neg_ln8(V x) {
    return _mm256_mul_ps(set8(-0.69314718f), shading::fast_log2_8(_mm256_max_ps(x, set8(1e-30f))));
}

// The packet's accumulators and what shading its samples needs: opacity correction, shading (the
// lanes' frames made when a lane first needs one) and front-to-back compositing (shading::Accum).
struct PacketComposite {
    // (A constructor, not aggregate initialisation: that would clear every light's knots, some 6 KB of
    // memset a packet with MESO_MAX_LIGHTS of them, 2.4% of a frame.)
    PacketComposite(const RenderSettings& s_, const shading::ShadeParams& sp_,
                    const shading::LightShadows& shadows_, const TetSetup& ts_, const Packet& pk_,
                    glm::vec3 k_unoriented_, bool unoriented_light_, bool lit_, V e0_, V e1_, V frac_)
        : s(s_),
          sp(sp_),
          shadows(shadows_),
          ts(ts_),
          pk(pk_),
          k_unoriented(k_unoriented_),
          unoriented_light(unoriented_light_),
          lit(lit_),
          e0(e0_),
          e1(e1_),
          frac(frac_) {}
    const RenderSettings& s;
    const shading::ShadeParams& sp;
    const shading::LightShadows& shadows;
    const TetSetup& ts;
    const Packet& pk;
    glm::vec3 k_unoriented;
    bool unoriented_light, lit;
    V e0, e1, frac;
    V C[3] = {}, A = {};
    glm::vec3 gu{0.0f}, gv{0.0f};
    Lanes3 gw{};
    unsigned framed = 0;
    alignas(32) float tmids[8] = {};

    // The lights' visibility in a medium, read at knots along the segments and linear between them
    // (ShadowSettings::medium_stride and medium_tolerance; docs/design-notes.md, "Shadow maps"). Knots
    // lie on blocks of `stride` samples (and the last, n_last); a block longer than `texel_stride`
    // (the samples a map texel apart across it) is halved until its middle sample's visibility lies
    // within `tolerance` of the line through its ends in every lane, or it is that short. knots[li]
    // holds the two around the samples being shaded and the right halves still to come. Only where
    // every map is read in 8 lanes (directional lights).
    int stride = 1, texel_stride = 1, n_last = 0;
    float tolerance = 0.0f;
    V t_first{}, ds{};
    struct Knots {
        Knots() {}  // (the stack uncleared)
        int a = -1, b = -1;
        V va, vb;
        V slope;          // (vb - va) / (b - a), 0 where a = b: a sample's visibility va + (n - a) slope
        int pending = 0;  // right halves after [a, b]: their ends (the last first) and visibility there
        int ends[8];
        V vends[8];
    } knots[MESO_MAX_LIGHTS];
    V vis_now[MESO_MAX_LIGHTS];
    V knot_visibility(int li, int n) const {
        const V t = _mm256_fmadd_ps(set8(float(n)), ds, t_first);
        const Lanes3& dir = pk.rays.dir;
        V v = set8(1.0f);  // (every map is one orthographic view where knots are read)
        medium_visibility8(*shadows.map[li],
                           _mm256_fmadd_ps(t, _mm256_load_ps(dir.x), _mm256_load_ps(pk.rays.origin.x)),
                           _mm256_fmadd_ps(t, _mm256_load_ps(dir.y), _mm256_load_ps(pk.rays.origin.y)),
                           _mm256_fmadd_ps(t, _mm256_load_ps(dir.z), _mm256_load_ps(pk.rays.origin.z)), v);
        return v;
    }
    // Moves knots[li] on to the interval that holds sample n (past its b).
    [[gnu::noinline]] void next_interval(int li, int n) {
        Knots& k = knots[li];
        int a, b;
        V va, vb;
        for (;;) {
            if (k.pending == 0) {
                a = n - n % stride, b = std::min(a + stride, n_last);
                va = a == k.b ? k.vb : knot_visibility(li, a);
                vb = b == a ? va : knot_visibility(li, b);
                break;
            }
            a = k.b, va = k.vb;  // the next right half
            --k.pending;
            b = k.ends[k.pending], vb = k.vends[k.pending];
            if (n <= b) break;
            k.a = a, k.b = b, k.va = va, k.vb = vb;  // wholly before n: passed over
        }
        const unsigned lanes = pk.active;
        while (b - a > texel_stride) {  // (never with no tolerance: then stride is texel_stride)
            const int m = (a + b) / 2;
            const V vm = knot_visibility(li, m);
            const V line = _mm256_fmadd_ps(set8(float(m - a) / float(b - a)), _mm256_sub_ps(vb, va), va);
            // What the pixel still sees, 1 - A, weighs the error (it only falls along the block).
            const V off = _mm256_mul_ps(_mm256_andnot_ps(set8(-0.0f), _mm256_sub_ps(vm, line)),
                                        _mm256_sub_ps(set8(1.0f), A));
            if ((bits_of(_mm256_cmp_ps(off, set8(tolerance), _CMP_GT_OQ)) & lanes) == 0) break;
            if (n <= m) {
                k.ends[k.pending] = b, k.vends[k.pending] = vb, ++k.pending;
                b = m, vb = vm;
            } else {
                a = m, va = vm;
            }
        }
        k.a = a, k.b = b, k.va = va, k.vb = vb;
        k.slope =
            b == a ? _mm256_setzero_ps() : _mm256_mul_ps(_mm256_sub_ps(vb, va), set8(1.0f / float(b - a)));
    }
    // Each light's visibility at sample n (into vis_now); null where the samples read the maps themselves.
    // (Inline: a sample's call is a multiply-add a light; moving on to the next interval is not.)
    [[gnu::always_inline]] const V* visibilities(int n) {
        if (stride <= 1) return nullptr;
        for (int li = 0; li < sp.light_count; ++li) {
            if (!shadows.map[li]) continue;
            Knots& k = knots[li];
            if (n < k.a || n > k.b) next_interval(li, n);
            vis_now[li] = _mm256_fmadd_ps(set8(float(n - k.a)), k.slope, k.va);
        }
        return vis_now;
    }

    // A light pass's sample where it reads one level (the opacity only): each lane's optical depth
    // -ln(1 - a) = e0 (-ln(1 - a_t)) straight from the texel's alpha (OpticalDepth::kStop where
    // opaque) into d, without add()'s corrected opacity (a log2 and an exp2) and the capture's log2 of
    // it, nor its colour. The lanes' opacity is kept as their optical depth so far, `tau_sum` (from
    // the pixel's opacity before the packet; begin_depths), and made once at the end (end_depths).
    // Returns the lanes now past the termination.
    V tau_sum{}, tau_stop{};
    unsigned opaque_lanes = 0;
    void begin_depths(float termination_depth) {
        tau_sum = neg_ln8(_mm256_sub_ps(set8(1.0f), A));
        tau_stop = set8(termination_depth);
    }
    unsigned add_depth(unsigned contrib, const PacketTexels& tx, V& d) {
        const V at = _mm256_load_ps(tx.at0), one = set8(1.0f);
        const V full = _mm256_cmp_ps(at, one, _CMP_GE_OQ);
        d = _mm256_mul_ps(e0, neg_ln8(_mm256_sub_ps(one, at)));
        d = _mm256_blendv_ps(d, set8(OpticalDepth::kStop), full);
        d = _mm256_and_ps(_mm256_and_ps(mask_of(contrib), _mm256_cmp_ps(at, _mm256_setzero_ps(), _CMP_GT_OQ)),
                          d);
        tau_sum = _mm256_add_ps(tau_sum, d);
        opaque_lanes |= contrib & bits_of(full);
        return opaque_lanes | bits_of(_mm256_cmp_ps(tau_sum, tau_stop, _CMP_GT_OQ));
    }
    // The lanes `fog` of a light pass's sample in layered bricks (at the table's coordinate z): their
    // optical depth e0 (-ln 2) g(z) from the layer table's g = log2(1 - alpha) (as the runs of fog read
    // it), the texels unread, into d.
    unsigned add_fog_depth(unsigned fog, const CpuLevel& l, V z, V& d) {
        const V df =
            _mm256_and_ps(mask_of(fog), _mm256_mul_ps(_mm256_mul_ps(e0, set8(-0.69314718f)), layer_g8(l, z)));
        d = _mm256_add_ps(d, df);
        tau_sum = _mm256_add_ps(tau_sum, df);
        return opaque_lanes | bits_of(_mm256_cmp_ps(tau_sum, tau_stop, _CMP_GT_OQ));
    }
    void end_depths() {
        const V a =
            _mm256_sub_ps(set8(1.0f), shading::fast_exp2_8(_mm256_mul_ps(set8(-1.44269504f), tau_sum)));
        A = _mm256_blendv_ps(a, set8(1.0f), mask_of(opaque_lanes));
    }

    // Shades the lanes `contrib` of one sample (at depths t_sample) and composites them; returns the
    // lanes whose opacity now passes the termination threshold.
    V last_a = {};  // the opacities of the last add, per lane

    unsigned add(unsigned contrib, const PacketTexels& tx, V t_sample, int n) {
        const V a0 = shading::corrected_opacity8(_mm256_load_ps(tx.at0), e0);
        V a = a0;
        V pm[3] = {_mm256_mul_ps(_mm256_load_ps(tx.col0.x), a0), _mm256_mul_ps(_mm256_load_ps(tx.col0.y), a0),
                   _mm256_mul_ps(_mm256_load_ps(tx.col0.z), a0)};
        if (pk.pl.blend) {  // each level corrected with its own unit length, then blended
            const V a1 = shading::corrected_opacity8(_mm256_load_ps(tx.at1), e1);
            const float* c1[3] = {tx.col1.x, tx.col1.y, tx.col1.z};
            for (int c = 0; c < 3; ++c)
                pm[c] = _mm256_add_ps(
                    pm[c],
                    _mm256_mul_ps(frac, _mm256_sub_ps(_mm256_mul_ps(_mm256_load_ps(c1[c]), a1), pm[c])));
            a = _mm256_add_ps(a, _mm256_mul_ps(frac, _mm256_sub_ps(a1, a)));
        }
        V out[3] = {pm[0], pm[1], pm[2]};
        last_a = a;
        if (lit) shade(contrib, tx, pm, a, t_sample, n, out);
        const V add = _mm256_and_ps(mask_of(contrib), _mm256_cmp_ps(a, _mm256_setzero_ps(), _CMP_GT_OQ));
        const V w = _mm256_sub_ps(set8(1.0f), A);
        for (int c = 0; c < 3; ++c)
            C[c] = _mm256_blendv_ps(C[c], _mm256_add_ps(C[c], _mm256_mul_ps(w, out[c])), add);
        A = _mm256_blendv_ps(A, _mm256_add_ps(A, _mm256_mul_ps(w, a)), add);
        return bits_of(_mm256_cmp_ps(A, set8(s.termination), _CMP_GT_OQ));
    }

    // Every lane's shading frame (shading_frame at its segment's middle, the 8 lanes at once: the tet's
    // gradients of u and v, and the smooth gradient of w, shading::smooth_grad_w's operations), when a
    // lane first needs one. (One lane at a time, the frames were 7% of the fur sphere's frame.)
    void frames() {
        gu = glm::vec3(ts.A[0].x, ts.A[1].x, ts.A[2].x), gv = glm::vec3(ts.A[0].y, ts.A[1].y, ts.A[2].y);
        smooth_grad_w8(ts, pk.rays, _mm256_load_ps(tmids), gw);
        framed = 0xffu;
    }

    void shade(unsigned contrib, const PacketTexels& tx, const V* pm, V a, V t_sample, int n, V* out) {
        const Lanes3& dir = pk.rays.dir;
        const V* given = shadows.any ? visibilities(n) : nullptr;
        if (!tx.nrm.any_nonzero()) {
            if (unoriented_light) {
                for (int c = 0; c < 3; ++c) out[c] = _mm256_mul_ps(pm[c], set8(k_unoriented[c]));
                return;
            }
            // With shadow maps: the lights' visibility at each lane's sample, the rest as shade8.
            if (shadows.any &&
                shade_unoriented8(
                    sp, shadows,
                    _mm256_fmadd_ps(t_sample, _mm256_load_ps(dir.x), _mm256_load_ps(pk.rays.origin.x)),
                    _mm256_fmadd_ps(t_sample, _mm256_load_ps(dir.y), _mm256_load_ps(pk.rays.origin.y)),
                    _mm256_fmadd_ps(t_sample, _mm256_load_ps(dir.z), _mm256_load_ps(pk.rays.origin.z)), pm,
                    out, given))
                return;
        }
        if (contrib & ~framed) frames();
        Lanes3 premul, lit_colour;
        _mm256_store_ps(premul.x, pm[0]), _mm256_store_ps(premul.y, pm[1]), _mm256_store_ps(premul.z, pm[2]);
        alignas(32) float av[8], tb[8];
        _mm256_store_ps(av, a);
        _mm256_store_ps(tb, t_sample);
        shade8(sp, gu, gv, gw, premul, av, tx.nrm, tb, pk.rays.origin, dir, lit_colour, shadows, false,
               given);
        out[0] = _mm256_load_ps(lit_colour.x), out[1] = _mm256_load_ps(lit_colour.y),
        out[2] = _mm256_load_ps(lit_colour.z);
    }
};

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
    const Packet pk = start_packet(in, *cache_, ts, sc, i0, lanes);
    const unsigned active = pk.active;
    if (!active) return pk.rejected;
    const bool blend = pk.pl.blend, lit = !s.unlit;
    const CpuLevel &L0 = *pk.L0, &L1 = *pk.L1;
    if (!level_fits_lanes(L0) || !level_fits_lanes(L1)) return pk.rejected | active;  // one by one
    counters.segments += uint64_t(__builtin_popcount(active));
    // Sample count, step and first sample per lane.
    const V len = _mm256_sub_ps(pk.rays.t_out, pk.rays.t_in);
    alignas(32) float alpha_in[8];  // each lane's opacity so far (idle lanes 0)
    for (int k = 0; k < 8; ++k) alpha_in[k] = (active >> k) & 1u ? sc.alpha[i0 + size_t(k)] : 0.0f;
    int n_max;
    const V n_lane = lane_samples(s, pk, len, _mm256_sub_ps(set8(1.0f), _mm256_load_ps(alpha_in)), n_max);
    const V ds = _mm256_div_ps(len, n_lane);
    const V sx = _mm256_mul_ps(ds, pk.rays.ax), sy = _mm256_mul_ps(ds, pk.rays.ay),
            sz = _mm256_mul_ps(ds, pk.rays.az);
    const V t_first = _mm256_fmadd_ps(set8(0.5f), ds, pk.rays.t_in);
    V px = _mm256_fmadd_ps(t_first, pk.rays.ax, pk.rays.ox),
      py = _mm256_fmadd_ps(t_first, pk.rays.ay, pk.rays.oy),
      pz = _mm256_fmadd_ps(t_first, pk.rays.az, pk.rays.oz);
    V t_sample = t_first;
    PacketComposite comp{s,
                         shade_params_,
                         shadows_,
                         ts,
                         pk,
                         k_unoriented_,
                         unoriented_light_,
                         lit,
                         _mm256_div_ps(ds, set8(s.unit_length * L0.layer_length)),
                         _mm256_div_ps(ds, set8(s.unit_length * L1.layer_length)),
                         _mm256_load_ps(pk.pl.frac)};
    _mm256_store_ps(comp.tmids, pk.t_mid);
    if (lit && map_lights_ && ortho_lights_ == map_lights_ && s.shadows.medium_stride > 1) {
        // The knots (every map read in 8 lanes): every medium_stride samples, and at most a texel of each
        // map apart across it.
        float step = 0.0f;  // the largest sample step of a lane, in texels across the map
        alignas(32) float dsl[8];
        _mm256_store_ps(dsl, ds);
        for (unsigned lights = map_lights_; lights; lights &= lights - 1) {
            const int li = __builtin_ctz(lights);
            const Camera& c = shadows_.map[li]->views[0].camera;
            for (unsigned rest = active; rest; rest &= rest - 1) {
                const int k = __builtin_ctz(rest);
                const glm::vec3 d = pk.rays.dir.get(k);
                const float across_r = glm::dot(d, c.r), across_u = glm::dot(d, c.u);  // (no libm hypot)
                step = std::max(step, dsl[k] * map_texels_per_unit_[size_t(li)] *
                                          std::sqrt(across_r * across_r + across_u * across_u));
            }
        }
        comp.texel_stride =
            std::clamp(step > 0.0f ? int(1.0f / step) : s.shadows.medium_stride, 1, s.shadows.medium_stride);
        comp.tolerance = s.shadows.medium_tolerance;
        comp.stride = comp.tolerance > 0.0f ? s.shadows.medium_stride : comp.texel_stride;
        comp.n_last = n_max - 1, comp.t_first = t_first, comp.ds = ds;
    }
    {  // the accumulators, lane by lane
        Lanes3 colour;
        for (int k = 0; k < 8; ++k)
            colour.set(k, (active >> k) & 1u ? sc.colour[i0 + size_t(k)] : glm::vec3(0.0f));
        comp.C[0] = _mm256_load_ps(colour.x), comp.C[1] = _mm256_load_ps(colour.y),
        comp.C[2] = _mm256_load_ps(colour.z);
        comp.A = _mm256_load_ps(alpha_in);
    }
    unsigned done = 0;
    alignas(32) float ps[3][8];
    PacketTexels tx;
    float* stage = nullptr;  // a light pass's samples, into sc.capture after the loop
    V last_n = set8(-1.0f);  // each lane's last sample with matter
    if (sc.capture) {
        if (sc.capture_stage.size() < size_t(n_max) * 8) sc.capture_stage.resize(size_t(n_max) * 8);
        stage = sc.capture_stage.data();
    }
    const bool depths = stage && !lit && !blend;  // PacketComposite::add_depth
    if (depths) comp.begin_depths(termination_depth_);
    // A light pass's samples in layered bricks: their optical depth from the layer table's g
    // (PacketComposite::add_fog_depth), where it has one (no opaque layer).
    const bool fog_depths = depths && s.fog_runs && !L0.layer_g.empty();
    // Runs of fog: a lane's samples in a row in layered bricks composite as one, their optical depth in
    // closed form (fog_runs, docs/design-notes.md "Fog between the samples").
    // Under shadow maps read at knots (directional lights only, every map in 8 lanes), a run's light
    // is the ambient plus each light times its visibility at the run's samples, each weighed by what
    // it adds to the run's opacity.
    const bool knot_lit = lit && shadows_.any && comp.stride > 1 && directional_lights_;
    const bool runs = fog_runs(s, L0, blend, lit, !stage, unoriented_light_ || knot_lit);
    unsigned open = 0;               // lanes in a run
    V run_t0 = _mm256_setzero_ps();  // where each lane's run began
    // The fog's straight colour, lit (shade8's light for samples without orientation) or not.
    const glm::vec3 fog_albedo = runs ? glm::vec3(L0.layer_rgba[0]) : glm::vec3(0.0f);
    const glm::vec3 fog_colour = fog_albedo * (lit && !knot_lit ? k_unoriented_ : glm::vec3(1.0f));
    V vis_sum[MESO_MAX_LIGHTS], vis_count = _mm256_setzero_ps();  // (knot_lit) over each lane's run
    V run_T = set8(1.0f);  // (knot_lit) each lane's run's transmittance so far
    const float inv_unit = 1.0f / (s.unit_length * L0.layer_length);
    if (knot_lit)
        for (int li = 0; li < shade_params_.light_count; ++li) vis_sum[li] = _mm256_setzero_ps();
    auto end_runs = [&](unsigned ending, V t_end) {
        auto z_at = [&](V t) {
            return _mm256_sub_ps(
                _mm256_mul_ps(_mm256_fmadd_ps(t, pk.rays.az, pk.rays.oz), set8(float(L0.nz))), set8(0.5f));
        };
        const V e = fog_run_log2(L0, z_at(run_t0), z_at(t_end), _mm256_sub_ps(t_end, run_t0), inv_unit);
        const V on = mask_of(ending), one = set8(1.0f);
        const V a = _mm256_and_ps(on, _mm256_sub_ps(one, shading::fast_exp2_8(e)));
        const V w = _mm256_mul_ps(_mm256_sub_ps(one, comp.A), a);
        if (knot_lit) {  // shade_unoriented8's light, each map's visibility the run's weighted mean
            const shading::ShadeParams& sp = shade_params_;
            V d[3] = {set8(sp.ambient.x), set8(sp.ambient.y), set8(sp.ambient.z)};
            const V some = _mm256_cmp_ps(vis_count, _mm256_setzero_ps(), _CMP_GT_OQ);
            const V inv = _mm256_and_ps(some, _mm256_div_ps(one, _mm256_blendv_ps(one, vis_count, some)));
            for (int li = 0; li < sp.light_count; ++li) {
                const V v = shadows_.map[li] ? _mm256_mul_ps(vis_sum[li], inv) : one;
                const glm::vec3 lc = sp.lights[li].colour;
                for (int c = 0; c < 3; ++c) d[c] = _mm256_add_ps(d[c], _mm256_mul_ps(set8(lc[c]), v));
                vis_sum[li] = _mm256_andnot_ps(on, vis_sum[li]);
            }
            vis_count = _mm256_andnot_ps(on, vis_count);
            for (int c = 0; c < 3; ++c)
                comp.C[c] = _mm256_fmadd_ps(w, _mm256_mul_ps(set8(fog_albedo[c]), d[c]), comp.C[c]);
        } else {
            for (int c = 0; c < 3; ++c) comp.C[c] = _mm256_fmadd_ps(w, set8(fog_colour[c]), comp.C[c]);
        }
        comp.A = _mm256_add_ps(comp.A, w);
        done |= ending & bits_of(_mm256_cmp_ps(comp.A, set8(s.termination), _CMP_GT_OQ));
        open &= ~ending;
    };
    for (int n = 0; n < n_max; ++n) {
        const unsigned live = active & ~done & bits_of(_mm256_cmp_ps(set8(float(n)), n_lane, _CMP_LT_OQ));
        if (!live) break;
        counters.samples += uint64_t(__builtin_popcount(live));
        _mm256_store_ps(ps[0], px), _mm256_store_ps(ps[1], py), _mm256_store_ps(ps[2], pz);
        Cells8 c0, c1;
        Bricks8 b0, b1;
        unsigned fetch = live & level_cells8(L0, L1, blend, ps, c0, c1, b0, b1, !runs && !fog_depths);
        unsigned fog_d = 0;  // (fog_depths) lanes in layered bricks
        if (fog_depths) {
            fog_d = fetch & b0.layered;
            fetch &= ~fog_d;
            if (fetch) cell_offsets8(L0, c0);
        }
        if (runs) {
            const unsigned fog = live & b0.layered;
            const V edge = _mm256_fnmadd_ps(set8(0.5f), ds, t_sample);  // where this sample's stretch begins
            if (const unsigned ending = open & live & ~fog) end_runs(ending, edge);
            const unsigned starting = fog & ~open;
            run_t0 = _mm256_blendv_ps(run_t0, edge, mask_of(starting));
            open |= starting;
            if (knot_lit && fog) {
                // Each light's visibility at this sample (from the knots), weighed by what the sample adds
                // to the run's opacity: the transmittance of the run before it less that after it.
                const V* vis = comp.visibilities(n);
                const V z = _mm256_add_ps(
                    _mm256_cvtepi32_ps(_mm256_load_si256(reinterpret_cast<const __m256i*>(c0.iz))),
                    _mm256_load_ps(c0.tz));
                const V on = mask_of(fog);
                run_T = _mm256_blendv_ps(run_T, set8(1.0f), mask_of(starting));
                const V after = _mm256_mul_ps(
                    run_T, shading::fast_exp2_8(_mm256_min_ps(
                               _mm256_mul_ps(layer_g8(L0, z), _mm256_mul_ps(ds, set8(inv_unit))),
                               _mm256_setzero_ps())));
                const V weight = _mm256_and_ps(on, _mm256_sub_ps(run_T, after));
                run_T = _mm256_blendv_ps(run_T, after, on);
                for (int li = 0; li < shade_params_.light_count; ++li)
                    if (shadows_.map[li]) vis_sum[li] = _mm256_fmadd_ps(weight, vis[li], vis_sum[li]);
                vis_count = _mm256_add_ps(vis_count, weight);
            }
            fetch &= ~fog;
            if (fetch) cell_offsets8(L0, c0);  // (only lanes in mixed bricks are left to read words)
        }
        const unsigned contrib = fetch ? fetch8(L0, L1, blend, comp.frac, lit, c0, c1, b0, b1, fetch, tx) : 0;
        V d = _mm256_setzero_ps();  // a light pass's: each lane's sample's optical depth, 0: none
        if (depths && (contrib | fog_d)) {
            if (contrib) done |= live & comp.add_depth(contrib, tx, d);
            if (fog_d) {
                const V z = _mm256_add_ps(
                    _mm256_cvtepi32_ps(_mm256_load_si256(reinterpret_cast<const __m256i*>(c0.iz))),
                    _mm256_load_ps(c0.tz));
                done |= live & comp.add_fog_depth(fog_d, L0, z, d);
            }
        } else if (contrib) {
            done |= live & comp.add(contrib, tx, t_sample, n);
            if (stage) {  // -ln(1 - a) in 8 lanes (OpticalDepth::depth_of), kStop where opaque
                const V a8 = comp.last_a, one = set8(1.0f);
                d = _mm256_and_ps(mask_of(contrib),
                                  _mm256_blendv_ps(neg_ln8(_mm256_sub_ps(one, a8)), set8(OpticalDepth::kStop),
                                                   _mm256_cmp_ps(a8, one, _CMP_GE_OQ)));
            }
        }
        if (stage) {
            _mm256_storeu_ps(stage + size_t(n) * 8, d);
            last_n = _mm256_blendv_ps(last_n, set8(float(n)), mask_of(contrib | fog_d));
        }
        px = _mm256_add_ps(px, sx), py = _mm256_add_ps(py, sy), pz = _mm256_add_ps(pz, sz);
        t_sample = _mm256_add_ps(t_sample, ds);
    }
    if (open) end_runs(open, pk.rays.t_out);  // (a lane's samples end at its exit)
    if (depths) comp.end_depths();
    if (stage) {
        alignas(32) float last[8], tf[8], dl[8];
        _mm256_store_ps(last, last_n), _mm256_store_ps(tf, t_first), _mm256_store_ps(dl, ds);
        for (unsigned rest = active; rest; rest &= rest - 1) {
            const int k = __builtin_ctz(rest);
            if (last[k] >= 0.0f)
                sc.capture[i0 + size_t(k)].add_run(tf[k], dl[k], stage + k, 8, int(last[k]) + 1);
        }
    }
    Lanes3 colour;
    alignas(32) float alpha[8];
    _mm256_store_ps(colour.x, comp.C[0]), _mm256_store_ps(colour.y, comp.C[1]),
        _mm256_store_ps(colour.z, comp.C[2]);
    _mm256_store_ps(alpha, comp.A);
    for (unsigned rest = active; rest; rest &= rest - 1) {
        const int k = __builtin_ctz(rest);
        sc.colour[i0 + size_t(k)] = colour.get(k);
        sc.alpha[i0 + size_t(k)] = alpha[k];
    }
    return pk.rejected;
#endif
}

}  // namespace meso::cpu
