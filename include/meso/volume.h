// 3D textures (DESIGN sections 6-8): RGBA voxels with alpha-gradient normals, the paper's mip pyramid,
// trilinear sampling that wraps in u and v and clamps in w.
#pragma once
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <glm/common.hpp>
#include <glm/vec3.hpp>
#include <glm/vec4.hpp>
#include <string>
#include <vector>
#if defined(__SSE2__)
#include <immintrin.h>
#endif

#include "meso/params.h"

namespace meso {

// One level of the pyramid. Colour is straight (not premultiplied). Alpha at this level is the opacity
// of a path of object length L0 * layer_length, L0 being the scene's unit length (DESIGN section 6).
struct VolumeLevel {
    int nx = 0, ny = 0, nz = 0;
    float layer_length = 1.0f;       // L_k / L0: 2^k while the pyramid halves the depth
    std::vector<glm::vec4> rgba;     // x fastest, then y, then z (z = w = height in the shell)
    std::vector<glm::vec3> normals;  // unit, pointing out of dense matter; zero where alpha is flat
    // Optional (empty: none): radiance a path of length L_k through the voxel emits (glow); rendered as
    // (1 - A) e ds / L_k added to the colour, opacity unchanged (DESIGN section 6).
    std::vector<glm::vec3> emission;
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
    // Alpha in 8 bits, one byte a voxel (build_mip_pyramid fills it): what opaque mode searches for its
    // surface in, 1/16 of the RGBA's memory, so that a large texture's search stays in the caches.
    // (kBrickPadding bytes longer than the level, for 32-bit gathers.)
    std::vector<uint8_t> alpha8;
    // One bit a voxel (bit i & 31 of word i >> 5, i = index(x, y, z)): set when the trilinear cell whose
    // lower corner is voxel i has a corner of alpha8 128 or more. Only such a cell can sample an alpha8
    // of 0.5 or more, so opaque mode's search tests this bit (the whole level in 1/8 of alpha8's memory,
    // within a core's cache) before it reads alpha8 at all (build_mip_pyramid fills it).
    std::vector<uint32_t> dense_cells;
    // Summed counts of the bricks that hold a dense cell, laid out as occupied_sum (box_maybe_dense).
    std::vector<uint32_t> dense_sum;
    // What opaque mode shades its hits with, one 8-byte word a voxel (build_mip_pyramid fills it): the
    // straight colour in 8 bits (bytes 0-2) and the normal as 128 + 127 n (bytes 4-6; 128: none), as the
    // paper's 8-bit textures. A hit's cell then reads 4 or 5 cache lines a level, not the float texels'
    // 10 (colour and normal apart, 28 bytes a voxel): a frame's hits lie all over a large texture, and
    // each line is a read from memory.
    std::vector<uint64_t> surface8;

    size_t index(int x, int y, int z) const {
        return (size_t(z) * size_t(ny) + size_t(y)) * size_t(nx) + size_t(x);
    }
    size_t voxel_count() const { return size_t(nx) * size_t(ny) * size_t(nz); }
};

// Floats, not the paper's 8 bits: a thin medium has per-layer alphas of a few percent, where 8 bits
// err by several percent in extinction, and mip levels push alpha towards 1 where 8 bits keep nothing
// (docs/design-notes.md).
struct Volume {
    std::vector<VolumeLevel> levels;  // levels[0] is the full-resolution texture
    bool opaque_hint = false;         // a generator's suggestion: render with --opaque

