// The CPU renderer's 8-lane (AVX2) building blocks: lane masks, the bricks of 8 sample points, the
// trilinear alpha8 and dense-cell look-ups of 8 points, and Blinn-Phong for 8 samples (shade8).
// Only with MESO_SIMD8; builds without AVX2 march one pixel at a time.
#pragma once
#include "render/cpu/march.h"

#if defined(MESO_SIMD8)
namespace meso::cpu {
// (Internal linkage, as when these lived in one file: each marching file inlines what it calls, as the
// compiler chose when all of it was one translation unit.)
namespace {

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

// The brick kinds of 8 sample points on one level (brick_at on 8 lanes, from their cells: cells8): bit
// k of `layered` / `empty` is lane k's.
struct Bricks8 {
    unsigned layered = 0, empty = 0;
};
// Lanes a packet does not use may hold any coordinate (a ray nearly parallel to a face divides by almost
// nothing): NaN and huge values become 2^20, so that every lane's texel index stays inside the level
// (min and max return their second operand where the first is NaN; w is clamped to the layers anyway).
inline __m256 finite_coordinate(__m256 u) {
    return _mm256_max_ps(_mm256_min_ps(u, _mm256_set1_ps(1048576.0f)), _mm256_set1_ps(-1048576.0f));
}

// Voxel coordinate of the cell's lower corner along a wrapping axis of n voxels, and (t) the weight of
// its upper neighbour (as trilinear_cell).
inline __m256i wrapped_corner8(const float* q, int n, __m256* t = nullptr) {
    const __m256 u = finite_coordinate(_mm256_load_ps(q));
    const __m256 x = _mm256_sub_ps(
        _mm256_mul_ps(_mm256_sub_ps(u, _mm256_floor_ps(u)), _mm256_set1_ps(float(n))), _mm256_set1_ps(0.5f));
    const __m256 fx = _mm256_floor_ps(x);
    if (t) *t = _mm256_sub_ps(x, fx);
    __m256i i = _mm256_cvttps_epi32(fx);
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

// trilinear_cell of 8 points in 8 lanes, the same arithmetic: each lane's lower corner (its voxel, and
// its index into the level: level_fits_lanes says the level's indices fit 32 bits), the offsets to its
// upper neighbours (wrapping applied; zero along w at the last layer), the weights, and the layers it
// lies between (layer_cell: iz, iz1 and tz).
struct Cells8 {
    alignas(32) int32_t ix[8], iy[8], iz[8], iz1[8];
    alignas(32) int32_t i000[8], dx1[8], dy[8], dz[8];
    alignas(32) float tx[8], ty[8], tz[8];
};
inline bool level_fits_lanes(const CpuLevel& l) {
    return l.voxel_count() < size_t(1) << 31;
}
// The corners, weights and layers alone (what bricks8 and layer8 read)...
inline void corners8(const CpuLevel& l, const float* px, const float* py, const float* pz, Cells8& c) {
    __m256 tx, ty;
    const __m256i ix = wrapped_corner8(px, l.nx, &tx), iy = wrapped_corner8(py, l.ny, &ty);
    const __m256 z = clamped_z8(pz, l.nz), fz = _mm256_floor_ps(z);
    const __m256i iz = _mm256_cvttps_epi32(fz), one = _mm256_set1_epi32(1);
    _mm256_store_ps(c.tx, tx), _mm256_store_ps(c.ty, ty), _mm256_store_ps(c.tz, _mm256_sub_ps(z, fz));
    auto store = [](int32_t* to, __m256i v) { _mm256_store_si256(reinterpret_cast<__m256i*>(to), v); };
    store(c.ix, ix), store(c.iy, iy), store(c.iz, iz);
    const __m256i dz1 =
        _mm256_andnot_si256(_mm256_cmpgt_epi32(_mm256_add_epi32(iz, one), _mm256_set1_epi32(l.nz - 1)), one);
    store(c.iz1, _mm256_add_epi32(iz, dz1));
}
// ...then the corners' index into the level and the offsets to their upper neighbours (what the texel
// words are read by).
inline void cell_offsets8(const CpuLevel& l, Cells8& c) {
    auto load = [](const int32_t* from) { return _mm256_load_si256(reinterpret_cast<const __m256i*>(from)); };
    auto store = [](int32_t* to, __m256i v) { _mm256_store_si256(reinterpret_cast<__m256i*>(to), v); };
    const __m256i ix = load(c.ix), iy = load(c.iy), iz = load(c.iz), one = _mm256_set1_epi32(1);
    const __m256i nx = _mm256_set1_epi32(l.nx), ny = _mm256_set1_epi32(l.ny);
    store(c.i000,
          _mm256_add_epi32(_mm256_mullo_epi32(_mm256_add_epi32(_mm256_mullo_epi32(iz, ny), iy), nx), ix));
    // Upper neighbours: +1, or back to 0 from the last voxel of a wrapping axis; w stays on the last layer.
    const __m256i dx1 =
        _mm256_sub_epi32(one, _mm256_and_si256(_mm256_cmpeq_epi32(ix, _mm256_sub_epi32(nx, one)), nx));
    const __m256i dy1 =
        _mm256_sub_epi32(one, _mm256_and_si256(_mm256_cmpeq_epi32(iy, _mm256_sub_epi32(ny, one)), ny));
    const __m256i dz1 = _mm256_sub_epi32(load(c.iz1), iz);
    store(c.dx1, dx1), store(c.dy, _mm256_mullo_epi32(dy1, nx));
    store(c.dz, _mm256_mullo_epi32(dz1, _mm256_mullo_epi32(nx, ny)));
}
inline void cells8(const CpuLevel& l, const float* px, const float* py, const float* pz, Cells8& c) {
    corners8(l, px, py, pz, c);
    cell_offsets8(l, c);
}

// The bricks the 8 cells' lower corners lie in (brick_at's arithmetic, from the cells).
inline void bricks8(const CpuLevel& l, const Cells8& c, Bricks8& out) {
    auto load = [](const int32_t* from) { return _mm256_load_si256(reinterpret_cast<const __m256i*>(from)); };
    const __m256i b = _mm256_add_epi32(
        _mm256_mullo_epi32(_mm256_add_epi32(_mm256_mullo_epi32(_mm256_srai_epi32(load(c.iz), kBrickShift),
                                                               _mm256_set1_epi32(l.by)),
                                            _mm256_srai_epi32(load(c.iy), kBrickShift)),
                           _mm256_set1_epi32(l.bx)),
        _mm256_srai_epi32(load(c.ix), kBrickShift));
    const __m256i kind =
        _mm256_and_si256(_mm256_i32gather_epi32(reinterpret_cast<const int*>(l.occupied.data()), b, 1),
                         _mm256_set1_epi32(0xff));
    out.layered = unsigned(
        _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(kind, _mm256_set1_epi32(kBrickLayered)))));
    out.empty = unsigned(
        _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(kind, _mm256_set1_epi32(kBrickEmpty)))));
}

