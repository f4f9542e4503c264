// The CPU renderer's view of a texture: each level's texels with the caches that make its fetches and
// empty-space skipping fast (bricks, layer tables, 8-bit alpha, dense cells, 8-bit surface words), and
// the SIMD fetches that read them. Built once per volume revision, when a CPU renderer first draws it
// (build_volume_cache); nothing here is public, so programs built against the library compile none of
// its intrinsics and pay none of its memory unless they render on the CPU.
#pragma once
#include <glm/common.hpp>
#include <glm/vec3.hpp>
#include <glm/vec4.hpp>

#include <cmath>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>
#if defined(__SSE2__)
#include <immintrin.h>
#endif

#include "meso/volume.h"

namespace meso::cpu {

constexpr int kBrickShift = 2;  // bricks of 4^3 voxels
constexpr uint8_t kBrickEmpty = 0, kBrickMixed = 1, kBrickLayered = 2;
// Bytes past the last brick in VolumeLevel::occupied, so that 8 bricks can be read as 32-bit gathers.
constexpr size_t kBrickPadding = 3;

// One level of the pyramid as the CPU renderer reads it: the public level's texels (by reference) and
// the caches built from them. Converts to the VolumeLevel, so that trilinear_cell and cell_z take it.
struct CpuLevel {
    const VolumeLevel& texels;
    int nx, ny, nz;
    float layer_length;
    // Where it glows (else empty): the emission as RGB9_E5 words, the packed volume's own
    // (VolumeLevel::emission9e5) or an unpacked volume's packed into own_emission.
    std::span<const uint32_t> emission;
    std::vector<uint32_t> own_emission;

    // Empty-space skipping: one byte per brick of kBrick^3 voxels, kBrickEmpty when the brick grown by
    // one voxel on every side holds no alpha or emission, so a trilinear cell whose lower corner lies in
    // an empty brick samples exactly zero (see maybe_occupied); kBrickLayered when that grown brick
    // equals the layer table below layer by layer (fog, layered and uniform media), so such a cell
    // samples the table along w alone, with the same result (layer_rgba, layer_normal); else kBrickMixed.
    std::vector<uint8_t> occupied;
    int bx = 0, by = 0, bz = 0;
    // Summed counts of the non-empty bricks, (bx + 1) x (by + 1) x (bz + 1): entry (x, y, z) counts
    // those in [0, x) x [0, y) x [0, z), so that any box of bricks is tested in 8 reads (box_maybe_occupied).
    std::vector<uint32_t> occupied_sum;
    // One texel per layer (nz; the normals one spare for 16-byte reads): the layers of the column with
    // the least alpha, taken as the level's background medium. Empty when no brick is layered.
    std::vector<glm::vec4> layer_rgba;
    std::vector<glm::vec3> layer_normals;
    // The table's colour is the same in every layer / its normals are all zero (a fog of one colour):
    // a layered sample's colour is then that colour, its normal zero, whatever its layer.
    bool layer_one_colour = false, layer_no_normals = false;
    // For runs of fog (docs/design-notes.md, "Fog between the samples"): each layer's log2 of
    // transmittance a unit length, g = log2(1 - alpha), and its integral from layer 0's centre by the
    // trapezoid rule, cum[k] = sum of (g[j] + g[j + 1]) / 2 for j < k, so that g is linear between the
    // layers' centres and G(z) exact for it. Empty where no brick is layered or a layer is opaque.
    std::vector<float> layer_g, layer_cum;
    // Alpha in 8 bits, one byte a voxel (build_volume_cache fills it): what opaque mode searches for its
    // surface in, 1/16 of the RGBA's memory, so that a large texture's search stays in the caches.
    // (kBrickPadding bytes longer than the level, for 32-bit gathers.)
    std::vector<uint8_t> alpha8;
    // One bit a voxel (bit i & 31 of word i >> 5, i = index(x, y, z)): set when the trilinear cell whose
    // lower corner is voxel i has a corner of alpha8 128 or more. Only such a cell can sample an alpha8
    // of 0.5 or more, so opaque mode's search tests this bit (the whole level in 1/8 of alpha8's memory,
    // within a core's cache) before it reads alpha8 at all (build_volume_cache fills it).
    std::vector<uint32_t> dense_cells;
    // Summed counts of the bricks that hold a dense cell, laid out as occupied_sum (box_maybe_dense).
    std::vector<uint32_t> dense_sum;
    // What both renderers sample, one 8-byte word a voxel (VolumeLevel::words, pack_texel): the straight
    // colour in 8 bits (bytes 0-2), the normal as 128 + 127 n (bytes 4-6; 128: none), as the paper's
    // 8-bit textures, and alpha in 16 bits (low byte 3, high byte 7: 8 bits lose the thin media whose
    // alpha a unit length is a few 1/255). A cell then reads 4 or 5 cache lines a level, not the float
    // texels' 10 (colour and normal apart, 28 bytes a voxel), and 8 lanes read their cells by one load
    // a corner each. The packed volume's own words; an unpacked volume's packed into own_texel8.
    std::span<const uint64_t> texel8;
    std::vector<uint64_t> own_texel8;
    // One bit a voxel, as dense_cells: set when the cell whose lower corner is voxel i has a corner
    // whose texel8 alpha is not zero. Only such a cell samples any alpha: the marches skip the rest
    // (fur's strands leave half the cells inside occupied bricks clear).
    std::vector<uint32_t> live_cells;

