// 3D textures (DESIGN sections 6-8): RGBA voxels with alpha-gradient normals, the paper's mip pyramid,
// trilinear sampling that wraps in u and v and clamps in w.
#pragma once
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <glm/common.hpp>
#include <glm/vec3.hpp>
#include <glm/vec4.hpp>
#include <string>
#include <vector>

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
    // The level packed (pack_volume): one 8-byte word a voxel, what the renderers read, and then rgba
    // and normals are empty. Straight colour in 8 bits (bytes 0-2), the normal as 128 + 127 n (bytes 4-6;
    // 128 128 128: none), alpha in 16 bits (low byte 3, high byte 7): pack_texel, texel_rgba, texel_normal.
    // Why 16 bits of alpha where the paper kept 8: a thin medium's per-layer alpha is a few percent
    // (docs/design-notes.md, "Texel storage").
    std::vector<uint64_t> words;
    // A packed level's emission (where it glows; empty otherwise), as GL's RGB9_E5: three 9-bit
    // mantissas (bits 0-8, 9-17, 18-26) sharing a 5-bit exponent (27-31), within 1/512 of the largest
    // channel; `emission` is then empty. pack_rgb9e5, unpack_rgb9e5.
    std::vector<uint32_t> emission9e5;
    bool packed() const { return !words.empty(); }
    bool glows() const { return !emission.empty() || !emission9e5.empty(); }
    size_t index(int x, int y, int z) const {
        return (size_t(z) * size_t(ny) + size_t(y)) * size_t(nx) + size_t(x);
    }
    size_t voxel_count() const { return size_t(nx) * size_t(ny) * size_t(nz); }
};

// How build_mip_pyramid makes levels 1.. from level 0 (docs/design-notes.md, "Mip filtering"):
// Paper: the paper's section 5.2 (two layers composited along w, four columns averaged in u and v);
// Matched: beyond the paper, levels whose rendering approaches the supersampled image.
enum class MipFilter { Paper, Matched };
constexpr MipFilter kDefaultMipFilter = MipFilter::Matched;
const char* to_string(MipFilter filter);
// "paper" or "matched"; throws Error("filter", ...) otherwise.
MipFilter parse_mip_filter(const std::string& text);

// Generators, readers and the mip filter work in floats; pack_volume then keeps each level as the 8-byte
// words the renderers sample (16-bit alpha, not the paper's 8 bits: a thin medium has per-layer alphas of
// a few percent, where 8 bits err by several percent in extinction; docs/design-notes.md).
struct Volume {
    std::vector<VolumeLevel> levels;       // levels[0] is the full-resolution texture
    bool opaque_hint = false;              // a generator's suggestion: render with --opaque
    MipFilter filter = kDefaultMipFilter;  // what build_mip_pyramid makes the levels with
    // How much finer than the footprint the renderers read these levels (build_mip_pyramid sets it;
    // shading::finer_lod): the matched levels up to one level finer (a texel half a pixel), where their
    // trilinear reconstruction no longer blurs past the pixel's box, and one more for each smooth level
    // (smooth_levels); 0 for the paper's.
    float finer_levels = 0.0f;
    // Unique to each build (make_volume, build_mip_pyramid): what a renderer keys its own derived data
    // of the texels on (the CPU renderer's caches, a GPU renderer's uploads). Change the texels, then
    // call build_mip_pyramid, which gives a new revision. 0: not made by either.
    uint64_t revision = 0;

    const VolumeLevel& base() const { return levels.front(); }
    bool emissive() const { return !levels.empty() && levels.front().glows(); }
    int level_count() const { return int(levels.size()); }
};

// Largest texture meso accepts (voxels at level 0), to refuse absurd sizes before allocating.
constexpr size_t kMaxVoxels = size_t(1) << 26;

// An empty (transparent) base level; throws Error on absurd or non-positive sizes.
Volume make_volume(int nx, int ny, int nz, const std::string& what);

// Rebuilds levels 1.. from level 0 (paper section 5.2) and the normals of every level; gives the volume
// a new revision.
void build_mip_pyramid(Volume& volume);
// How many levels 1, 2, .. in a row from the bottom each lose less than kSmoothLevelDetail (relative RMS)
// of the opacity of the level below (docs/design-notes.md, "Mip filtering": a smooth texture has nothing
// at those scales to alias, so the matched filter reads that much finer); of a packed volume, from what
// its words hold.
constexpr double kSmoothLevelDetail = 0.5;
int smooth_levels(const Volume& volume);
// Normals of one level from the gradient of alpha (central differences, in texture coordinates), with
// one spare zero texel past the last (so that a fetch may read a normal as 16 bytes).
void compute_alpha_normals(VolumeLevel& level);
// A revision no volume has had (what make_volume and build_mip_pyramid give).
uint64_t next_volume_revision();