    const VolumeLevel& base() const { return levels.front(); }
    bool emissive() const { return !levels.empty() && !levels.front().emission.empty(); }
    int level_count() const { return int(levels.size()); }
};

constexpr int kBrickShift = 2;  // bricks of 4^3 voxels
constexpr uint8_t kBrickEmpty = 0, kBrickMixed = 1, kBrickLayered = 2;
// Bytes past the last brick in VolumeLevel::occupied, so that 8 bricks can be read as 32-bit gathers.
constexpr size_t kBrickPadding = 3;

// Largest texture meso accepts (voxels at level 0), to refuse absurd sizes before allocating.
constexpr size_t kMaxVoxels = size_t(1) << 26;

// An empty (transparent) base level; throws Error on absurd or non-positive sizes.
Volume make_volume(int nx, int ny, int nz, const std::string& what);

// Rebuilds levels 1.. from level 0 (paper section 5.2) and the normals of every level.
void build_mip_pyramid(Volume& volume);
// Normals of one level from the gradient of alpha (central differences, in texture coordinates).
void compute_alpha_normals(VolumeLevel& level);
// The level's brick occupancy (called by build_mip_pyramid).
void compute_occupancy(VolumeLevel& level);
// The level's dense_cells from its alpha8 (called by build_mip_pyramid).
void compute_dense_cells(VolumeLevel& level);

// Trilinear lookup with u, v wrapping and w clamped; uvw in texture units (one tile = [0,1]^3).
struct TrilinearCell {
    size_t i000;            // index of the lower corner
    int ix, iy, iz;         // its voxel coordinates
    ptrdiff_t dx1, dy, dz;  // offsets to the upper neighbours, wrapping already applied
    float tx, ty, tz;
};
// The cell's continuous voxel coordinate along w (clamped to the first and last layer centres).
inline float cell_z(const VolumeLevel& l, float w) {
    return glm::clamp(w * float(l.nz) - 0.5f, 0.0f, float(l.nz - 1));
}
inline TrilinearCell trilinear_cell(const VolumeLevel& l, glm::vec3 uvw) {
    TrilinearCell c;
    // Wrap u and v into [0, 1) first (no integer division on this hot path).
    float x = (uvw.x - std::floor(uvw.x)) * float(l.nx) - 0.5f,
          y = (uvw.y - std::floor(uvw.y)) * float(l.ny) - 0.5f;
    float z = cell_z(l, uvw.z);
    float fx = std::floor(x), fy = std::floor(y), fz = std::floor(z);
    c.tx = x - fx, c.ty = y - fy, c.tz = z - fz;
    long ix = long(fx), iy = long(fy);
    if (ix < 0) ix += l.nx;
    if (iy < 0) iy += l.ny;
    if (ix >= l.nx) ix -= l.nx;  // rounding can land exactly on n
    if (iy >= l.ny) iy -= l.ny;
    int iz = int(fz);
    long ix1 = ix + 1 == l.nx ? 0 : ix + 1, iy1 = iy + 1 == l.ny ? 0 : iy + 1;
    int iz1 = iz + 1 < l.nz ? iz + 1 : iz;
    const ptrdiff_t row = l.nx;
    c.i000 = l.index(int(ix), int(iy), iz);
    c.ix = int(ix), c.iy = int(iy), c.iz = iz;
    c.dx1 = ptrdiff_t(ix1 - ix);
    c.dy = ptrdiff_t(iy1 - iy) * row;
    c.dz = ptrdiff_t(iz1 - iz) * row * l.ny;
    return c;
}

template <typename T>
inline T trilinear(const std::vector<T>& data, const TrilinearCell& c) {
    const T* p = data.data() + c.i000;
    T c00 = glm::mix(p[0], p[c.dx1], c.tx);
    T c10 = glm::mix(p[c.dy], p[c.dy + c.dx1], c.tx);
    T c01 = glm::mix(p[c.dz], p[c.dz + c.dx1], c.tx);
    T c11 = glm::mix(p[c.dz + c.dy], p[c.dz + c.dy + c.dx1], c.tx);
    return glm::mix(glm::mix(c00, c10, c.ty), glm::mix(c01, c11, c.ty), c.tz);
}

#if defined(__SSE2__)
// The trilinear fetch is the renderer's innermost operation: one 16-byte register per texel of
// `stride` floats (4 for RGBA; 3 for normals, read past the texel: see trilinear_normals).
template <int stride>
inline __m128 trilinear_sse(const float* base, const TrilinearCell& c) {
    const float* p = base + stride * c.i000;
    auto at = [&](ptrdiff_t o) { return _mm_loadu_ps(p + stride * o); };
    auto lerp = [](__m128 a, __m128 b, __m128 t) { return _mm_add_ps(a, _mm_mul_ps(t, _mm_sub_ps(b, a))); };
    const __m128 tx = _mm_set1_ps(c.tx), ty = _mm_set1_ps(c.ty), tz = _mm_set1_ps(c.tz);
    __m128 c00 = lerp(at(0), at(c.dx1), tx), c10 = lerp(at(c.dy), at(c.dy + c.dx1), tx);
    __m128 c01 = lerp(at(c.dz), at(c.dz + c.dx1), tx),
           c11 = lerp(at(c.dz + c.dy), at(c.dz + c.dy + c.dx1), tx);
    return lerp(lerp(c00, c10, ty), lerp(c01, c11, ty), tz);
}

template <>
inline glm::vec4 trilinear(const std::vector<glm::vec4>& data, const TrilinearCell& c) {
    glm::vec4 out;
    _mm_storeu_ps(&out.x, trilinear_sse<4>(&data.data()->x, c));
    return out;
}

#endif

// The normal at a cell. compute_alpha_normals keeps one spare texel at the end of the array, so the
// texels can be read 16 bytes at a time; an array without it takes the plain path.
inline glm::vec3 trilinear_normals(const VolumeLevel& l, const TrilinearCell& c) {
#if defined(__SSE2__)
    if (l.normals.size() > l.voxel_count()) {
        alignas(16) float out[4];
        _mm_store_ps(out, trilinear_sse<3>(&l.normals.data()->x, c));
        return glm::vec3(out[0], out[1], out[2]);
    }
#endif
    return trilinear(l.normals, c);
}

// The brick (index into VolumeLevel::occupied) that voxel (x, y, z) lies in.
inline size_t brick_index(const VolumeLevel& l, int x, int y, int z) {
    return (size_t(z >> kBrickShift) * size_t(l.by) + size_t(y >> kBrickShift)) * size_t(l.bx) +
           size_t(x >> kBrickShift);
}

// The kind of the brick that trilinear_cell(l, uvw)'s lower corner lies in, without the rest of the
// cell: the same corner, found by the same arithmetic (the cheap test that empty samples stop at).
inline uint8_t brick_at(const VolumeLevel& l, glm::vec3 uvw) {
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
inline bool maybe_occupied_at(const VolumeLevel& l, glm::vec3 uvw) {
    return brick_at(l, uvw) != kBrickEmpty;
}

// False only when every corner of the cell is empty (no alpha, no emission): the sample is zero.
inline bool maybe_occupied(const VolumeLevel& l, const TrilinearCell& c) {
    if (l.occupied.empty()) return true;
    return l.occupied[brick_index(l, c.ix, c.iy, c.iz)] != 0;
}

// Whether the level has an empty brick at all (not so for a medium that fills it, the plane's fog):
// otherwise no box of it is empty, and nothing needs looking up.
inline bool has_empty_bricks(const VolumeLevel& l) {
    return !l.occupied_sum.empty() &&
           l.occupied_sum.back() < uint32_t(l.bx) * uint32_t(l.by) * uint32_t(l.bz);
}

// False only when every trilinear cell whose lower corner lies in the box [lo, hi] of texture
// coordinates (u and v unwrapped, any number of tiles) is in an empty brick: every sample in the box is
// exactly zero. (The caller widens the box by what rounding may move its samples.)
inline bool box_any_brick(const VolumeLevel& l, const std::vector<uint32_t>& sum, glm::vec3 lo, glm::vec3 hi);
inline bool box_maybe_occupied(const VolumeLevel& l, glm::vec3 lo, glm::vec3 hi) {
    return !has_empty_bricks(l) || box_any_brick(l, l.occupied_sum, lo, hi);
}
// False only when no trilinear cell whose lower corner lies in the box is dense (dense_cells): no
// sample in the box reaches alpha8 0.5.
inline bool box_maybe_dense(const VolumeLevel& l, glm::vec3 lo, glm::vec3 hi) {
    return l.dense_sum.empty() || (l.dense_sum.back() > 0 && box_any_brick(l, l.dense_sum, lo, hi));
}
// Whether any brick counted by the summed table `sum` holds a cell whose lower corner lies in the box.
inline bool box_any_brick(const VolumeLevel& l, const std::vector<uint32_t>& sum, glm::vec3 lo,
                          glm::vec3 hi) {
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
inline LayerCell layer_cell(const VolumeLevel& l, float w) {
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
inline glm::vec4 layer_rgba(const VolumeLevel& l, const LayerCell& c) {
#if defined(__SSE2__)
    glm::vec4 out;
    _mm_storeu_ps(&out.x, layer_sse(&l.layer_rgba.data()->x, 4, c));
    return out;
#else
    return layer_lerp(l.layer_rgba[size_t(c.iz)], l.layer_rgba[size_t(c.iz1)], c.tz);
#endif
}
inline glm::vec3 layer_normal(const VolumeLevel& l, const LayerCell& c) {
#if defined(__SSE2__)
    alignas(16) float out[4];
    _mm_store_ps(out, layer_sse(&l.layer_normals.data()->x, 3, c));  // the table has a spare texel
    return glm::vec3(out[0], out[1], out[2]);
#else
    return layer_lerp(l.layer_normals[size_t(c.iz)], l.layer_normals[size_t(c.iz1)], c.tz);
#endif
}

// The bit of dense_cells for the cell whose lower corner is voxel i.
inline bool dense_cell(const VolumeLevel& l, size_t i) {
    return (l.dense_cells[i >> 5] >> (i & 31)) & 1u;
}
constexpr uint8_t kDenseAlpha8 = 128;  // the least alpha8 of 0.5 or more (127 / 255 < 0.5)

// A voxel's surface8 word from its colour and normal.
inline uint64_t pack_surface8(glm::vec3 colour, glm::vec3 normal) {
    auto unorm = [](float v) { return uint64_t(std::lround(glm::clamp(v, 0.0f, 1.0f) * 255.0f)); };
    auto snorm = [](float v) { return uint64_t(128 + std::lround(glm::clamp(v, -1.0f, 1.0f) * 127.0f)); };
    return unorm(colour.x) | unorm(colour.y) << 8 | unorm(colour.z) << 16 | snorm(normal.x) << 32 |
           snorm(normal.y) << 40 | snorm(normal.z) << 48 | uint64_t(128) << 56;
}
// Trilinear colour and (when `normal` is given) normal of a cell from surface8.
inline glm::vec3 trilinear_surface8(const VolumeLevel& l, const TrilinearCell& c, glm::vec3* normal) {
    const uint64_t* p = l.surface8.data() + c.i000;
    float v[8];
#if defined(__AVX2__)
    auto at = [&](ptrdiff_t o) {
        return _mm256_cvtepi32_ps(
            _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p + o))));
    };
    auto lerp = [](__m256 a, __m256 b, float t) {
        return _mm256_add_ps(a, _mm256_mul_ps(_mm256_set1_ps(t), _mm256_sub_ps(b, a)));
    };
    const __m256 c00 = lerp(at(0), at(c.dx1), c.tx), c10 = lerp(at(c.dy), at(c.dy + c.dx1), c.tx);
    const __m256 c01 = lerp(at(c.dz), at(c.dz + c.dx1), c.tx),
                 c11 = lerp(at(c.dz + c.dy), at(c.dz + c.dy + c.dx1), c.tx);
    _mm256_storeu_ps(v, lerp(lerp(c00, c10, c.ty), lerp(c01, c11, c.ty), c.tz));
#else
    auto lerp = [](float a, float b, float t) { return a + t * (b - a); };
    for (int k = 0; k < 8; ++k) {
        auto at = [&](ptrdiff_t o) { return float((p[o] >> (8 * k)) & 0xffu); };
        const float c00 = lerp(at(0), at(c.dx1), c.tx), c10 = lerp(at(c.dy), at(c.dy + c.dx1), c.tx);
        const float c01 = lerp(at(c.dz), at(c.dz + c.dx1), c.tx),
                    c11 = lerp(at(c.dz + c.dy), at(c.dz + c.dy + c.dx1), c.tx);
        v[k] = lerp(lerp(c00, c10, c.ty), lerp(c01, c11, c.ty), c.tz);
    }
#endif
    if (normal) *normal = (glm::vec3(v[4], v[5], v[6]) - 128.0f) * (1.0f / 127.0f);
    return glm::vec3(v[0], v[1], v[2]) * (1.0f / 255.0f);
}

// Trilinear alpha from alpha8 (0..1).
inline float trilinear_alpha8(const VolumeLevel& l, const TrilinearCell& c) {
    const uint8_t* p = l.alpha8.data() + c.i000;
    auto lerp = [](float a, float b, float t) { return a + t * (b - a); };
    const float c00 = lerp(float(p[0]), float(p[c.dx1]), c.tx),
                c10 = lerp(float(p[c.dy]), float(p[c.dy + c.dx1]), c.tx);
    const float c01 = lerp(float(p[c.dz]), float(p[c.dz + c.dx1]), c.tx),
                c11 = lerp(float(p[c.dz + c.dy]), float(p[c.dz + c.dy + c.dx1]), c.tx);
    return lerp(lerp(c00, c10, c.ty), lerp(c01, c11, c.ty), c.tz) * (1.0f / 255.0f);
}

inline glm::vec4 sample_rgba(const VolumeLevel& l, glm::vec3 uvw) {
    return trilinear(l.rgba, trilinear_cell(l, uvw));
}

// What a texture generator may need from the scene: L0, the object length that level-0 alpha
// refers to (DESIGN section 6; by default the shell thickness over the depth resolution).
struct TextureContext {
    float thickness = 0.05f;
    float unit_length = 0.0f;  // 0: thickness / nz of the generated texture
};

// Generators by spec "NAME:key=value...": uniform, fur. Deterministic for a given spec.
Volume generate_texture(const Params& params, const TextureContext& context);
std::vector<std::string> texture_generator_names();
std::vector<ParamInfo> texture_generator_params(const std::string& name);
Volume make_texture(const std::string& spec, const TextureContext& context);

}  // namespace meso