// The 8x8 transpose: rows r[k] (lane k's 8 values) into columns (value j of the 8 lanes).
inline void transpose8(__m256 r[8]) {
    const __m256 t0 = _mm256_unpacklo_ps(r[0], r[1]), t1 = _mm256_unpackhi_ps(r[0], r[1]),
                 t2 = _mm256_unpacklo_ps(r[2], r[3]), t3 = _mm256_unpackhi_ps(r[2], r[3]),
                 t4 = _mm256_unpacklo_ps(r[4], r[5]), t5 = _mm256_unpackhi_ps(r[4], r[5]),
                 t6 = _mm256_unpacklo_ps(r[6], r[7]), t7 = _mm256_unpackhi_ps(r[6], r[7]);
    const __m256 s0 = _mm256_shuffle_ps(t0, t2, 0x44), s1 = _mm256_shuffle_ps(t0, t2, 0xee),
                 s2 = _mm256_shuffle_ps(t1, t3, 0x44), s3 = _mm256_shuffle_ps(t1, t3, 0xee),
                 s4 = _mm256_shuffle_ps(t4, t6, 0x44), s5 = _mm256_shuffle_ps(t4, t6, 0xee),
                 s6 = _mm256_shuffle_ps(t5, t7, 0x44), s7 = _mm256_shuffle_ps(t5, t7, 0xee);
    r[0] = _mm256_permute2f128_ps(s0, s4, 0x20), r[1] = _mm256_permute2f128_ps(s1, s5, 0x20);
    r[2] = _mm256_permute2f128_ps(s2, s6, 0x20), r[3] = _mm256_permute2f128_ps(s3, s7, 0x20);
    r[4] = _mm256_permute2f128_ps(s0, s4, 0x31), r[5] = _mm256_permute2f128_ps(s1, s5, 0x31);
    r[6] = _mm256_permute2f128_ps(s2, s6, 0x31), r[7] = _mm256_permute2f128_ps(s3, s7, 0x31);
}