// One voxel's packed word (VolumeLevel::words) from its straight colour and alpha (clamped to [0, 1])
// and its normal (each component clamped to [-1, 1]; its length, the coherence of the normals it stands
// for, is kept to the 8-bit step).
inline uint64_t pack_texel(glm::vec4 rgba, glm::vec3 normal) {
    auto unorm = [](float v) { return uint64_t(std::lround(glm::clamp(v, 0.0f, 1.0f) * 255.0f)); };
    auto snorm = [](float v) { return uint64_t(128 + std::lround(glm::clamp(v, -1.0f, 1.0f) * 127.0f)); };
    const uint64_t a16 = uint64_t(std::lround(glm::clamp(rgba.w, 0.0f, 1.0f) * 65535.0f));
    return unorm(rgba.x) | unorm(rgba.y) << 8 | unorm(rgba.z) << 16 | (a16 & 0xffu) << 24 |
           snorm(normal.x) << 32 | snorm(normal.y) << 40 | snorm(normal.z) << 48 | (a16 >> 8) << 56;
}
// What a packed word holds: its 16-bit alpha; straight colour and alpha; the normal.
inline uint32_t texel_alpha16(uint64_t w) {
    return uint32_t(w >> 24 & 0xffu) | uint32_t(w >> 56) << 8;
}
inline glm::vec4 texel_rgba(uint64_t w) {
    auto byte = [&](int k) { return float((w >> (8 * k)) & 0xffu); };
    return {byte(0) / 255.0f, byte(1) / 255.0f, byte(2) / 255.0f, float(texel_alpha16(w)) / 65535.0f};
}
inline glm::vec3 texel_normal(uint64_t w) {
    auto byte = [&](int k) { return float((w >> (8 * k)) & 0xffu); };
    return {(byte(4) - 128.0f) / 127.0f, (byte(5) - 128.0f) / 127.0f, (byte(6) - 128.0f) / 127.0f};
}
// Emission as GL's RGB9_E5 (EXT_texture_shared_exponent's rule: channels clamped to [0, 65408], the
// exponent of the largest, mantissas rounded to nearest), and back.
inline uint32_t pack_rgb9e5(glm::vec3 e) {
    constexpr float kMax = 65408.0f;                                               // (511 / 512) 2^16
    auto clamp = [](float v) { return v > 0.0f ? (v < kMax ? v : kMax) : 0.0f; };  // (NaN: 0)
    const glm::vec3 c(clamp(e.x), clamp(e.y), clamp(e.z));
    const float m = std::max({c.x, c.y, c.z});
    if (!(m > 0.0f)) return 0;
    int exp = std::max(-16, int(std::floor(std::log2(m)))) + 16;  // biased, B = 15, one above
    if (std::floor(m / std::ldexp(1.0f, exp - 24) + 0.5f) >= 512.0f) ++exp;
    const float scale = std::ldexp(1.0f, 24 - exp);
    auto q = [&](float v) { return uint32_t(std::min(511.0f, std::floor(v * scale + 0.5f))); };
    return q(c.x) | q(c.y) << 9 | q(c.z) << 18 | uint32_t(exp) << 27;
}
inline glm::vec3 unpack_rgb9e5(uint32_t w) {
    const float scale = std::bit_cast<float>(((w >> 27) + 103u) << 23);  // 2^(exponent - 15 - 9)
    return glm::vec3(float(w & 511u), float(w >> 9 & 511u), float(w >> 18 & 511u)) * scale;
}
// Keeps every level as its packed words and frees its float texels and normals (and emission, packed as
// RGB9_E5): 8 bytes a voxel instead of 28 (12 instead of 40 where it glows), what the renderers read either
// way (a renderer given an unpacked volume packs a copy of its own). The texels the renderers see do not
// change; the revision does, so that the renderers' caches are rebuilt on the words instead of their own
// copies. Throws Error when a level has no normals (build the pyramid first). Packing a packed volume does
// nothing; build_mip_pyramid on a packed volume unpacks level 0 and packs the new levels.
void pack_volume(Volume& volume);
// An unpacked level's words and (where it glows; else emptied) RGB9_E5 emission, what pack_volume keeps
// and what a renderer given an unpacked volume packs for itself (a voxel past the normals: no normal).
void pack_level(const VolumeLevel& level, std::vector<uint64_t>& words, std::vector<uint32_t>& emission9e5);
// A packed level's float texels and normals back from its words (the words' precision: 8-bit colour and
// normals, 16-bit alpha); an unpacked level as it is.
VolumeLevel unpacked_level(const VolumeLevel& level);
// The level in floats: itself where it is not packed, else unpacked into `storage`.
const VolumeLevel& float_level(const VolumeLevel& level, VolumeLevel& storage);
// Bytes a volume's levels hold (floats, words, emission).
size_t volume_bytes(const Volume& volume);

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