    explicit CpuLevel(const VolumeLevel& l)
        : texels(l), nx(l.nx), ny(l.ny), nz(l.nz), layer_length(l.layer_length) {}
    operator const VolumeLevel&() const { return texels; }
    size_t index(int x, int y, int z) const { return texels.index(x, y, z); }
    size_t voxel_count() const { return texels.voxel_count(); }
};

// Every level of a volume with its caches, for the revision it was built from.
struct VolumeCache {
    uint64_t revision = 0;
    std::vector<CpuLevel> levels;
};
// The caches of `volume` (its levels are referenced, not copied: the volume must outlive them). One
// build per revision is shared by every CPU renderer alive that draws it; a volume of revision 0 (not
// made by make_volume or build_mip_pyramid) gets a build of its own each time.
std::shared_ptr<const VolumeCache> volume_cache(const Volume& volume);
// A fresh build of the caches (what volume_cache shares). Throws Error on a level whose texels do not
// match its size, or that has no normals (a volume whose pyramid was never built).
std::shared_ptr<VolumeCache> build_volume_cache(const Volume& volume);

// Bytes the caches add to the volume's own (volume_bytes).
size_t volume_cache_bytes(const VolumeCache& cache);

// The parts of a build, for tests (after texel8 is set): the level's brick occupancy and layer table,
// then (from alpha8) its dense cells.
void compute_occupancy(CpuLevel& level);
void compute_dense_cells(CpuLevel& level);
// (from texel8) its live cells.
void compute_live_cells(CpuLevel& level);

// The brick (index into CpuLevel::occupied) that voxel (x, y, z) lies in.
inline size_t brick_index(const CpuLevel& l, int x, int y, int z) {
    return (size_t(z >> kBrickShift) * size_t(l.by) + size_t(y >> kBrickShift)) * size_t(l.bx) +
           size_t(x >> kBrickShift);
}

// The kind of the brick that trilinear_cell(l, uvw)'s lower corner lies in, without the rest of the
// cell: the same corner, found by the same arithmetic (the cheap test that empty samples stop at).
inline uint8_t brick_at(const CpuLevel& l, glm::vec3 uvw) {
    if (l.occupied.empty()) return kBrickMixed;
    const float x = (uvw.x - std::floor(uvw.x)) * float(l.nx) - 0.5f,
                y = (uvw.y - std::floor(uvw.y)) * float(l.ny) - 0.5f;
    const float z = cell_z(l, uvw.z);
    long ix = long(std::floor(x)), iy = long(std::floor(y));
    if (ix < 0) ix += l.nx;
    if (iy < 0) iy += l.ny;
    if (ix >= l.nx) ix -= l.nx;
    if (iy >= l.ny) iy -= l.ny;
    return l.occupied[brick_index(l, int(ix), int(iy), int(std::floor(z)))];
}
inline bool maybe_occupied_at(const CpuLevel& l, glm::vec3 uvw) {
    return brick_at(l, uvw) != kBrickEmpty;
}

// False only when every corner of the cell is empty (no alpha, no emission): the sample is zero.
inline bool maybe_occupied(const CpuLevel& l, const TrilinearCell& c) {
    if (l.occupied.empty()) return true;
    return l.occupied[brick_index(l, c.ix, c.iy, c.iz)] != 0;
}

// Whether the level has an empty brick at all (not so for a medium that fills it, the plane's fog):
// otherwise no box of it is empty, and nothing needs looking up.
inline bool has_empty_bricks(const CpuLevel& l) {
    return !l.occupied_sum.empty() &&
           l.occupied_sum.back() < uint32_t(l.bx) * uint32_t(l.by) * uint32_t(l.bz);
}

// False only when every trilinear cell whose lower corner lies in the box [lo, hi] of texture
// coordinates (u and v unwrapped, any number of tiles) is in an empty brick: every sample in the box is
// exactly zero. (The caller widens the box by what rounding may move its samples.)
inline bool box_any_brick(const CpuLevel& l, const std::vector<uint32_t>& sum, glm::vec3 lo, glm::vec3 hi);
inline bool box_maybe_occupied(const CpuLevel& l, glm::vec3 lo, glm::vec3 hi) {
    return !has_empty_bricks(l) || box_any_brick(l, l.occupied_sum, lo, hi);
}
// False only when no trilinear cell whose lower corner lies in the box is dense (dense_cells): no
// sample in the box reaches alpha8 0.5.
inline bool box_maybe_dense(const CpuLevel& l, glm::vec3 lo, glm::vec3 hi) {
    return l.dense_sum.empty() || (l.dense_sum.back() > 0 && box_any_brick(l, l.dense_sum, lo, hi));
}
// Whether any brick counted by the summed table `sum` holds a cell whose lower corner lies in the box.
inline bool box_any_brick(const CpuLevel& l, const std::vector<uint32_t>& sum, glm::vec3 lo, glm::vec3 hi) {
    constexpr double pad = 1e-3;  // voxels: the cell's own arithmetic is in floats
    // Lower corners along one axis: unwrapped voxel range, then the brick ranges it wraps onto.
    struct Range {
        int n = 0, b0[2] = {0, 0}, b1[2] = {0, 0};
    };
    auto wrapped = [&](float a, float b, int n, int bricks) {
        Range r;
        const double v0 = std::floor(double(a) * n - 0.5 - pad), v1 = std::floor(double(b) * n - 0.5 + pad);
        if (!(v1 - v0 + 1.0 < double(n))) {  // the whole tile (or a NaN)
            r.n = 1, r.b1[0] = bricks - 1;
            return r;
        }
        const long start = long(v0 - double(n) * std::floor(v0 / double(n))), end = start + long(v1 - v0);
        r.b0[0] = int(start >> kBrickShift);
        if (end < n) {
            r.n = 1, r.b1[0] = int(end >> kBrickShift);
        } else {
            r.n = 2, r.b1[0] = bricks - 1, r.b0[1] = 0, r.b1[1] = int((end - n) >> kBrickShift);
        }
        return r;
    };
    const Range rx = wrapped(lo.x, hi.x, l.nx, l.bx), ry = wrapped(lo.y, hi.y, l.ny, l.by);
    auto layer = [&](float w, float sign) {
        const float z = glm::clamp(w * float(l.nz) - 0.5f + sign * float(pad), 0.0f, float(l.nz - 1));
        return int(std::floor(z)) >> kBrickShift;
    };
    const int z0 = layer(lo.z, -1.0f), z1 = layer(hi.z, 1.0f) + 1;
    const size_t sx = 1, sy = size_t(l.bx) + 1, sz = sy * (size_t(l.by) + 1);
    for (int i = 0; i < rx.n; ++i)
        for (int j = 0; j < ry.n; ++j) {
            const size_t x0 = size_t(rx.b0[i]), x1 = size_t(rx.b1[i]) + 1, y0 = size_t(ry.b0[j]),
                         y1 = size_t(ry.b1[j]) + 1;
            auto at = [&](size_t x, size_t y, size_t z) { return int64_t(sum[x * sx + y * sy + z * sz]); };
            const int64_t count = at(x1, y1, size_t(z1)) - at(x0, y1, size_t(z1)) - at(x1, y0, size_t(z1)) +
                                  at(x0, y0, size_t(z1)) - at(x1, y1, size_t(z0)) + at(x0, y1, size_t(z0)) +
                                  at(x1, y0, size_t(z0)) - at(x0, y0, size_t(z0));
            if (count > 0) return true;
        }
    return false;
}

// Where a cell in a layered brick (brick_at == kBrickLayered) reads the layer table: its two layers
// and the weight between them, from the same arithmetic as trilinear_cell.
struct LayerCell {
    int iz, iz1;
    float tz;
};
inline LayerCell layer_cell(const CpuLevel& l, float w) {
    const float z = cell_z(l, w), fz = std::floor(z);
    const int iz = int(fz);
    return {iz, iz + 1 < l.nz ? iz + 1 : iz, z - fz};
}
// The trilinear sample of such a cell: its four texels of each layer are the table's, so the lerps in
// u and v return them unchanged and the one along w is trilinear's last, bit for bit.
template <typename T>
inline T layer_lerp(const T& a, const T& b, float t) {
    return a + t * (b - a);
}
#if defined(__SSE2__)
inline __m128 layer_sse(const float* base, int stride, const LayerCell& c) {
    const __m128 a = _mm_loadu_ps(base + stride * c.iz), b = _mm_loadu_ps(base + stride * c.iz1);
    return _mm_add_ps(a, _mm_mul_ps(_mm_set1_ps(c.tz), _mm_sub_ps(b, a)));
}
#endif
inline glm::vec4 layer_rgba(const CpuLevel& l, const LayerCell& c) {
#if defined(__SSE2__)
    glm::vec4 out;
    _mm_storeu_ps(&out.x, layer_sse(&l.layer_rgba.data()->x, 4, c));
    return out;
#else
    return layer_lerp(l.layer_rgba[size_t(c.iz)], l.layer_rgba[size_t(c.iz1)], c.tz);
#endif
}
inline glm::vec3 layer_normal(const CpuLevel& l, const LayerCell& c) {
#if defined(__SSE2__)
    alignas(16) float out[4];
    _mm_store_ps(out, layer_sse(&l.layer_normals.data()->x, 3, c));  // the table has a spare texel
    return glm::vec3(out[0], out[1], out[2]);
#else
    return layer_lerp(l.layer_normals[size_t(c.iz)], l.layer_normals[size_t(c.iz1)], c.tz);
#endif
}

// Runs of fog (a layered brick's samples in a row, of one colour and no orientation): their optical
// depth in closed form instead of sample by sample. z is cell_z's table coordinate before its clamp
// (beyond the end layers the table reads as those layers, so g stays theirs and G grows linearly).
inline float layer_g_at(const CpuLevel& l, float z) {
    const float top = float(l.nz - 1);
    if (!(z > 0.0f)) return l.layer_g[0];
    if (!(z < top)) return l.layer_g[size_t(l.nz - 1)];
    const float fz = std::floor(z);
    const size_t k = size_t(fz);
    return l.layer_g[k] + (z - fz) * (l.layer_g[k + 1] - l.layer_g[k]);
}
inline float layer_cum_at(const CpuLevel& l, float z) {
    const float top = float(l.nz - 1);
    if (!(z > 0.0f)) return l.layer_g[0] * z;
    if (!(z < top)) return l.layer_cum[size_t(l.nz - 1)] + l.layer_g[size_t(l.nz - 1)] * (z - top);
    const float fz = std::floor(z), s = z - fz;
    const size_t k = size_t(fz);
    return l.layer_cum[k] + s * (l.layer_g[k] + 0.5f * s * (l.layer_g[k + 1] - l.layer_g[k]));
}
// The integral of g along a stretch of ray dt long over which z goes linearly from za to zb: G's
// difference over z's, or (z nearly constant, where that difference would cancel) g at the middle.
constexpr float kFogFlatDz = 0.25f;
inline float layer_log2_integral(const CpuLevel& l, float za, float zb, float dt) {
    const float dz = zb - za;
    if (std::abs(dz) < kFogFlatDz) return layer_g_at(l, 0.5f * (za + zb)) * dt;
    return (layer_cum_at(l, zb) - layer_cum_at(l, za)) / dz * dt;
}

// The bit of dense_cells for the cell whose lower corner is voxel i.
inline bool dense_cell(const CpuLevel& l, size_t i) {
    return (l.dense_cells[i >> 5] >> (i & 31)) & 1u;
}
constexpr uint8_t kDenseAlpha8 = 128;  // the least alpha8 of 0.5 or more (127 / 255 < 0.5)

// The bits of a texel8 word that hold alpha (bytes 3 and 7).
constexpr uint64_t kTexel8Alpha = 0xff000000ff000000ull;
// The bit of live_cells for the cell whose lower corner is voxel i.
inline bool live_cell(const CpuLevel& l, size_t i) {
    return (l.live_cells[i >> 5] >> (i & 31)) & 1u;
}

// The 8 bytes of the cell's texel8 words, trilinear (trilinear's rule, byte by byte, in floats): what
// both the one-pixel march and the packets read, the same operations in the same order.
struct Bytes8 {
    alignas(32) float v[8];
};
#if defined(__AVX2__)
inline __m256 trilinear_bytes8(const uint64_t* p, ptrdiff_t dx1, ptrdiff_t dy, ptrdiff_t dz, float tx,
                               float ty, float tz) {
    auto at = [&](ptrdiff_t o) {
        return _mm256_cvtepi32_ps(
            _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p + o))));
    };
    auto lerp = [](__m256 a, __m256 b, __m256 t) {
        return _mm256_add_ps(a, _mm256_mul_ps(t, _mm256_sub_ps(b, a)));
    };
    const __m256 vx = _mm256_set1_ps(tx), vy = _mm256_set1_ps(ty), vz = _mm256_set1_ps(tz);
    const __m256 c00 = lerp(at(0), at(dx1), vx), c10 = lerp(at(dy), at(dy + dx1), vx);
    const __m256 c01 = lerp(at(dz), at(dz + dx1), vx), c11 = lerp(at(dz + dy), at(dz + dy + dx1), vx);
    return lerp(lerp(c00, c10, vy), lerp(c01, c11, vy), vz);
}
#endif
inline Bytes8 trilinear_bytes8(const CpuLevel& l, const TrilinearCell& c) {
    const uint64_t* p = l.texel8.data() + c.i000;
    Bytes8 out;
#if defined(__AVX2__)
    _mm256_store_ps(out.v, trilinear_bytes8(p, c.dx1, c.dy, c.dz, c.tx, c.ty, c.tz));
#else
    auto lerp = [](float a, float b, float t) { return a + t * (b - a); };
    for (int k = 0; k < 8; ++k) {
        auto at = [&](ptrdiff_t o) { return float((p[o] >> (8 * k)) & 0xffu); };
        const float c00 = lerp(at(0), at(c.dx1), c.tx), c10 = lerp(at(c.dy), at(c.dy + c.dx1), c.tx);
        const float c01 = lerp(at(c.dz), at(c.dz + c.dx1), c.tx),
                    c11 = lerp(at(c.dz + c.dy), at(c.dz + c.dy + c.dx1), c.tx);
        out.v[k] = lerp(lerp(c00, c10, c.ty), lerp(c01, c11, c.ty), c.tz);
    }
#endif
    return out;
}
// What the bytes stand for (the packets scale their lanes the same way).
constexpr float kColour8 = 1.0f / 255.0f, kAlpha16 = 1.0f / 65535.0f, kNormal8 = 1.0f / 127.0f;
inline glm::vec4 texel8_rgba(const Bytes8& b) {
    return {b.v[0] * kColour8, b.v[1] * kColour8, b.v[2] * kColour8, (b.v[3] + 256.0f * b.v[7]) * kAlpha16};
}
inline glm::vec3 texel8_normal(const Bytes8& b) {
    return {(b.v[4] - 128.0f) * kNormal8, (b.v[5] - 128.0f) * kNormal8, (b.v[6] - 128.0f) * kNormal8};
}
// Both at once.
inline glm::vec4 texel8_rgba(const Bytes8& b, glm::vec3& normal) {
    return normal = texel8_normal(b), texel8_rgba(b);
}