// One level's texel8 sample of 8 points in the lanes `lanes` (zero elsewhere): each lane's cell by
// trilinear_bytes8, as the one-pixel march reads it, then the bytes transposed into lanes and scaled as
// texel8_rgba and texel8_normal: colour, alpha, normal. `live_only`: cells with no alpha at any corner
// read as zero (a march's samples); else every lane's words are read (a surface's colour).
struct Texels8 {
    __m256 rgb[3], a, n[3];
};
inline void texels8(const CpuLevel& l, const Cells8& c, unsigned lanes, Texels8& out, bool live_only = true) {
    if (live_only) {  // lanes whose cell has no alpha at any corner read nothing (live_cells), as the
                      // one-pixel march
        const __m256i i = _mm256_load_si256(reinterpret_cast<const __m256i*>(c.i000));
        const __m256i words = _mm256_mask_i32gather_epi32(
            _mm256_setzero_si256(), reinterpret_cast<const int*>(l.live_cells.data()),
            _mm256_srli_epi32(i, 5), _mm256_castps_si256(mask_of(lanes)), 4);
        const __m256i bit = _mm256_and_si256(
            _mm256_srlv_epi32(words, _mm256_and_si256(i, _mm256_set1_epi32(31))), _mm256_set1_epi32(1));
        lanes &= bits_of(_mm256_castsi256_ps(_mm256_cmpeq_epi32(bit, _mm256_set1_epi32(1))));
    }
    __m256 r[8];
    const uint64_t* base = l.texel8.data();
    for (int k = 0; k < 8; ++k)
        r[k] = ((lanes >> k) & 1u)
                   ? trilinear_bytes8(base + c.i000[k], c.dx1[k], c.dy[k], c.dz[k], c.tx[k], c.ty[k], c.tz[k])
                   : _mm256_setzero_ps();
    transpose8(r);
    const __m256 k8 = _mm256_set1_ps(kColour8), kn = _mm256_set1_ps(kNormal8), mid = _mm256_set1_ps(128.0f);
    const __m256 on = mask_of(lanes);
    for (int j = 0; j < 3; ++j) {
        out.rgb[j] = _mm256_mul_ps(r[j], k8);
        out.n[j] = _mm256_and_ps(on, _mm256_mul_ps(_mm256_sub_ps(r[4 + j], mid), kn));
    }
    out.a = _mm256_mul_ps(_mm256_add_ps(r[3], _mm256_mul_ps(_mm256_set1_ps(256.0f), r[7])),
                          _mm256_set1_ps(kAlpha16));
}

// One tap of ShadowMap::visibility's filter in 8 lanes (ShadowView::texel_at), from each lane's texel's
// four fields (opaque, record, start, inv_spacing; shadow_texels8 reads them): open at t_open, the
// medium's optical depth at t, weighted by w into open and tau; the layers by gathers.
inline void shadow_tap_fields8(const ShadowView& v, __m256 opaque, __m256 record, __m256 start,
                               __m256 inv_spacing, __m256 t_open, __m256 t, __m256 w, __m256& open,
                               __m256& tau) {
    const int L = v.layers;
    const __m256 o = _mm256_and_ps(_mm256_cmp_ps(t_open, opaque, _CMP_LE_OQ), _mm256_set1_ps(1.0f));
    open = _mm256_fmadd_ps(w, o, open);
    if (L == 0 || v.layer_data.empty()) return;
    const __m256i rec = _mm256_castps_si256(record);
    const __m256 has = _mm256_and_ps(_mm256_castsi256_ps(_mm256_cmpgt_epi32(rec, _mm256_set1_epi32(-1))),
                                     _mm256_cmp_ps(o, _mm256_setzero_ps(), _CMP_GT_OQ));
    if (_mm256_movemask_ps(has) == 0) return;
    const __m256i r = _mm256_and_si256(rec, _mm256_castps_si256(has));  // 0 where masked off
    const __m256 r0 = _mm256_and_ps(has, start), r1 = _mm256_and_ps(has, inv_spacing);
    const __m256 f = _mm256_mul_ps(_mm256_sub_ps(t, r0), r1);
    const __m256 past = _mm256_cmp_ps(f, _mm256_set1_ps(float(L - 1)), _CMP_GE_OQ);
    const __m256 inside = _mm256_and_ps(has, _mm256_cmp_ps(f, _mm256_setzero_ps(), _CMP_GT_OQ));
    const __m256 fc = _mm256_min_ps(_mm256_max_ps(f, _mm256_setzero_ps()), _mm256_set1_ps(float(L - 1)));
    __m256i l = _mm256_cvttps_epi32(_mm256_floor_ps(fc));
    l = _mm256_min_epi32(l, _mm256_set1_epi32(L - 2));
    const __m256 lf = _mm256_sub_ps(fc, _mm256_cvtepi32_ps(l));
    const __m256i at = _mm256_add_epi32(r, l);
    const float* layers = v.layer_data.data();
    // Each lane's two layers l, l + 1 are adjacent: one 8-byte read a lane (two 4-lane gathers of
    // pairs), then the pairs split into a and b.
    const __m256i m = _mm256_castps_si256(inside);
    const long long* pairs = reinterpret_cast<const long long*>(layers);
    const __m256 p0 = _mm256_castsi256_ps(
                     _mm256_mask_i32gather_epi64(_mm256_setzero_si256(), pairs, _mm256_castsi256_si128(at),
                                                 _mm256_cvtepi32_epi64(_mm256_castsi256_si128(m)), 4)),
                 p1 = _mm256_castsi256_ps(_mm256_mask_i32gather_epi64(
                     _mm256_setzero_si256(), pairs, _mm256_extracti128_si256(at, 1),
                     _mm256_cvtepi32_epi64(_mm256_extracti128_si256(m, 1)), 4));
    // p0 = a0 b0 a1 b1 | a2 b2 a3 b3, p1 = a4 b4 a5 b5 | a6 b6 a7 b7
    const __m256 a = _mm256_castpd_ps(_mm256_permute4x64_pd(
                     _mm256_castps_pd(_mm256_shuffle_ps(p0, p1, _MM_SHUFFLE(2, 0, 2, 0))),
                     _MM_SHUFFLE(3, 1, 2, 0))),
                 b = _mm256_castpd_ps(_mm256_permute4x64_pd(
                     _mm256_castps_pd(_mm256_shuffle_ps(p0, p1, _MM_SHUFFLE(3, 1, 3, 1))),
                     _MM_SHUFFLE(3, 1, 2, 0)));
    // past the last layer lf is 1 (l = L - 2): b, the last layer, as texel_at gives.
    const __m256 d = _mm256_blendv_ps(_mm256_fmadd_ps(lf, _mm256_sub_ps(b, a), a), b, past);
    tau = _mm256_fmadd_ps(_mm256_mul_ps(w, o), _mm256_and_ps(inside, d), tau);
}