// The sampling rule: the cell's 8 texels mixed along x, then y, then w. (The CPU renderer's SIMD fetches
// follow it within float rounding.)
template <typename T>
inline T trilinear(const std::vector<T>& data, const TrilinearCell& c) {
    const T* p = data.data() + c.i000;
    T c00 = glm::mix(p[0], p[c.dx1], c.tx);
    T c10 = glm::mix(p[c.dy], p[c.dy + c.dx1], c.tx);
    T c01 = glm::mix(p[c.dz], p[c.dz + c.dx1], c.tx);
    T c11 = glm::mix(p[c.dz + c.dy], p[c.dz + c.dy + c.dx1], c.tx);
    return glm::mix(glm::mix(c00, c10, c.ty), glm::mix(c01, c11, c.ty), c.tz);
}

inline glm::vec4 sample_rgba(const VolumeLevel& l, glm::vec3 uvw) {
    return trilinear(l.rgba, trilinear_cell(l, uvw));
}

// What a texture generator may need from the scene: L0, the object length that level-0 alpha
// refers to (DESIGN section 6; by default the shell thickness over the depth resolution).
struct TextureContext {
    float thickness = 0.05f;
    float unit_length = 0.0f;              // 0: thickness / nz of the generated texture
    MipFilter filter = kDefaultMipFilter;  // the pyramid's
};

// Generators by spec "NAME:key=value...": uniform, fur. Deterministic for a given spec.
Volume generate_texture(const Params& params, const TextureContext& context);
std::vector<std::string> texture_generator_names();
std::vector<ParamInfo> texture_generator_params(const std::string& name);
// The keys with their ranges (meso textures).
std::vector<ParamDoc> texture_generator_docs(const std::string& name);
Volume make_texture(const std::string& spec, const TextureContext& context);
// Writes a texture's level 0 as a NRRD file (.nrrd: 4-channel float, gzip; straight colour and the alpha
// of a path of length `unit_length`, which the header records), which make_texture("FILE.nrrd") reads
// back to the same texels. Replaces `path` only with a complete file; throws Error naming it.
// Its normals go beside it, as NAME.normals.nrrd (3-vector float, gzip), for other tools to read.
void write_nrrd_texture(const Volume& volume, const std::string& path, float unit_length);
// Writes a texture's level 0 as OpenVDB (.vdb) or NanoVDB (.nvdb) grids: `density` (extinction per object
// unit, so that 1 - exp(-density L0) is the texel's alpha), `Cd` (straight colour), `normal` (unit, out of
// dense matter) and, where it glows, `emission` (radiance per unit of path); voxels of size `unit_length`.
// make_texture("FILE.vdb") reads it back to the same texels (alpha within float rounding).
void write_vdb_texture(const Volume& volume, const std::string& path, float unit_length);
// One of the two by the path's extension (.vdb, .nvdb, .nrrd); throws Error naming it otherwise.
void write_texture(const Volume& volume, const std::string& path, float unit_length);
// Whether a texture spec's name is a file (or a slice stack) rather than a generator.
bool is_texture_file(const std::string& name);
// What write_texture writes.
const std::vector<std::string>& texture_file_extensions();
// The size a spec generates, and its mip pyramid's level count.
struct TextureShape {
    int nx = 0, ny = 0, nz = 0;
    int level_count() const;
};
// The spec's generator name, keys and values checked without generating (everything make_texture
// would refuse, in milliseconds): the generator runs up to its volume's allocation.
TextureShape check_texture_spec(const std::string& spec);

}  // namespace meso