// The cell's emission: its corners' RGB9_E5 words, trilinear (the public rule's order).
inline glm::vec3 trilinear_emission(const CpuLevel& l, const TrilinearCell& c) {
    const uint32_t* p = l.emission.data() + c.i000;
    if ((p[0] | p[c.dx1] | p[c.dy] | p[c.dy + c.dx1] | p[c.dz] | p[c.dz + c.dx1] | p[c.dz + c.dy] |
         p[c.dz + c.dy + c.dx1]) == 0)
        return glm::vec3(0.0f);  // (most cells of a glowing texture glow nowhere)
    auto at = [&](ptrdiff_t o) { return unpack_rgb9e5(p[o]); };
    const glm::vec3 c00 = glm::mix(at(0), at(c.dx1), c.tx), c10 = glm::mix(at(c.dy), at(c.dy + c.dx1), c.tx);
    const glm::vec3 c01 = glm::mix(at(c.dz), at(c.dz + c.dx1), c.tx),
                    c11 = glm::mix(at(c.dz + c.dy), at(c.dz + c.dy + c.dx1), c.tx);
    return glm::mix(glm::mix(c00, c10, c.ty), glm::mix(c01, c11, c.ty), c.tz);
}

// Trilinear alpha from alpha8 (0..1).
inline float trilinear_alpha8(const CpuLevel& l, const TrilinearCell& c) {
    const uint8_t* p = l.alpha8.data() + c.i000;
    auto lerp = [](float a, float b, float t) { return a + t * (b - a); };
    const float c00 = lerp(float(p[0]), float(p[c.dx1]), c.tx),
                c10 = lerp(float(p[c.dy]), float(p[c.dy + c.dx1]), c.tx);
    const float c01 = lerp(float(p[c.dz]), float(p[c.dz + c.dx1]), c.tx),
                c11 = lerp(float(p[c.dz + c.dy]), float(p[c.dz + c.dy + c.dx1]), c.tx);
    return lerp(lerp(c00, c10, c.ty), lerp(c01, c11, c.ty), c.tz) * (1.0f / 255.0f);
}

}  // namespace meso::cpu