// Each lane's texel (xi, yi) of the view as an offset in floats into its texels (4 a texel).
inline void texel_offsets8(const ShadowView& v, __m256i xi, __m256i yi, int* kk) {
    static_assert(sizeof(ShadowTexel) == 16);
    const __m256i k =
        _mm256_slli_epi32(_mm256_add_epi32(_mm256_mullo_epi32(yi, _mm256_set1_epi32(v.camera.width)), xi), 2);
    _mm256_store_si256(reinterpret_cast<__m256i*>(kk), k);
}

// Texel (xi, yi) of each lane (in the view): its 16-byte texel one load a lane, the four fields
// transposed into lanes (cheaper than four gathers of the same cache lines); then its tap.
inline void shadow_tap8(const ShadowView& v, __m256i xi, __m256i yi, __m256 t_open, __m256 t, __m256 w,
                        __m256& open, __m256& tau) {
    const float* base = reinterpret_cast<const float*>(v.texels.data());
    alignas(32) int kk[8];
    texel_offsets8(v, xi, yi, kk);
    __m128 q0 = _mm_loadu_ps(base + kk[0]), q1 = _mm_loadu_ps(base + kk[1]), q2 = _mm_loadu_ps(base + kk[2]),
           q3 = _mm_loadu_ps(base + kk[3]), q4 = _mm_loadu_ps(base + kk[4]), q5 = _mm_loadu_ps(base + kk[5]),
           q6 = _mm_loadu_ps(base + kk[6]), q7 = _mm_loadu_ps(base + kk[7]);
    _MM_TRANSPOSE4_PS(q0, q1, q2, q3);
    _MM_TRANSPOSE4_PS(q4, q5, q6, q7);
    shadow_tap_fields8(v, _mm256_set_m128(q4, q0), _mm256_set_m128(q5, q1), _mm256_set_m128(q6, q2),
                       _mm256_set_m128(q7, q3), t_open, t, w, open, tau);
}
// Texels (xi, yi) and (xi + 1, yi) of each lane, one 32-byte load a lane, transposed 8 x 8; their taps
// weighted w0 and w1.
inline void shadow_tap_pair8(const ShadowView& v, __m256i xi, __m256i yi, __m256 t_open, __m256 t, __m256 w0,
                             __m256 w1, __m256& open, __m256& tau) {
    const float* base = reinterpret_cast<const float*>(v.texels.data());
    alignas(32) int kk[8];
    texel_offsets8(v, xi, yi, kk);
    __m256 r[8];
    for (int j = 0; j < 8; ++j) r[j] = _mm256_loadu_ps(base + kk[j]);
    transpose8(r);
    shadow_tap_fields8(v, r[0], r[1], r[2], r[3], t_open, t, w0, open, tau);
    shadow_tap_fields8(v, r[4], r[5], r[6], r[7], t_open, t, w1, open, tau);
}

// project() onto an orthographic view in 8 lanes: pixel coordinates x, y and depth t.
inline void project_ortho8(const Camera& c, __m256 px, __m256 py, __m256 pz, __m256& x, __m256& y,
                           __m256& t) {
    const float W = float(c.width), H = float(c.height);
    const float sx = 0.5f * W / (c.aspect * 0.5f * c.ortho_height), sy = 0.5f * H / (0.5f * c.ortho_height);
    const glm::vec3 e = c.eye;
    const __m256 qx = _mm256_sub_ps(px, _mm256_set1_ps(e.x)), qy = _mm256_sub_ps(py, _mm256_set1_ps(e.y)),
                 qz = _mm256_sub_ps(pz, _mm256_set1_ps(e.z));
    auto dot8 = [&](glm::vec3 a) {
        return _mm256_fmadd_ps(
            qz, _mm256_set1_ps(a.z),
            _mm256_fmadd_ps(qy, _mm256_set1_ps(a.y), _mm256_mul_ps(qx, _mm256_set1_ps(a.x))));
    };
    x = _mm256_fmadd_ps(dot8(c.r), _mm256_set1_ps(sx), _mm256_set1_ps(0.5f * W - 0.5f));
    y = _mm256_fnmadd_ps(dot8(c.u), _mm256_set1_ps(sy), _mm256_set1_ps(0.5f * H - 0.5f));
    t = dot8(c.f);
}

