// What both packet marches share (semi-transparent and opaque, 8 pixels of a tile row through one
// tet): the rays' segments through the tet, the packet's mip levels, the lanes' reads of a level, and
// the box test of the packet's segments.
#pragma once
#include "render/cpu/simd8.h"

#if defined(MESO_SIMD8)
namespace meso::cpu {
// (Internal linkage, as when these lived in one file: each marching file inlines what it calls, as the
// compiler chose when all of it was one translation unit.)
namespace {

// The cells and bricks of 8 points on the levels a packet samples (L1 only when it blends: otherwise
// every lane counts as empty there); returns the lanes not empty on both.
// (`offsets` false: L0's cells without cell_offsets8, which a caller that reads no words of L0 skips.)
inline unsigned level_cells8(const CpuLevel& L0, const CpuLevel& L1, bool blend, const float (*ps)[8],
                             Cells8& c0, Cells8& c1, Bricks8& b0, Bricks8& b1, bool offsets = true) {
    corners8(L0, ps[0], ps[1], ps[2], c0);
    if (offsets) cell_offsets8(L0, c0);
    bricks8(L0, c0, b0);
    if (blend) {
        cells8(L1, ps[0], ps[1], ps[2], c1);
        bricks8(L1, c1, b1);
    } else {
        b1.empty = ~0u;
    }
    return ~(b0.empty & b1.empty) & 0xffu;
}

// The layer table's sample of level l in the lanes `keep` (layered bricks: fog), by gathers from the
// small table: alpha into a_out, colour into c_out, normal into n_out (when given).
inline void layer8(const CpuLevel& l, const Cells8& c, V8 keep, float* a_out, Lanes3& c_out, V8* n_out) {
    const __m256i iz = _mm256_load_si256(reinterpret_cast<const __m256i*>(c.iz)),
                  iz1 = _mm256_load_si256(reinterpret_cast<const __m256i*>(c.iz1));
    const V8 tz = _mm256_load_ps(c.tz);
    // Texel indices of the two layers in the tables (4 floats a colour, 3 a normal).
    const __m256i c_lo = _mm256_slli_epi32(iz, 2), c_hi = _mm256_slli_epi32(iz1, 2);
    auto lerp = [&](const float* base, __m256i lo_i, __m256i hi_i) {
        const V8 lo = _mm256_i32gather_ps(base, lo_i, 4), hi = _mm256_i32gather_ps(base, hi_i, 4);
        return _mm256_add_ps(lo, _mm256_mul_ps(tz, _mm256_sub_ps(hi, lo)));  // as layer_sse
    };
    const float* rgba = &l.layer_rgba.data()->x;
    _mm256_store_ps(a_out, _mm256_and_ps(keep, lerp(rgba + 3, c_lo, c_hi)));
    float* out[3] = {c_out.x, c_out.y, c_out.z};
    for (int c = 0; c < 3; ++c)  // a lerp between equal colours returns the colour
        _mm256_store_ps(out[c],
                        _mm256_and_ps(keep, l.layer_one_colour ? set8(rgba[c]) : lerp(rgba + c, c_lo, c_hi)));
    if (n_out && l.layer_no_normals) {
        for (int c = 0; c < 3; ++c) n_out[c] = _mm256_setzero_ps();
    } else if (n_out) {
        const float* nb = &l.layer_normals.data()->x;
        const __m256i n_lo = _mm256_add_epi32(_mm256_slli_epi32(iz, 1), iz),
                      n_hi = _mm256_add_epi32(_mm256_slli_epi32(iz1, 1), iz1);
        for (int c = 0; c < 3; ++c) n_out[c] = _mm256_and_ps(keep, lerp(nb + c, n_lo, n_hi));
    }
}

// One level's sample of the lanes `fetch` (their cells c and bricks b on the level): texel8's words
// where the brick is mixed, the layer table where it is layered, zero where it is empty. Into alpha,
// colour and (lit) normal.
inline void level_sample8(const CpuLevel& l, const Cells8& c, const Bricks8& b, unsigned fetch, bool lit,
                          float* a_out, Lanes3& c_out, V8* n_out) {
    const unsigned cells = fetch & ~b.layered & ~b.empty, layered = fetch & b.layered;
    Texels8 t;
    if (cells) {
        texels8(l, c, cells, t);
    } else {
        for (int j = 0; j < 3; ++j) t.rgb[j] = t.n[j] = _mm256_setzero_ps();
        t.a = _mm256_setzero_ps();
    }
    if (layered) {  // lanes in the layer table (fog beside strands)
        alignas(32) float al[8];
        Lanes3 cl;
        V8 nl[3];
        const V8 on = mask_of(layered);
        layer8(l, c, on, al, cl, lit ? nl : nullptr);
        t.a = _mm256_blendv_ps(t.a, _mm256_load_ps(al), on);
        const float* cs[3] = {cl.x, cl.y, cl.z};
        for (int j = 0; j < 3; ++j) {
            t.rgb[j] = _mm256_blendv_ps(t.rgb[j], _mm256_load_ps(cs[j]), on);
            if (lit) t.n[j] = _mm256_blendv_ps(t.n[j], nl[j], on);
        }
    }
    const V8 keep = mask_of(cells | layered);
    _mm256_store_ps(a_out, _mm256_and_ps(keep, t.a));
    float* cd[3] = {c_out.x, c_out.y, c_out.z};
    for (int j = 0; j < 3; ++j) {
        _mm256_store_ps(cd[j], _mm256_and_ps(keep, t.rgb[j]));
        if (lit) n_out[j] = t.n[j];
    }
}

// layer_g_at, layer_cum_at and layer_log2_integral in 8 lanes, the same operations lane by lane (the
// one-pixel march calls these too, so that a run of fog comes out the same either way).
// Where z lies in the table (z clamped to its layers' centres: the layer below, k, the one above, k1,
// and z's fraction s between them; fz = k as a float), and whether it lies below or above them all.
struct LayerAt8 {
    V8 fz, s, below, above;
    __m256i k, k1;
};
inline LayerAt8 layer_at8(const CpuLevel& l, V8 z) {
    const V8 top = set8(float(l.nz - 1)), zero = _mm256_setzero_ps();
    LayerAt8 r;
    r.fz = _mm256_floor_ps(_mm256_min_ps(_mm256_max_ps(z, zero), top));
    r.s = _mm256_sub_ps(z, r.fz);
    r.k = _mm256_min_epi32(_mm256_cvttps_epi32(r.fz), _mm256_set1_epi32(std::max(l.nz - 2, 0)));
    r.k1 = _mm256_min_epi32(_mm256_add_epi32(r.k, _mm256_set1_epi32(1)), _mm256_set1_epi32(l.nz - 1));
    r.below = _mm256_cmp_ps(z, zero, _CMP_NGT_UQ), r.above = _mm256_cmp_ps(z, top, _CMP_NLT_UQ);
    return r;
}
// Entry i of each lane from table t of n floats (i in [0, n)): a gather, or with AVX-512 where the table
// fits two 512-bit registers (n <= 32, as the layer tables of most textures), a permute of them, some
// cycles where a gather waits tens (the runs of fog read five a run's end).
struct SmallTable8 {
    const float* t;
#if defined(__AVX512F__) && defined(__AVX512VL__)
    __m512 lo, hi;
    bool in_registers;
    SmallTable8(const float* t_, int n) : t(t_), in_registers(n <= 32) {
        if (!in_registers) return;
        auto first = [](int k) { return __mmask16(k >= 16 ? 0xffffu : k <= 0 ? 0u : (1u << k) - 1u); };
        lo = _mm512_maskz_loadu_ps(first(n), t), hi = _mm512_maskz_loadu_ps(first(n - 16), t + 16);
    }
    V8 operator()(__m256i i) const {
        if (!in_registers) return _mm256_i32gather_ps(t, i, 4);
        const __m512 p = _mm512_permutex2var_ps(lo, _mm512_castsi256_si512(i), hi);
        // Its low 8 lanes (not _mm512_castps512_ps256, whose undefined upper operand GCC 12 warns of).
        return __builtin_shufflevector(p, p, 0, 1, 2, 3, 4, 5, 6, 7);
    }
#else
    SmallTable8(const float* t_, int) : t(t_) {}
    V8 operator()(__m256i i) const {
        return _mm256_i32gather_ps(t, i, 4);
    }
#endif
};

inline V8 layer_g8(const CpuLevel& l, V8 z) {
    const LayerAt8 at = layer_at8(l, z);
    const SmallTable8 g(l.layer_g.data(), l.nz);
    const V8 g0 = g(at.k), g1 = g(at.k1);
    const V8 mid = _mm256_add_ps(g0, _mm256_mul_ps(at.s, _mm256_sub_ps(g1, g0)));
    return _mm256_blendv_ps(_mm256_blendv_ps(mid, set8(l.layer_g[size_t(l.nz - 1)]), at.above),
                            set8(l.layer_g[0]), at.below);
}
inline V8 layer_cum8(const CpuLevel& l, V8 z) {
    const LayerAt8 at = layer_at8(l, z);
    const SmallTable8 g(l.layer_g.data(), l.nz), cum(l.layer_cum.data(), l.nz);
    const V8 g0 = g(at.k), g1 = g(at.k1), c0 = cum(at.k);
    const V8 mid =
        _mm256_add_ps(c0, _mm256_mul_ps(at.s, _mm256_add_ps(g0, _mm256_mul_ps(_mm256_mul_ps(set8(0.5f), at.s),
                                                                              _mm256_sub_ps(g1, g0)))));
    const V8 lo = _mm256_mul_ps(set8(l.layer_g[0]), z),
             hi = _mm256_add_ps(
                 set8(l.layer_cum[size_t(l.nz - 1)]),
                 _mm256_mul_ps(set8(l.layer_g[size_t(l.nz - 1)]), _mm256_sub_ps(z, set8(float(l.nz - 1)))));
    return _mm256_blendv_ps(_mm256_blendv_ps(mid, hi, at.above), lo, at.below);
}
// A run's transmittance exponent (log2, at most 0): the integral of g over the run, za to zb in the
// table's coordinate over a length dt of ray, over the level's unit length.
inline V8 fog_run_log2(const CpuLevel& l, V8 za, V8 zb, V8 dt, float inv_unit) {
    const V8 dz = _mm256_sub_ps(zb, za);
    const V8 flat = _mm256_cmp_ps(_mm256_andnot_ps(set8(-0.0f), dz), set8(kFogFlatDz), _CMP_LT_OQ);
    const V8 at_mid = _mm256_mul_ps(layer_g8(l, _mm256_mul_ps(set8(0.5f), _mm256_add_ps(za, zb))), dt);
    const V8 spread =
        _mm256_mul_ps(_mm256_div_ps(_mm256_sub_ps(layer_cum8(l, zb), layer_cum8(l, za)), dz), dt);
    return _mm256_min_ps(_mm256_mul_ps(_mm256_blendv_ps(spread, at_mid, flat), set8(inv_unit)),
                         _mm256_setzero_ps());
}

// The lanes `fetch`: both levels' samples as read_sample makes them. Returns the lanes with a sample of
// some alpha.
inline unsigned fetch8(const CpuLevel& L0, const CpuLevel& L1, bool blend, V8 frac, bool lit,
                       const Cells8& c0, const Cells8& c1, const Bricks8& b0, const Bricks8& b1,
                       unsigned fetch, PacketTexels& tx) {
    V8 n0[3], n1[3];
    level_sample8(L0, c0, b0, fetch, lit, tx.at0, tx.col0, n0);
    if (blend) {
        level_sample8(L1, c1, b1, fetch, lit, tx.at1, tx.col1, n1);
    } else {
        _mm256_store_ps(tx.at1, _mm256_setzero_ps());
        for (float* c : {tx.col1.x, tx.col1.y, tx.col1.z}) _mm256_store_ps(c, _mm256_setzero_ps());
    }
    const V8 has = _mm256_or_ps(_mm256_cmp_ps(_mm256_load_ps(tx.at0), _mm256_setzero_ps(), _CMP_GT_OQ),
                                _mm256_cmp_ps(_mm256_load_ps(tx.at1), _mm256_setzero_ps(), _CMP_GT_OQ));
    if (lit) {
        float* dst[3] = {tx.nrm.x, tx.nrm.y, tx.nrm.z};
        for (int c = 0; c < 3; ++c) {
            V8 nt = n0[c];
            if (blend)  // glm::mix: a (1 - t) + b t
                nt = _mm256_add_ps(_mm256_mul_ps(nt, _mm256_sub_ps(set8(1.0f), frac)),
                                   _mm256_mul_ps(n1[c], frac));
            _mm256_store_ps(dst[c], _mm256_and_ps(has, nt));
        }
    }
    return fetch & bits_of(has);
}

struct PacketRays {
    Lanes3 dir;     // lanes outside the packet get a harmless (0, 0, 1)
    Lanes3 origin;  // the rays' origins: the eye, or (orthographic) each pixel's
    V8 dx, dy, dz, t_in, t_out;
    V8 ax, ay, az;           // the direction in texture space (A d)
    V8 ox, oy, oz;           // the origin in texture space
    unsigned hit = 0;        // lanes whose ray meets the tet: t_in < t_out, as tet_segment
    unsigned near_miss = 0;  // lanes that miss by a hair, which tet_segment may see otherwise
};
inline PacketRays packet_rays(const TetSetup& ts, glm::vec3 eye, const TileScratch& sc, size_t i0,
                              unsigned lanes) {
    PacketRays r;
    // The lanes' directions and limits, whole from the tile's arrays (lanes off: not read).
    const V8 on = mask_of(lanes);
    const __m256i load = _mm256_castps_si256(on);
    r.dx = _mm256_maskload_ps(sc.dir_x.data() + i0, load),
    r.dy = _mm256_maskload_ps(sc.dir_y.data() + i0, load);
    r.dz = _mm256_blendv_ps(set8(1.0f), _mm256_maskload_ps(sc.dir_z.data() + i0, load), on);
    _mm256_store_ps(r.dir.x, r.dx), _mm256_store_ps(r.dir.y, r.dy), _mm256_store_ps(r.dir.z, r.dz);
    // An orthographic view's origins: the eye plus each pixel's offset (lanes off: the eye).
    V8 offx = _mm256_setzero_ps(), offy = offx, offz = offx;
    if (sc.ortho)
        offx = _mm256_maskload_ps(sc.off_x.data() + i0, load),
        offy = _mm256_maskload_ps(sc.off_y.data() + i0, load),
        offz = _mm256_maskload_ps(sc.off_z.data() + i0, load);
    _mm256_store_ps(r.origin.x, _mm256_add_ps(set8(eye.x), offx));
    _mm256_store_ps(r.origin.y, _mm256_add_ps(set8(eye.y), offy));
    _mm256_store_ps(r.origin.z, _mm256_add_ps(set8(eye.z), offz));
    V8 miss = _mm256_setzero_ps();
    r.t_in = _mm256_setzero_ps(), r.t_out = _mm256_maskload_ps(sc.t_limit.data() + i0, load);
    for (size_t f = 0; f < 4; ++f) {
        const V8 den =
            _mm256_fmadd_ps(set8(ts.n[f].z), r.dz,
                            _mm256_fmadd_ps(set8(ts.n[f].y), r.dy, _mm256_mul_ps(set8(ts.n[f].x), r.dx)));
        // num - n . offset: each lane's ray from its own origin (as pixel_segment)
        V8 num = set8(ts.num[f]);
        if (sc.ortho) {
            num = _mm256_sub_ps(num, _mm256_fmadd_ps(set8(ts.n[f].z), offz,
                                                     _mm256_fmadd_ps(set8(ts.n[f].y), offy,
                                                                     _mm256_mul_ps(set8(ts.n[f].x), offx))));
            miss = _mm256_or_ps(miss, _mm256_and_ps(_mm256_cmp_ps(den, _mm256_setzero_ps(), _CMP_EQ_OQ),
                                                    _mm256_cmp_ps(num, _mm256_setzero_ps(), _CMP_LT_OQ)));
        }
        const V8 q = _mm256_div_ps(num, den);
        r.t_out = _mm256_blendv_ps(r.t_out, _mm256_min_ps(r.t_out, q),
                                   _mm256_cmp_ps(den, _mm256_setzero_ps(), _CMP_GT_OQ));
        r.t_in = _mm256_blendv_ps(r.t_in, _mm256_max_ps(r.t_in, q),
                                  _mm256_cmp_ps(den, _mm256_setzero_ps(), _CMP_LT_OQ));
        if (!sc.ortho && ts.num[f] < 0.0f)
            miss = _mm256_or_ps(miss, _mm256_cmp_ps(den, _mm256_setzero_ps(), _CMP_EQ_OQ));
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
    if (sc.ortho) {
        auto origin = [&](int c) {
            return _mm256_add_ps(
                set8(ts.eye_tex[c]),
                _mm256_fmadd_ps(set8(A[2][c]), offz,
                                _mm256_fmadd_ps(set8(A[1][c]), offy, _mm256_mul_ps(set8(A[0][c]), offx))));
        };
        r.ox = origin(0), r.oy = origin(1), r.oz = origin(2);
    } else {
        r.ox = set8(ts.eye_tex.x), r.oy = set8(ts.eye_tex.y), r.oz = set8(ts.eye_tex.z);
    }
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
inline PacketLevels packet_levels(const FrameInput& in, const TetSetup& ts, V8 t_mid, unsigned& active,
                                  unsigned& rejected) {
    const RenderSettings& s = in.settings;
    const int last = in.volume.level_count() - 1;
    alignas(32) float lods[8];
    if (s.mip_level >= 0) {
        _mm256_store_ps(lods, set8(float(std::min(s.mip_level, last))));
    } else {
        const V8 footprint =
            _mm256_mul_ps(in.camera.is_orthographic() ? set8(in.camera.pixel_size(0.0f))
                                                      : _mm256_mul_ps(t_mid, set8(in.camera.pixel_angle())),
                          set8(ts.lod_scale));
        const V8 pos = _mm256_cmp_ps(footprint, _mm256_setzero_ps(), _CMP_GT_OQ);
        V8 l = _mm256_add_ps(shading::fast_log2_8(_mm256_blendv_ps(set8(1.0f), footprint, pos)),
                             set8(s.lod_bias));
        // shading::finer_lod
        const V8 half_l =
            _mm256_min_ps(_mm256_max_ps(_mm256_mul_ps(set8(0.5f), l), _mm256_setzero_ps()), set8(1.0f));
        l = _mm256_and_ps(pos, _mm256_sub_ps(l, _mm256_mul_ps(set8(in.volume.finer_levels), half_l)));
        l = _mm256_min_ps(_mm256_max_ps(l, _mm256_setzero_ps()), set8(float(last)));
        if (!s.blend_levels)  // the nearest whole level (shading::segment_lod's one_level)
            l = _mm256_floor_ps(_mm256_add_ps(l, set8(0.5f)));
        _mm256_store_ps(lods, l);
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
        const float frac = shading::level_weight(lods[k] - float(pl.k0));
        const bool b = frac > 0.0f && pl.k0 < last;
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
inline Packet start_packet(const FrameInput& in, const VolumeCache& cache, const TetSetup& ts,
                           const TileScratch& sc, size_t i0, unsigned lanes) {
    Packet pk;
    pk.rays = packet_rays(ts, in.camera.eye, sc, i0, lanes);
    pk.active = pk.rays.hit, pk.rejected = pk.rays.near_miss;
    if (!pk.active) return pk;
    pk.t_mid = _mm256_mul_ps(set8(0.5f), _mm256_add_ps(pk.rays.t_in, pk.rays.t_out));
    pk.pl = packet_levels(in, ts, pk.t_mid, pk.active, pk.rejected);
    pk.L0 = &cache.levels[size_t(pk.pl.k0)];
    pk.L1 = &cache.levels[size_t(pk.pl.blend ? pk.pl.k0 + 1 : pk.pl.k0)];
    return pk;
}

// Each lane's smooth gradient of w at depth tm along its ray through tet ts (shading_frame's
// smooth_grad_w, shading::smooth_grad_w's operations in 8 lanes): what a packet's shading frames take
// for w, with the tet's gradients of u and v.
inline void smooth_grad_w8(const TetSetup& ts, const PacketRays& rays, V8 tm, Lanes3& gw) {
    const glm::vec3 gw_tet(ts.A[0].z, ts.A[1].z, ts.A[2].z);
    const Lanes3 &o = rays.origin, &d = rays.dir;
    const V8 q[3] = {
        _mm256_sub_ps(_mm256_fmadd_ps(tm, _mm256_load_ps(d.x), _mm256_load_ps(o.x)), set8(ts.x0.x)),
        _mm256_sub_ps(_mm256_fmadd_ps(tm, _mm256_load_ps(d.y), _mm256_load_ps(o.y)), set8(ts.x0.y)),
        _mm256_sub_ps(_mm256_fmadd_ps(tm, _mm256_load_ps(d.z), _mm256_load_ps(o.z)), set8(ts.x0.z))};
    V8 l[3];  // B (pos - x0), B column-major as glm's
    for (int r = 0; r < 3; ++r)
        l[r] =
            _mm256_fmadd_ps(set8(ts.B[2][r]), q[2],
                            _mm256_fmadd_ps(set8(ts.B[1][r]), q[1], _mm256_mul_ps(set8(ts.B[0][r]), q[0])));
    const V8 l0 = _mm256_sub_ps(_mm256_sub_ps(_mm256_sub_ps(set8(1.0f), l[0]), l[1]), l[2]);
    V8 nv[3];
    for (int c = 0; c < 3; ++c)
        nv[c] = _mm256_fmadd_ps(
            l[2], set8(ts.vn[3][c]),
            _mm256_fmadd_ps(l[1], set8(ts.vn[2][c]),
                            _mm256_fmadd_ps(l[0], set8(ts.vn[1][c]), _mm256_mul_ps(l0, set8(ts.vn[0][c])))));
    const V8 len = _mm256_sqrt_ps(
        _mm256_fmadd_ps(nv[2], nv[2], _mm256_fmadd_ps(nv[1], nv[1], _mm256_mul_ps(nv[0], nv[0]))));
    const V8 some = _mm256_cmp_ps(len, _mm256_setzero_ps(), _CMP_GT_OQ);
    const V8 k = _mm256_div_ps(set8(ts.grad_w), _mm256_blendv_ps(set8(1.0f), len, some));
    _mm256_store_ps(gw.x, _mm256_blendv_ps(set8(gw_tet.x), _mm256_mul_ps(k, nv[0]), some));
    _mm256_store_ps(gw.y, _mm256_blendv_ps(set8(gw_tet.y), _mm256_mul_ps(k, nv[1]), some));
    _mm256_store_ps(gw.z, _mm256_blendv_ps(set8(gw_tet.z), _mm256_mul_ps(k, nv[2]), some));
}

// As march_segment's box test, for the union of the active lanes' segments (their ends, widened by
// what the rounding of `steps` steps may move a sample): false when it holds only empty bricks, or
// (`dense`, opaque mode's search) no dense cell.
inline bool packet_may_hold(const Packet& pk, const TetSetup& ts, int steps, bool dense) {
    if (!dense && !has_empty_bricks(*pk.L0) && !(pk.pl.blend && has_empty_bricks(*pk.L1))) return true;
    alignas(32) float q[2][3][8];
    const V8 ends[2] = {pk.rays.t_in, pk.rays.t_out};
    for (int e = 0; e < 2; ++e) {
        _mm256_store_ps(q[e][0], _mm256_fmadd_ps(ends[e], pk.rays.ax, pk.rays.ox));
        _mm256_store_ps(q[e][1], _mm256_fmadd_ps(ends[e], pk.rays.ay, pk.rays.oy));
        _mm256_store_ps(q[e][2], _mm256_fmadd_ps(ends[e], pk.rays.az, pk.rays.oz));
    }
    // The box of the active lanes' ends, in 8 lanes (others take the first active lane's ends), then
    // across the lanes.
    const __m256i first = _mm256_set1_epi32(__builtin_ctz(pk.active));
    const V8 on = mask_of(pk.active), abs_mask = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
    glm::vec3 lo, hi, reach;
    for (int c = 0; c < 3; ++c) {
        V8 a = _mm256_load_ps(q[0][c]), b = _mm256_load_ps(q[1][c]);
        a = _mm256_blendv_ps(_mm256_permutevar8x32_ps(a, first), a, on);
        b = _mm256_blendv_ps(_mm256_permutevar8x32_ps(b, first), b, on);
        lo[c] = min_across8(_mm256_min_ps(a, b)), hi[c] = max_across8(_mm256_max_ps(a, b));
        reach[c] = max_across8(_mm256_max_ps(_mm256_and_ps(a, abs_mask), _mm256_and_ps(b, abs_mask)));
    }
    const glm::vec3 pad = (reach + 1.0f) * (float(steps + 8) * 4.8e-7f);
    return dense ? levels_maybe_dense(*pk.L0, *pk.L1, pk.pl.blend, lo - pad, hi + pad)
                 : levels_maybe_occupied(*pk.L0, *pk.L1, pk.pl.blend, lo - pad, hi + pad);
}

}  // namespace
}  // namespace meso::cpu
#endif
