// The CPU renderer's caches of a texture (texels.h): built from the public texels once per volume
// revision and shared by the renderers that draw it.
#include "render/cpu/texels.h"

#include <algorithm>
#include <cstring>
#include <map>
#include <mutex>
#include <string>
#include <utility>

#include "core/parallel.h"
#include "core/texel_array.h"
#include "meso/error.h"

namespace meso::cpu {

namespace {
// Summed counts of the bricks b (index as in CpuLevel::occupied) with counted(b), as occupied_sum.
template <typename Counted>
void summed_bricks(const CpuLevel& l, std::vector<uint32_t>& sum, Counted counted) {
    const size_t sy = size_t(l.bx) + 1, sz = sy * (size_t(l.by) + 1);
    sum.assign(sz * (size_t(l.bz) + 1), 0);
    for (size_t z = 1; z <= size_t(l.bz); ++z)
        for (size_t y = 1; y <= size_t(l.by); ++y)
            for (size_t x = 1; x <= size_t(l.bx); ++x) {
                const uint32_t here = counted(((z - 1) * size_t(l.by) + (y - 1)) * size_t(l.bx) + (x - 1));
                auto S = [&](size_t i, size_t j, size_t k) { return sum[i + j * sy + k * sz]; };
                sum[x + y * sy + z * sz] = here + S(x - 1, y, z) + S(x, y - 1, z) + S(x, y, z - 1) -
                                           S(x - 1, y - 1, z) - S(x - 1, y, z - 1) - S(x, y - 1, z - 1) +
                                           S(x - 1, y - 1, z - 1);
            }
}
}  // namespace

void compute_occupancy(CpuLevel& l) {
    const int B = 1 << kBrickShift;
    l.bx = (l.nx + B - 1) / B, l.by = (l.ny + B - 1) / B, l.bz = (l.nz + B - 1) / B;
    l.occupied.assign(size_t(l.bx) * size_t(l.by) * size_t(l.bz) + kBrickPadding, kBrickEmpty);
    const bool glow = !l.emission.empty();
    const std::span<const uint64_t> w = l.texel8;
    // The layer table: the column with the least alpha, the level's background medium if it has one,
    // as its words hold it. Layered bricks need the 16-byte reads of the table (SSE) and no emission.
    l.layer_rgba.clear(), l.layer_normals.clear(), l.layer_g.clear(), l.layer_cum.clear();
    l.layer_one_colour = l.layer_no_normals = false;
    std::vector<uint64_t> table;
#if defined(__SSE2__)
    const bool layered = !glow;
#else
    const bool layered = false;
#endif
    if (layered) {
        size_t best = 0;
        uint64_t least = UINT64_MAX;
        for (int y = 0; y < l.ny; ++y)
            for (int x = 0; x < l.nx; ++x) {
                uint64_t sum = 0;  // the column's 16-bit alphas
                for (int z = 0; z < l.nz; ++z) sum += texel_alpha16(w[l.index(x, y, z)]);
                if (sum < least) least = sum, best = l.index(x, y, 0);
            }
        const size_t layer = size_t(l.nx) * size_t(l.ny);
        for (int z = 0; z < l.nz; ++z) {
            const uint64_t t = w[best + size_t(z) * layer];
            table.push_back(t);
            l.layer_rgba.push_back(texel_rgba(t));
            l.layer_normals.push_back(texel_normal(t));
        }
        l.layer_normals.push_back(glm::vec3(0.0f));  // the spare texel
        l.layer_one_colour = l.layer_no_normals = true;
        constexpr uint64_t kColour = 0xffffffull, kNormal = 0xffffffull << 32, kNoNormal = 0x808080ull << 32;
        for (int z = 0; z < l.nz; ++z) {
            l.layer_one_colour = l.layer_one_colour && (table[size_t(z)] & kColour) == (table[0] & kColour);
            l.layer_no_normals = l.layer_no_normals && (table[size_t(z)] & kNormal) == kNoNormal;
        }
        // (None where a layer is opaque: its samples' opacity is 1 at any step, which no finite g gives,
        // and an infinite one would swamp the sums of the others.)
        bool clear = true;
        for (int z = 0; z < l.nz; ++z) clear = clear && l.layer_rgba[size_t(z)].w < 1.0f;
        if (clear) {
            for (int z = 0; z < l.nz; ++z) l.layer_g.push_back(std::log2(1.0f - l.layer_rgba[size_t(z)].w));
            l.layer_cum.push_back(0.0f);
            for (int z = 1; z < l.nz; ++z)
                l.layer_cum.push_back(l.layer_cum.back() +
                                      0.5f * (l.layer_g[size_t(z - 1)] + l.layer_g[size_t(z)]));
        }
    }
    for (int bz = 0; bz < l.bz; ++bz)
        for (int by = 0; by < l.by; ++by)
            for (int bx = 0; bx < l.bx; ++bx) {
                bool any = false, in_table = layered;
                // The brick grown by one voxel on every side (a cell reaches one voxel past its corner).
                for (int z = std::max(0, bz * B - 1); z <= std::min(l.nz - 1, bz * B + B); ++z)
                    for (int y = by * B - 1; y <= by * B + B; ++y)
                        for (int x = bx * B - 1; x <= bx * B + B; ++x) {
                            const int wx = (x % l.nx + l.nx) % l.nx, wy = (y % l.ny + l.ny) % l.ny;
                            const size_t i = l.index(wx, wy, z);
                            any = any || (w[i] & kTexel8Alpha) != 0 || (glow && l.emission[i] != 0);
                            in_table = in_table && w[i] == table[size_t(z)];
                        }
                l.occupied[(size_t(bz) * size_t(l.by) + size_t(by)) * size_t(l.bx) + size_t(bx)] =
                    !any       ? kBrickEmpty
                    : in_table ? kBrickLayered
                               : kBrickMixed;
            }
    summed_bricks(l, l.occupied_sum, [&](size_t b) { return l.occupied[b] != kBrickEmpty; });
}

namespace {

// The cells whose lower corner is voxel i and one of whose corners is marked in `mark` (one byte a
// voxel): the marks grown towards lower coordinates by one along each axis in turn (x and y wrap, z
// clamps: the cell's upper corners as trilinear_cell finds them), packed to bits as dense_cells.
std::vector<uint8_t> grow_to_cells(const CpuLevel& l, std::vector<uint8_t> mark,
                                   std::vector<uint32_t>& bits) {
    std::vector<uint8_t> e(l.voxel_count());
    // to = from or from's upper neighbour along one axis (dx, dy, dz: one of them 1).
    auto grow = [&](const std::vector<uint8_t>& from, std::vector<uint8_t>& to, int dx, int dy, int dz) {
        for (int z = 0; z < l.nz; ++z)
            for (int y = 0; y < l.ny; ++y)
                for (int x = 0; x < l.nx; ++x)
                    to[l.index(x, y, z)] =
                        from[l.index(x, y, z)] |
                        from[l.index((x + dx) % l.nx, (y + dy) % l.ny, std::min(z + dz, l.nz - 1))];
    };
    grow(mark, e, 1, 0, 0), grow(e, mark, 0, 1, 0), grow(mark, e, 0, 0, 1);
    fill_texels(bits, (e.size() + 31) / 32, uint32_t(0));
    for (size_t i = 0; i < e.size(); ++i)
        if (e[i]) bits[i >> 5] |= 1u << (i & 31);
    return e;
}

}  // namespace

void compute_dense_cells(CpuLevel& l) {
    std::vector<uint8_t> d(l.voxel_count());
    for (size_t i = 0; i < d.size(); ++i) d[i] = l.alpha8[i] >= kDenseAlpha8;
    const std::vector<uint8_t> e = grow_to_cells(l, std::move(d), l.dense_cells);
    std::vector<uint8_t> dense_brick(l.occupied.size(), 0);  // the bricks holding a dense cell
    for (int z = 0; z < l.nz; ++z)
        for (int y = 0; y < l.ny; ++y)
            for (int x = 0; x < l.nx; ++x)
                if (e[l.index(x, y, z)]) dense_brick[brick_index(l, x, y, z)] = 1;
    summed_bricks(l, l.dense_sum, [&](size_t b) { return dense_brick[b] != 0; });
}

void compute_live_cells(CpuLevel& l) {
    std::vector<uint8_t> a(l.voxel_count());
    for (size_t i = 0; i < a.size(); ++i) a[i] = (l.texel8[i] & kTexel8Alpha) != 0;
    grow_to_cells(l, std::move(a), l.live_cells);
}

namespace {

// texel8: the packed level's words, or a copy of an unpacked level packed.
void take_words(CpuLevel& l) {
    const VolumeLevel& v = l.texels;
    if (v.packed()) {
        l.texel8 = v.words, l.emission = v.emission9e5;
        return;
    }
    pack_level(v, l.own_texel8, l.own_emission);
    l.texel8 = l.own_texel8, l.emission = l.own_emission;
}

// alpha8 (the words' 16-bit alpha rounded to 8 bits), the dense cells and the live cells of one level
// (after its occupancy).
void compute_8bit_copies(CpuLevel& l) {
    fill_texels(l.alpha8, l.voxel_count() + kBrickPadding, uint8_t(0));  // padded for 32-bit gathers
    for (size_t i = 0; i < l.voxel_count(); ++i)
        l.alpha8[i] = uint8_t((texel_alpha16(l.texel8[i]) * 255u + 32767u) / 65535u);
    compute_dense_cells(l);
    compute_live_cells(l);
}

}  // namespace

std::shared_ptr<VolumeCache> build_volume_cache(const Volume& volume) {
    for (size_t k = 0; k < volume.levels.size(); ++k) {
        const VolumeLevel& l = volume.levels[k];
        const std::string level = "texture level " + std::to_string(k);
        const size_t held = l.packed() ? l.words.size() : l.rgba.size();
        if (l.nx <= 0 || l.ny <= 0 || l.nz <= 0 || held != l.voxel_count())
            throw Error(level, "holds " + std::to_string(held) + " texels for " + std::to_string(l.nx) + "x" +
                                   std::to_string(l.ny) + "x" + std::to_string(l.nz));
        if (!l.packed() && l.normals.size() < l.voxel_count())
            throw Error(level, "has no normals (build_mip_pyramid makes them, and the mip levels)");
        if ((!l.emission.empty() && l.emission.size() != l.voxel_count()) ||
            (!l.emission9e5.empty() && l.emission9e5.size() != l.voxel_count()))
            throw Error(level, "emission does not match the texels");
    }
    auto cache = std::make_shared<VolumeCache>();
    cache->revision = volume.revision;
    cache->levels.reserve(volume.levels.size());
    for (const VolumeLevel& l : volume.levels) cache->levels.emplace_back(l);
    // Levels are independent: one task each (the first, the largest, bounds the time).
    parallel_for(
        cache->levels.size(),
        [&](size_t k) {
            take_words(cache->levels[k]);
            compute_occupancy(cache->levels[k]);
            compute_8bit_copies(cache->levels[k]);
        },
        1);
    return cache;
}

namespace {
template <typename T>
size_t bytes_of(const std::vector<T>& v) {
    return v.capacity() * sizeof(T);
}
}  // namespace

size_t volume_cache_bytes(const VolumeCache& cache) {
    size_t n = 0;
    for (const CpuLevel& l : cache.levels)
        n += bytes_of(l.occupied) + bytes_of(l.occupied_sum) + bytes_of(l.layer_rgba) + bytes_of(l.layer_g) +
             bytes_of(l.layer_cum) + bytes_of(l.layer_normals) + bytes_of(l.alpha8) +
             bytes_of(l.dense_cells) + bytes_of(l.dense_sum) + bytes_of(l.own_texel8) +
             bytes_of(l.own_emission) + bytes_of(l.live_cells);
    return n;
}

std::shared_ptr<const VolumeCache> volume_cache(const Volume& volume) {
    if (volume.revision == 0 || volume.levels.empty()) return build_volume_cache(volume);
    // Keyed by the revision and where the levels live: a copy of a volume (same revision, its own
    // texels) gets caches of its own; a moved volume keeps its texels and its caches.
    using Key = std::pair<uint64_t, const void*>;
    static std::mutex mutex;
    static std::map<Key, std::weak_ptr<const VolumeCache>> shared;
    const Key key{volume.revision, volume.levels.data()};
    std::lock_guard<std::mutex> lock(mutex);
    for (auto it = shared.begin(); it != shared.end();)
        it = it->second.expired() ? shared.erase(it) : std::next(it);
    if (auto found = shared[key].lock()) return found;
    std::shared_ptr<const VolumeCache> built = build_volume_cache(volume);
    shared[key] = built;
    return built;
}

}  // namespace meso::cpu