// The end of ShadowMap::visibility: open x exp(-tau / open), 0 where nothing is open.
inline __m256 shadow_result8(__m256 open, __m256 tau) {
    const __m256 onef = _mm256_set1_ps(1.0f);
    const __m256 some = _mm256_cmp_ps(open, _mm256_setzero_ps(), _CMP_GT_OQ);
    const __m256 mean = _mm256_div_ps(tau, _mm256_blendv_ps(onef, open, some));
    const __m256 e2 = shading::fast_exp2_8(_mm256_mul_ps(_mm256_set1_ps(-1.44269504f), mean));
    return _mm256_and_ps(some, _mm256_mul_ps(open, e2));
}

// Whether the 8-lane look-ups below can read map m: one orthographic view (a directional light's).
inline bool map_is_one_ortho_view(const ShadowMap& m) {
    return m.views.size() == 1 && m.views[0].camera.is_orthographic();
}

// ShadowMap::visibility of 8 samples in a medium (bilinear, no slope bias) on an orthographic view (a
// directional light's map), the same operations in 8 lanes; false where the map is not one
// orthographic view (the caller goes lane by lane).
inline bool medium_visibility8(const ShadowMap& m, __m256 px, __m256 py, __m256 pz, __m256& out) {
    if (!map_is_one_ortho_view(m)) return false;
    const ShadowView& v = m.views[0];
    const Camera& c = v.camera;
    __m256 x, y, t;
    project_ortho8(c, px, py, pz, x, y, t);
    const __m256 t_open = _mm256_sub_ps(t, _mm256_set1_ps(c.ortho_height / float(c.height) * m.bias));
    const __m256 big = _mm256_set1_ps(1e6f);
    const __m256 xc = _mm256_min_ps(_mm256_max_ps(x, _mm256_sub_ps(_mm256_setzero_ps(), big)), big),
                 yc = _mm256_min_ps(_mm256_max_ps(y, _mm256_sub_ps(_mm256_setzero_ps(), big)), big);
    const __m256 fx0 = _mm256_floor_ps(xc), fy0 = _mm256_floor_ps(yc);
    const __m256 fx = _mm256_sub_ps(xc, fx0), fy = _mm256_sub_ps(yc, fy0);
    const __m256i x0 = _mm256_cvttps_epi32(fx0), y0 = _mm256_cvttps_epi32(fy0);
    const __m256i one = _mm256_set1_epi32(1), zero = _mm256_setzero_si256();
    const __m256i wmax = _mm256_set1_epi32(c.width - 1), hmax = _mm256_set1_epi32(c.height - 1);
    auto clampi = [&](__m256i i, __m256i hi) { return _mm256_min_epi32(_mm256_max_epi32(i, zero), hi); };
    const __m256i xa = clampi(x0, wmax), xb = clampi(_mm256_add_epi32(x0, one), wmax);
    const __m256i ya = clampi(y0, hmax), yb = clampi(_mm256_add_epi32(y0, one), hmax);
    __m256 open = _mm256_setzero_ps(), tau = _mm256_setzero_ps();
    const __m256 onef = _mm256_set1_ps(1.0f);
    const __m256 gx = _mm256_sub_ps(onef, fx), gy = _mm256_sub_ps(onef, fy);
    const __m256i apart = _mm256_sub_epi32(xb, xa);                    // 1 unless clamped at the view's edge
    if (_mm256_movemask_epi8(_mm256_cmpeq_epi32(apart, one)) == -1) {  // each row's two texels adjacent
        shadow_tap_pair8(v, xa, ya, t_open, t, _mm256_mul_ps(gx, gy), _mm256_mul_ps(fx, gy), open, tau);
        shadow_tap_pair8(v, xa, yb, t_open, t, _mm256_mul_ps(gx, fy), _mm256_mul_ps(fx, fy), open, tau);
    } else {
        shadow_tap8(v, xa, ya, t_open, t, _mm256_mul_ps(gx, gy), open, tau);
        shadow_tap8(v, xb, ya, t_open, t, _mm256_mul_ps(fx, gy), open, tau);
        shadow_tap8(v, xa, yb, t_open, t, _mm256_mul_ps(gx, fy), open, tau);
        shadow_tap8(v, xb, yb, t_open, t, _mm256_mul_ps(fx, fy), open, tau);
    }
    out = shadow_result8(open, tau);
    return true;
}

