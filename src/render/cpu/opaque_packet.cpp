// Opaque packets: 8 pixels of a tile row through one tet in AVX2 lanes, march_segment's search for
// alpha 1/2, its bisection and the hit's shading.
#include "render/cpu/packet.h"

namespace meso::cpu {

#if defined(MESO_SIMD8)
namespace {

using V = __m256;

// The search of a packet (march_segment's find_surface, in 8 lanes): the first sample with alpha >= 0.5
// and the sample before it (or the entry), then the surface between them by bisection and linear
// interpolation.
struct OpaqueSearch {
    const TetSetup& ts;
    const Packet& pk;
    const CpuLevel &L0, &L1;
    bool blend;
    V frac, ds;
    alignas(32) float ps[3][8];  // the points alpha_at and may_hit read
    V t0, a0, t1, a1;            // per lane: the last depth below 1/2 and the first at or above it
    unsigned found = 0, from_entry = 0;

    OpaqueSearch(const TetSetup& ts_, const Packet& pk_, int N)
        : ts(ts_),
          pk(pk_),
          L0(*pk_.L0),
          L1(*pk_.L1),
          blend(pk_.pl.blend),
          frac(_mm256_load_ps(pk_.pl.frac)),
          ds(_mm256_div_ps(_mm256_sub_ps(pk_.rays.t_out, pk_.rays.t_in), set8(float(N)))) {}

    // The alpha march_segment searches (alpha8 of both levels mixed), at 8 points (ps unless given).
    // (No brick test: the lanes read lie in dense cells or next to a surface, seldom in an empty brick,
    // where alpha8 reads exactly zero anyway.)
    V alpha_at(unsigned on_bits, const float (*q)[8] = nullptr) const {
        if (!q) q = ps;
        V a = alpha8_8(L0, q[0], q[1], q[2], on_bits);
        if (blend) {  // glm::mix
            const V a1_ = alpha8_8(L1, q[0], q[1], q[2], on_bits);
            a = _mm256_add_ps(_mm256_mul_ps(a, _mm256_sub_ps(set8(1.0f), frac)), _mm256_mul_ps(a1_, frac));
        }
        return a;
    }
    void at_t(V tt) {  // the positions of depth tt, for alpha_at
        _mm256_store_ps(ps[0], _mm256_fmadd_ps(tt, pk.rays.ax, pk.rays.ox));
        _mm256_store_ps(ps[1], _mm256_fmadd_ps(tt, pk.rays.ay, pk.rays.oy));
        _mm256_store_ps(ps[2], _mm256_fmadd_ps(tt, pk.rays.az, pk.rays.oz));
    }
    // Only lanes in a dense cell of a level they read can reach 0.5 (dense8); the others' alpha is read
    // only once a lane hits, as the alpha of the sample before its hit.
    unsigned may_hit(unsigned on_bits) const {
        return dense8(L0, ps[0], ps[1], ps[2], on_bits) |
               (blend ? dense8(L1, ps[0], ps[1], ps[2], on_bits) : 0u);
    }

    // The N samples of the lanes `active`, then (for the lanes still searching) the exit.
    void search(unsigned active, int N) {
        const V half = set8(0.5f);
        const V sx = _mm256_mul_ps(ds, pk.rays.ax), sy = _mm256_mul_ps(ds, pk.rays.ay),
                sz = _mm256_mul_ps(ds, pk.rays.az);
        const V t_first = _mm256_fmadd_ps(half, ds, pk.rays.t_in);
        V px = _mm256_fmadd_ps(t_first, pk.rays.ax, pk.rays.ox),
          py = _mm256_fmadd_ps(t_first, pk.rays.ay, pk.rays.oy),
          pz = _mm256_fmadd_ps(t_first, pk.rays.az, pk.rays.oz);
        alignas(32) float prev[3][8];  // the previous sample's points
        t0 = pk.rays.t_in, a0 = _mm256_setzero_ps(), t1 = pk.rays.t_in, a1 = _mm256_setzero_ps();
        V t_sample = t_first;
        unsigned searching = active;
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
                        from_entry = hit;  // their a0 is the entry's, fetched in bisect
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
        if (!searching) return;
        // The surface may also lie between the last sample and the exit.
        at_t(pk.rays.t_out);
        const unsigned may = may_hit(searching);
        const V a = may ? alpha_at(may) : _mm256_setzero_ps();
        const unsigned hit = may & bits_of(_mm256_cmp_ps(a, half, _CMP_GE_OQ));
        if (hit) {
            const V h = mask_of(hit);
            t0 = _mm256_blendv_ps(t0, _mm256_fmadd_ps(set8(float(N) - 0.5f), ds, pk.rays.t_in), h);
            t1 = _mm256_blendv_ps(t1, pk.rays.t_out, h), a1 = _mm256_blendv_ps(a1, a, h);
            a0 = _mm256_blendv_ps(a0, alpha_at(hit, prev), h);  // the last sample's
            found |= hit;
        }
    }