// ShadowMap::visibility of 8 points of surfaces (normals nx, ny, nz, any length, zero: none) lit by a
// directional light (unit to_light) whose map is one orthographic view: the 3 x 3 B-spline filter,
// the slope-scaled bias and each tap at the surface's own plane, the same operations in 8 lanes.
// False where the map is not one orthographic view.
inline bool surface_visibility8(const ShadowMap& m, glm::vec3 to_light, __m256 px, __m256 py, __m256 pz,
                                __m256 nx, __m256 ny, __m256 nz, __m256& out) {
    if (!map_is_one_ortho_view(m)) return false;
    const ShadowView& v = m.views[0];
    const Camera& c = v.camera;
    __m256 x, y, t;
    project_ortho8(c, px, py, pz, x, y, t);
    const __m256 zero = _mm256_setzero_ps(), onef = _mm256_set1_ps(1.0f), tenth = _mm256_set1_ps(0.1f);
    const float texel = c.ortho_height / float(c.height);
    // The slope: normalize(n), cs = clamp(|n . l|, 0.1, 1), bias + slope_bias sqrt(1 - cs^2) / cs; the
    // plane's depth per texel across, gx and gy, from n . f clamped away from 0 by 0.1.
    const __m256 l2 = _mm256_fmadd_ps(nz, nz, _mm256_fmadd_ps(ny, ny, _mm256_mul_ps(nx, nx)));
    const __m256 has = _mm256_cmp_ps(l2, zero, _CMP_GT_OQ);
    const __m256 inv = _mm256_div_ps(onef, _mm256_sqrt_ps(_mm256_blendv_ps(onef, l2, has)));
    const __m256 ux = _mm256_mul_ps(nx, inv), uy = _mm256_mul_ps(ny, inv), uz = _mm256_mul_ps(nz, inv);
    auto dot8 = [&](glm::vec3 a) {
        return _mm256_fmadd_ps(
            uz, _mm256_set1_ps(a.z),
            _mm256_fmadd_ps(uy, _mm256_set1_ps(a.y), _mm256_mul_ps(ux, _mm256_set1_ps(a.x))));
    };
    const __m256 abs_mask = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
    const __m256 cs = _mm256_min_ps(_mm256_max_ps(_mm256_and_ps(dot8(to_light), abs_mask), tenth), onef);
    const __m256 slope =
        _mm256_div_ps(_mm256_sqrt_ps(_mm256_max_ps(_mm256_fnmadd_ps(cs, cs, onef), zero)), cs);
    const __m256 b = _mm256_add_ps(_mm256_set1_ps(m.bias),
                                   _mm256_and_ps(has, _mm256_mul_ps(_mm256_set1_ps(m.slope_bias), slope)));
    __m256 nf = dot8(c.f);
    nf = _mm256_blendv_ps(_mm256_min_ps(nf, _mm256_set1_ps(-0.1f)), _mm256_max_ps(nf, tenth),
                          _mm256_cmp_ps(nf, zero, _CMP_GE_OQ));
    const __m256 k = _mm256_div_ps(_mm256_set1_ps(texel), nf);
    const __m256 gx = _mm256_and_ps(has, _mm256_mul_ps(_mm256_sub_ps(zero, k), dot8(c.r))),
                 gy = _mm256_and_ps(has, _mm256_mul_ps(k, dot8(c.u)));
    const __m256 t_open = _mm256_fnmadd_ps(_mm256_set1_ps(texel), b, t);
    // Far outside the view (or not a number): 1, as the scalar look-up.
    const __m256 big = _mm256_set1_ps(1e6f);
    const __m256 inside = _mm256_and_ps(_mm256_cmp_ps(_mm256_and_ps(x, abs_mask), big, _CMP_LE_OQ),
                                        _mm256_cmp_ps(_mm256_and_ps(y, abs_mask), big, _CMP_LE_OQ));
    const __m256 xs = _mm256_and_ps(inside, x), ys = _mm256_and_ps(inside, y);
    const __m256 fxc = _mm256_floor_ps(_mm256_add_ps(xs, _mm256_set1_ps(0.5f))),
                 fyc = _mm256_floor_ps(_mm256_add_ps(ys, _mm256_set1_ps(0.5f)));
    const __m256 dx = _mm256_sub_ps(xs, fxc), dy = _mm256_sub_ps(ys, fyc);
    const __m256 half = _mm256_set1_ps(0.5f), three4 = _mm256_set1_ps(0.75f);
    auto sq = [](__m256 a) { return _mm256_mul_ps(a, a); };
    const __m256 wx[3] = {_mm256_mul_ps(half, sq(_mm256_sub_ps(half, dx))), _mm256_fnmadd_ps(dx, dx, three4),
                          _mm256_mul_ps(half, sq(_mm256_add_ps(half, dx)))};
    const __m256 wy[3] = {_mm256_mul_ps(half, sq(_mm256_sub_ps(half, dy))), _mm256_fnmadd_ps(dy, dy, three4),
                          _mm256_mul_ps(half, sq(_mm256_add_ps(half, dy)))};
    const __m256i xc = _mm256_cvttps_epi32(fxc), yc = _mm256_cvttps_epi32(fyc);
    const __m256i zi = _mm256_setzero_si256(), wmax = _mm256_set1_epi32(c.width - 1),
                  hmax = _mm256_set1_epi32(c.height - 1);
    __m256i xi[3], yi[3];
    __m256 dtx[3], dty[3];
    for (int i = 0; i < 3; ++i) {
        const __m256i o = _mm256_set1_epi32(i - 1);
        xi[i] = _mm256_min_epi32(_mm256_max_epi32(_mm256_add_epi32(xc, o), zi), wmax);
        yi[i] = _mm256_min_epi32(_mm256_max_epi32(_mm256_add_epi32(yc, o), zi), hmax);
        const __m256 of = _mm256_set1_ps(float(i - 1));
        dtx[i] = _mm256_mul_ps(_mm256_sub_ps(of, dx), gx), dty[i] = _mm256_mul_ps(_mm256_sub_ps(of, dy), gy);
    }
    __m256 open = zero, tau = zero;
    for (int j = 0; j < 3; ++j)
        for (int i = 0; i < 3; ++i) {
            const __m256 dt = _mm256_add_ps(dtx[i], dty[j]);
            shadow_tap8(v, xi[i], yi[j], _mm256_add_ps(t_open, dt), _mm256_add_ps(t, dt),
                        _mm256_mul_ps(wx[i], wy[j]), open, tau);
        }
    out = _mm256_blendv_ps(onef, shadow_result8(open, tau), inside);
    return true;
}

// shade8's result for 8 samples without orientation under directional lights only, whose maps
// medium_visibility8 reads (false otherwise: the caller shades them with shade8): the ambient plus each
// light times its visibility, in shade8's order, times the premultiplied albedo (no specular).
// `given`: each light's visibility already (the caller's), instead of the look-ups.
inline bool shade_unoriented8(const shading::ShadeParams& s, const shading::LightShadows& shadows, __m256 px,
                              __m256 py, __m256 pz, const __m256* premul, __m256* out,
                              const __m256* given = nullptr) {
    __m256 d[3] = {_mm256_set1_ps(s.ambient.x), _mm256_set1_ps(s.ambient.y), _mm256_set1_ps(s.ambient.z)};
    for (int li = 0; li < s.light_count; ++li) {
        if (s.lights[li].type > 0.5f) return false;
        __m256 v = _mm256_set1_ps(1.0f);
        if (shadows.map[li] && given)
            v = given[li];
        else if (shadows.map[li] && !medium_visibility8(*shadows.map[li], px, py, pz, v))
            return false;
        const glm::vec3 c = s.lights[li].colour;
        d[0] = _mm256_add_ps(d[0], _mm256_mul_ps(_mm256_set1_ps(c.x), v));
        d[1] = _mm256_add_ps(d[1], _mm256_mul_ps(_mm256_set1_ps(c.y), v));
        d[2] = _mm256_add_ps(d[2], _mm256_mul_ps(_mm256_set1_ps(c.z), v));
    }
    for (int c = 0; c < 3; ++c) out[c] = _mm256_mul_ps(premul[c], d[c]);
    return true;
}