    // The depth of each found lane's surface: lanes that enter inside matter hit at the entry; the
    // others bisect 4 times, then interpolate linearly.
    V bisect() {
        const V half = set8(0.5f);
        if (from_entry) {
            at_t(t0);
            a0 = _mm256_blendv_ps(a0, alpha_at(from_entry), mask_of(from_entry));
        }
        const unsigned halving = found & bits_of(_mm256_cmp_ps(a0, half, _CMP_LT_OQ));
        if (!halving) return t0;
        for (int b = 0; b < 4; ++b) {
            const V tm = _mm256_mul_ps(half, _mm256_add_ps(t0, t1));
            at_t(tm);
            const V am = alpha_at(halving);
            const V up = _mm256_and_ps(mask_of(halving), _mm256_cmp_ps(am, half, _CMP_GE_OQ)),
                    down = _mm256_andnot_ps(up, mask_of(halving));
            t1 = _mm256_blendv_ps(t1, tm, up), a1 = _mm256_blendv_ps(a1, am, up);
            t0 = _mm256_blendv_ps(t0, tm, down), a0 = _mm256_blendv_ps(a0, am, down);
        }
        const V lerped =
            _mm256_add_ps(t0, _mm256_div_ps(_mm256_mul_ps(_mm256_sub_ps(t1, t0), _mm256_sub_ps(half, a0)),
                                            _mm256_max_ps(_mm256_sub_ps(a1, a0), set8(1e-12f))));
        return _mm256_blendv_ps(t0, lerped, mask_of(halving));
    }
};

// Shading at the hits (depths t_hit of the lanes `found`): colour and normal of the cell there and the
// lanes' frames (8 lanes at once), Blinn-Phong in 8 lanes (none of it in a light pass, which keeps the
// depth alone); the pixels become opaque at that depth.
void shade_hits(const FrameInput& in, const shading::ShadeParams& sp, const shading::LightShadows& shadows,
                const TetSetup& ts, const Packet& pk, unsigned found, V t_hit, size_t i0, TileScratch& sc) {
    const RenderSettings& s = in.settings;
    alignas(32) float th[8], tm_[8], one[8];
    _mm256_store_ps(th, t_hit), _mm256_store_ps(tm_, pk.t_mid), _mm256_store_ps(one, set8(1.0f));
    alignas(32) float qx[8], qy[8], qz[8];
    _mm256_store_ps(qx, _mm256_fmadd_ps(t_hit, pk.rays.ax, pk.rays.ox));
    _mm256_store_ps(qy, _mm256_fmadd_ps(t_hit, pk.rays.ay, pk.rays.oy));
    _mm256_store_ps(qz, _mm256_fmadd_ps(t_hit, pk.rays.az, pk.rays.oz));
    const bool lit = !s.unlit && !sc.light_pass;
    Lanes3 colour{}, nrm{}, gw{}, shaded;
    glm::vec3 gu(0.0f), gv(0.0f);
    const Lanes3& dir = pk.rays.dir;
    const CpuLevel &L0 = *pk.L0, &L1 = *pk.L1;
    const bool blend = pk.pl.blend;
    if (sc.light_pass) {
        // (colour 0 in a light pass, which keeps the depth alone)
    } else if (level_fits_lanes(L0) && level_fits_lanes(L1)) {
        // surface_texel in 8 lanes: where either level's brick holds anything, both levels' words,
        // mixed by frac; the lanes' frames at their segments' middles, as shading_frame.
        Cells8 c0, c1;
        Bricks8 b0, b1;
        cells8(L0, qx, qy, qz, c0), bricks8(L0, c0, b0);
        unsigned empty = b0.empty;
        if (blend) cells8(L1, qx, qy, qz, c1), bricks8(L1, c1, b1), empty &= b1.empty;
        const unsigned read = found & ~empty;
        Texels8 t0{}, t1{};
        if (read) texels8(L0, c0, read, t0, false);
        if (read && blend) texels8(L1, c1, read, t1, false);
        const V on = mask_of(read), f = _mm256_load_ps(pk.pl.frac), g = _mm256_sub_ps(set8(1.0f), f);
        auto mixed = [&](V a, V b) {  // glm::mix(a, b, frac): a (1 - frac) + b frac
            return _mm256_and_ps(on, blend ? _mm256_add_ps(_mm256_mul_ps(a, g), _mm256_mul_ps(b, f)) : a);
        };
        float* cd[3] = {colour.x, colour.y, colour.z};
        float* nd[3] = {nrm.x, nrm.y, nrm.z};
        for (int c = 0; c < 3; ++c) {
            _mm256_store_ps(cd[c], read ? mixed(t0.rgb[c], t1.rgb[c]) : _mm256_setzero_ps());
            if (lit) _mm256_store_ps(nd[c], read ? mixed(t0.n[c], t1.n[c]) : _mm256_setzero_ps());
        }
        if (lit) {
            gu = glm::vec3(ts.A[0].x, ts.A[1].x, ts.A[2].x), gv = glm::vec3(ts.A[0].y, ts.A[1].y, ts.A[2].y);
            smooth_grad_w8(ts, pk.rays, pk.t_mid, gw);
        }
    } else {
        for (unsigned rest = found; rest; rest &= rest - 1) {  // lane by lane
            const int k = __builtin_ctz(rest);
            glm::vec3 nt;
            colour.set(k, surface_texel(L0, L1, blend, pk.pl.frac[k], glm::vec3(qx[k], qy[k], qz[k]),
                                        lit ? &nt : nullptr));
            if (lit) nrm.set(k, nt);
            if (lit) {
                const ShadingFrame fr = shading_frame(ts, pk.rays.origin.get(k) + tm_[k] * dir.get(k));
                gu = fr.gu, gv = fr.gv;
                gw.set(k, fr.gw);
            }
        }
    }
    if (lit) shade8(sp, gu, gv, gw, colour, one, nrm, th, pk.rays.origin, dir, shaded, shadows, true);
    for (unsigned rest = found; rest; rest &= rest - 1) {
        const int k = __builtin_ctz(rest);
        const size_t i = i0 + size_t(k);
        sc.t_limit[i] = th[k];
        sc.base_hit[i] = 0;
        sc.colour[i] = lit ? shaded.get(k) : colour.get(k);
        sc.alpha[i] = 1.0f;
    }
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
    const Packet pk = start_packet(in, *cache_, ts, sc, i0, lanes);
    const PacketRays& rays = pk.rays;
    // (vanishing, in 8 lanes: those lanes find nothing)
    const unsigned active =
        pk.active & ~bits_of(_mm256_cmp_ps(_mm256_sub_ps(rays.t_out, rays.t_in),
                                           _mm256_mul_ps(set8(kVanishing), rays.t_out), _CMP_LE_OQ));
    const unsigned scalar = pk.rejected;
    if (!active) return scalar;
    if (s.min_samples_per_voxel > 0.0f) return scalar | active;
    const int N = s.samples;
    counters.segments += uint64_t(__builtin_popcount(active));
    counters.samples += uint64_t(N) * uint64_t(__builtin_popcount(active));
    // No surface to find (as march_segment): first the tet's box on the packet's levels (once a frame
    // per tet), then the packet's own.
    if (!tet_may_be_dense(in, t, pk.pl.k0) && !(pk.pl.blend && tet_may_be_dense(in, t, pk.pl.k0 + 1)))
        return scalar;
    if (!packet_may_hold(pk, ts, N, true)) return scalar;
    OpaqueSearch os(ts, pk, N);
    os.search(active, N);
    if (!os.found) return scalar;
    const V t_hit = os.bisect();
    shade_hits(in, shade_params_, shadows_, ts, pk, os.found, t_hit, i0, sc);
    return scalar;
#endif
}

}  // namespace meso::cpu