// shade for 8 samples of a batch (texture normals nt, depths t along the ray), lane by lane the same
// operations as shading::object_normal and shading::shade_sample (SharedShading.ShadeEight...).
// Each lane has its own gradient of w (`gw`), ray origin and direction (`origin`, `dir`): the 8 samples
// may be along one ray or across 8 pixels.
inline void shade8(const shading::ShadeParams& s, glm::vec3 frame_gu, glm::vec3 frame_gv,
                   const Lanes3& gw_lanes, const Lanes3& premul, const float* a, const Lanes3& nt,
                   const float* t, const Lanes3& origin, const Lanes3& dir, Lanes3& out,
                   const shading::LightShadows& shadows, bool surface, const __m256* given = nullptr) {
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
    // (times the coherence: the texture normal's length, at most 1)
    const __m256 coherence = _mm256_min_ps(_mm256_sqrt_ps(dot(tn, tn)), one);
    const __m256 inv_len = _mm256_div_ps(coherence, _mm256_sqrt_ps(_mm256_blendv_ps(one, l2, has)));
    n = {_mm256_and_ps(has, _mm256_mul_ps(n.x, inv_len)), _mm256_and_ps(has, _mm256_mul_ps(n.y, inv_len)),
         _mm256_and_ps(has, _mm256_mul_ps(n.z, inv_len))};
    const __m256 n2 = dot(n, n), oriented = _mm256_cmp_ps(n2, zero, _CMP_GT_OQ);
    // r as shading::add_light finds it, from the object-space normal
    const __m256 r = _mm256_min_ps(_mm256_sqrt_ps(n2), one);
    const V3 view{_mm256_sub_ps(zero, dl.x), _mm256_sub_ps(zero, dl.y), _mm256_sub_ps(zero, dl.z)};
    V3 diffuse = set(s.ambient), spec{zero, zero, zero};
    // the spread of shading::spread_diffuse
    const __m256 spread = _mm256_mul_ps(
        _mm256_max_ps(_mm256_sub_ps(_mm256_sub_ps(one, _mm256_mul_ps(r, r)), _mm256_set1_ps(1e-3f)), zero),
        _mm256_set1_ps(0.25f / 0.999f));
    const __m256 safe_r = _mm256_blendv_ps(one, r, oriented);
    // The highlight's scale and Toksvig's exponent (shading::spread_shininess), the same for every light.
    const __m256 sh = _mm256_set1_ps(s.shininess);
    const __m256 spec_scale = _mm256_mul_ps(_mm256_set1_ps(s.specular), safe_r);
    const __m256 shininess = _mm256_div_ps(
        _mm256_mul_ps(safe_r, sh),
        _mm256_max_ps(_mm256_fmadd_ps(sh, _mm256_sub_ps(one, safe_r), safe_r), _mm256_set1_ps(1e-6f)));
    const __m256 all = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
    // With shadow maps: each light's visibility per lane (LightShadows::visibility, lane by lane).
    alignas(32) float vis[MESO_MAX_LIGHTS][8];
    if (shadows.any) {
        const __m256 tt = _mm256_loadu_ps(t);
        const __m256 px = _mm256_fmadd_ps(tt, dl.x, _mm256_load_ps(origin.x)),
                     py = _mm256_fmadd_ps(tt, dl.y, _mm256_load_ps(origin.y)),
                     pz = _mm256_fmadd_ps(tt, dl.z, _mm256_load_ps(origin.z));
        unsigned scalar = 0;  // lights whose maps go lane by lane
        for (int li = 0; li < s.light_count; ++li) {
            __m256 v8;
            if (!shadows.map[li]) continue;
            if (given) {  // the caller's (a medium's, from its knots along the segment)
                _mm256_store_ps(vis[li], given[li]);
                continue;
            }
            const bool vec = surface ? s.lights[li].type < 0.5f &&
                                           surface_visibility8(*shadows.map[li], s.lights[li].vector, px, py,
                                                               pz, n.x, n.y, n.z, v8)
                                     : medium_visibility8(*shadows.map[li], px, py, pz, v8);
            if (vec)
                _mm256_store_ps(vis[li], v8);
            else
                scalar |= 1u << li;
        }
        if (scalar) {
            alignas(32) float nx[8], ny[8], nz[8];
            _mm256_store_ps(nx, n.x), _mm256_store_ps(ny, n.y), _mm256_store_ps(nz, n.z);
            for (int j = 0; j < 8; ++j) {
                const glm::vec3 pos = origin.get(j) + t[j] * dir.get(j), nj(nx[j], ny[j], nz[j]);
                for (unsigned rest = scalar; rest; rest &= rest - 1) {
                    const int li = __builtin_ctz(rest);
                    vis[li][j] = shadows.visibility_of(s, li, pos, nj, surface);
                }
            }
        }
    }
    for (int li = 0; li < s.light_count; ++li) {
        const shading::ShadeLight& l = s.lights[li];
        V3 to_light = set(l.vector), radiance = set(l.colour);
        const bool shadowed = shadows.any && shadows.map[li];
        __m256 valid = all;
        if (l.type > 0.5f) {  // point
            const __m256 tt = _mm256_loadu_ps(t);
            const V3 pos{_mm256_fmadd_ps(tt, dl.x, _mm256_load_ps(origin.x)),
                         _mm256_fmadd_ps(tt, dl.y, _mm256_load_ps(origin.y)),
                         _mm256_fmadd_ps(tt, dl.z, _mm256_load_ps(origin.z))};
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
        if (shadowed) {
            const __m256 v = _mm256_load_ps(vis[li]);
            radiance = {_mm256_mul_ps(radiance.x, v), _mm256_mul_ps(radiance.y, v),
                        _mm256_mul_ps(radiance.z, v)};
        }
        // Unoriented samples take the light whole (an isotropic medium).
        diffuse = madd(diffuse, one, radiance, _mm256_andnot_ps(oriented, valid));
        const __m256 ndl = dot(n, to_light);
        // The mean of the normals' Lambert terms (shading::spread_diffuse)
        const __m256 sd = _mm256_mul_ps(
            _mm256_set1_ps(0.5f), _mm256_add_ps(ndl, _mm256_sqrt_ps(_mm256_fmadd_ps(ndl, ndl, spread))));
        diffuse = madd(diffuse, sd, radiance, _mm256_and_ps(oriented, valid));
        const __m256 lit =
            _mm256_and_ps(_mm256_and_ps(oriented, valid), _mm256_cmp_ps(ndl, zero, _CMP_GT_OQ));
        if (!(s.specular > 0.0f)) continue;
        const V3 h{_mm256_add_ps(to_light.x, view.x), _mm256_add_ps(to_light.y, view.y),
                   _mm256_add_ps(to_light.z, view.z)};
        const __m256 hl = dot(h, h), hl_ok = _mm256_cmp_ps(hl, zero, _CMP_GT_OQ);
        const __m256 ndh =
            _mm256_div_ps(dot(n, h), _mm256_mul_ps(safe_r, _mm256_sqrt_ps(_mm256_blendv_ps(one, hl, hl_ok))));
        const __m256 shiny = _mm256_and_ps(_mm256_and_ps(lit, hl_ok), _mm256_cmp_ps(ndh, zero, _CMP_GT_OQ));
        const __m256 pw = shading::fast_exp2_8(
            _mm256_mul_ps(shininess, shading::fast_log2_8(_mm256_blendv_ps(one, ndh, shiny))));
        spec = madd(spec, _mm256_mul_ps(spec_scale, pw), radiance, shiny);
    }
    const V3 pm = load(premul);
    const __m256 av = _mm256_loadu_ps(a);
    _mm256_store_ps(out.x, _mm256_fmadd_ps(av, spec.x, _mm256_mul_ps(pm.x, diffuse.x)));
    _mm256_store_ps(out.y, _mm256_fmadd_ps(av, spec.y, _mm256_mul_ps(pm.y, diffuse.y)));
    _mm256_store_ps(out.z, _mm256_fmadd_ps(av, spec.z, _mm256_mul_ps(pm.z, diffuse.z)));
}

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
}  // namespace meso::cpu
#endif
