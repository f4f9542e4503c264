// Volume storage and the mip pyramid (DESIGN section 7, paper section 5.2).
#include <glm/geometric.hpp>

#include <algorithm>
#include <cstdint>
#include <cstring>
#if defined(__linux__)
#include <sys/mman.h>
#endif

#include "meso/error.h"
#include "meso/volume.h"

namespace meso {

namespace {

// Fills v with n copies of value. A large texel array asks for 2 MB pages first (Linux, where
// transparent huge pages are on "madvise"): a trilinear cell reads 4 rows far apart in a level of
// hundreds of MB, and with 4 kB pages nearly every cell missed the TLB.
template <typename T>
void fill_texels(std::vector<T>& v, size_t n, const T& value) {
    v.clear();
#if defined(__linux__)
    constexpr size_t kHuge = size_t(2) << 20;
    if (n * sizeof(T) >= 2 * kHuge) {
        v.shrink_to_fit();
        v.reserve(n);  // allocated, not yet touched
        const uintptr_t begin = (reinterpret_cast<uintptr_t>(v.data()) + kHuge - 1) & ~(kHuge - 1);
        const uintptr_t end = (reinterpret_cast<uintptr_t>(v.data() + n)) & ~(kHuge - 1);
        if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);  // a hint
    }
#endif
    v.assign(n, value);
}

}  // namespace

Volume make_volume(int nx, int ny, int nz, const std::string& what) {
    if (nx <= 0 || ny <= 0 || nz <= 0)
        throw Error(what, "texture size must be positive, got " + std::to_string(nx) + "x" +
                              std::to_string(ny) + "x" + std::to_string(nz));
    const double voxels = double(nx) * double(ny) * double(nz);
    if (voxels > double(kMaxVoxels))
        throw Error(what, "texture of " + std::to_string(nx) + "x" + std::to_string(ny) + "x" +
                              std::to_string(nz) + " voxels is too large (at most " +
                              std::to_string(kMaxVoxels) + " voxels)");
    Volume v;
    VolumeLevel l;
    l.nx = nx, l.ny = ny, l.nz = nz;
    fill_texels(l.rgba, l.voxel_count(), glm::vec4(0.0f));
    v.levels.push_back(std::move(l));
    return v;
}

void compute_alpha_normals(VolumeLevel& l) {
    // One spare texel: trilinear reads a normal as 16 bytes, 4 past the last one's end.
    fill_texels(l.normals, l.voxel_count() + 1, glm::vec3(0.0f));
    auto alpha = [&](int x, int y, int z) { return l.rgba[l.index(x, y, z)].w; };
    auto wrap = [](int i, int n) { return ((i % n) + n) % n; };
    const float flat = 1e-3f * float(std::max({l.nx, l.ny, l.nz}));
    // d alpha / d(u, v, w) by differences r voxels either side (u and v wrap, w clamps).
    auto gradient = [&](int x, int y, int z, int r) {
        const int xm = wrap(x - r, l.nx), xp = wrap(x + r, l.nx), ym = wrap(y - r, l.ny),
                  yp = wrap(y + r, l.ny);
        const int zm = std::max(z - r, 0), zp = std::min(z + r, l.nz - 1);
        return glm::vec3((alpha(xp, y, z) - alpha(xm, y, z)) * float(l.nx) / float(2 * r),
                         (alpha(x, yp, z) - alpha(x, ym, z)) * float(l.ny) / float(2 * r),
                         zp > zm ? (alpha(x, y, zp) - alpha(x, y, zm)) * float(l.nz) / float(zp - zm) : 0.0f);
    };
    for (int z = 0; z < l.nz; ++z)
        for (int y = 0; y < l.ny; ++y)
            for (int x = 0; x < l.nx; ++x) {
                glm::vec3 g = gradient(x, y, z, 1);
                // Inside matter a few voxels past its surface alpha is flat; the wider differences give
                // such a voxel the surface's orientation, so a sample that steps past the one-voxel
                // ramp (every few voxels at the paper's sample counts) is lit as that surface, not as
                // an isotropic medium (which showed as a colour shift over whole tree crowns).
                for (int r = 2; r <= 3 && glm::length(g) <= flat && alpha(x, y, z) > 0.0f; ++r)
                    g = gradient(x, y, z, r);
                const float len = glm::length(g);
                // Flat alpha (uniform media, empty space) has no surface orientation.
                if (len > flat) l.normals[l.index(x, y, z)] = -g / len;
            }
}

namespace {
// Summed counts of the bricks b (index as in VolumeLevel::occupied) with counted(b), as occupied_sum.
template <typename Counted>
void summed_bricks(const VolumeLevel& l, std::vector<uint32_t>& sum, Counted counted) {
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

void compute_occupancy(VolumeLevel& l) {
    const int B = 1 << kBrickShift;
    l.bx = (l.nx + B - 1) / B, l.by = (l.ny + B - 1) / B, l.bz = (l.nz + B - 1) / B;
    l.occupied.assign(size_t(l.bx) * size_t(l.by) * size_t(l.bz) + kBrickPadding, kBrickEmpty);
    const bool glow = !l.emission.empty();
    // The layer table: the column with the least alpha, the level's background medium if it has one.
    // Layered bricks need the 16-byte reads whose lerps match trilinear's bit for bit (SSE), normals,
    // and no emission.
    l.layer_rgba.clear(), l.layer_normals.clear();
    l.layer_one_colour = l.layer_no_normals = false;
#if defined(__SSE2__)
    const bool layered = !glow && l.normals.size() >= l.voxel_count();
#else
    const bool layered = false;
#endif
    if (layered) {
        size_t best = 0;
        float least = INFINITY;
        for (int y = 0; y < l.ny; ++y)
            for (int x = 0; x < l.nx; ++x) {
                float sum = 0.0f;
                for (int z = 0; z < l.nz; ++z) sum += l.rgba[l.index(x, y, z)].w;
                if (sum < least) least = sum, best = l.index(x, y, 0);
            }
        const size_t layer = size_t(l.nx) * size_t(l.ny);
        for (int z = 0; z < l.nz; ++z) {
            l.layer_rgba.push_back(l.rgba[best + size_t(z) * layer]);
            l.layer_normals.push_back(l.normals[best + size_t(z) * layer]);
        }
        l.layer_normals.push_back(glm::vec3(0.0f));  // the spare texel
        l.layer_one_colour = l.layer_no_normals = true;
        for (int z = 0; z < l.nz; ++z) {
            const glm::vec3 c(l.layer_rgba[size_t(z)]), c0(l.layer_rgba[0]);
            l.layer_one_colour = l.layer_one_colour && std::memcmp(&c, &c0, sizeof c) == 0;
            l.layer_no_normals = l.layer_no_normals && l.layer_normals[size_t(z)] == glm::vec3(0.0f);
        }
    }
    auto same = [](const auto& a, const auto& b) { return std::memcmp(&a, &b, sizeof a) == 0; };
    for (int bz = 0; bz < l.bz; ++bz)
        for (int by = 0; by < l.by; ++by)
            for (int bx = 0; bx < l.bx; ++bx) {
                bool any = false, table = layered;
                // The brick grown by one voxel on every side (a cell reaches one voxel past its corner).
                for (int z = std::max(0, bz * B - 1); z <= std::min(l.nz - 1, bz * B + B); ++z)
                    for (int y = by * B - 1; y <= by * B + B; ++y)
                        for (int x = bx * B - 1; x <= bx * B + B; ++x) {
                            const int wx = (x % l.nx + l.nx) % l.nx, wy = (y % l.ny + l.ny) % l.ny;
                            const size_t i = l.index(wx, wy, z);
                            any = any || l.rgba[i].w > 0.0f || (glow && l.emission[i] != glm::vec3(0.0f));
                            table = table && same(l.rgba[i], l.layer_rgba[size_t(z)]) &&
                                    same(l.normals[i], l.layer_normals[size_t(z)]);
                        }
                l.occupied[(size_t(bz) * size_t(l.by) + size_t(by)) * size_t(l.bx) + size_t(bx)] =
                    !any    ? kBrickEmpty
                    : table ? kBrickLayered
                            : kBrickMixed;
            }
    summed_bricks(l, l.occupied_sum, [&](size_t b) { return l.occupied[b] != kBrickEmpty; });
}

namespace {

// Level k+1 from level k: the two layers along w composited top over bottom with the opacity
// equation, then the four combined columns averaged in u and v, colour weighted by opacity.
VolumeLevel reduce(const VolumeLevel& s) {
    VolumeLevel d;
    d.nx = std::max(1, s.nx / 2), d.ny = std::max(1, s.ny / 2), d.nz = std::max(1, s.nz / 2);
    const bool halve_w = s.nz > 1;
    d.layer_length = s.layer_length * (halve_w ? 2.0f : 1.0f);
    fill_texels(d.rgba, d.voxel_count(), glm::vec4(0.0f));
    const bool glow = !s.emission.empty();
    if (glow) d.emission.resize(d.voxel_count());
    for (int z = 0; z < d.nz; ++z)
        for (int y = 0; y < d.ny; ++y)
            for (int x = 0; x < d.nx; ++x) {
                glm::vec3 premul(0.0f), straight(0.0f), emitted(0.0f);
                float alpha = 0.0f;
                const int cols_x = s.nx > 1 ? 2 : 1, cols_y = s.ny > 1 ? 2 : 1;
                for (int dy = 0; dy < cols_y; ++dy)
                    for (int dx = 0; dx < cols_x; ++dx) {
                        int sx = 2 * x + dx, sy = 2 * y + dy;
                        glm::vec4 c;
                        if (halve_w) {
                            glm::vec4 bot = s.rgba[s.index(sx, sy, 2 * z)],
                                      top = s.rgba[s.index(sx, sy, 2 * z + 1)];
                            // Emission over the doubled length: the top layer's, plus the bottom's seen
                            // through the top.
                            if (glow)
                                emitted += s.emission[s.index(sx, sy, 2 * z + 1)] +
                                           (1.0f - top.w) * s.emission[s.index(sx, sy, 2 * z)];
                            float a = 1.0f - (1.0f - top.w) * (1.0f - bot.w);
                            glm::vec3 p = glm::vec3(top) * top.w + (1.0f - top.w) * bot.w * glm::vec3(bot);
                            c = glm::vec4(a > 0.0f ? p / a : 0.5f * (glm::vec3(top) + glm::vec3(bot)), a);
                        } else {
                            c = s.rgba[s.index(sx, sy, z)];
                            if (glow) emitted += s.emission[s.index(sx, sy, z)];
                        }
                        premul += glm::vec3(c) * c.w;
                        straight += glm::vec3(c);
                        alpha += c.w;
                    }
                const float n = float(cols_x * cols_y);
                d.rgba[d.index(x, y, z)] = glm::vec4(alpha > 0.0f ? premul / alpha : straight / n, alpha / n);
                if (glow) d.emission[d.index(x, y, z)] = emitted / n;
            }
    return d;
}

}  // namespace

void compute_dense_cells(VolumeLevel& l) {
    // Dense voxels grown towards lower coordinates by one along each axis in turn (x and y wrap, z
    // clamps: the cell's upper corners as trilinear_cell finds them), then packed to bits.
    std::vector<uint8_t> d(l.voxel_count()), e(l.voxel_count());
    for (size_t i = 0; i < d.size(); ++i) d[i] = l.alpha8[i] >= kDenseAlpha8;
    // to = from or from's upper neighbour along one axis (dx, dy, dz: one of them 1).
    auto grow = [&](const std::vector<uint8_t>& from, std::vector<uint8_t>& to, int dx, int dy, int dz) {
        for (int z = 0; z < l.nz; ++z)
            for (int y = 0; y < l.ny; ++y)
                for (int x = 0; x < l.nx; ++x)
                    to[l.index(x, y, z)] =
                        from[l.index(x, y, z)] |
                        from[l.index((x + dx) % l.nx, (y + dy) % l.ny, std::min(z + dz, l.nz - 1))];
    };
    grow(d, e, 1, 0, 0), grow(e, d, 0, 1, 0), grow(d, e, 0, 0, 1);
    fill_texels(l.dense_cells, (d.size() + 31) / 32, uint32_t(0));
    std::vector<uint8_t> dense_brick(l.occupied.size(), 0);  // the bricks holding a dense cell
    for (int z = 0; z < l.nz; ++z)
        for (int y = 0; y < l.ny; ++y)
            for (int x = 0; x < l.nx; ++x) {
                const size_t i = l.index(x, y, z);
                if (!e[i]) continue;
                l.dense_cells[i >> 5] |= 1u << (i & 31);
                dense_brick[brick_index(l, x, y, z)] = 1;
            }
    summed_bricks(l, l.dense_sum, [&](size_t b) { return dense_brick[b] != 0; });
}

void build_mip_pyramid(Volume& v) {
    v.levels.resize(1);
    if (!v.levels[0].emission.empty() && v.levels[0].emission.size() != v.levels[0].voxel_count())
        throw Error("texture", "emission size does not match the texture");
    v.levels[0].layer_length = 1.0f;
    compute_alpha_normals(v.levels[0]);
    compute_occupancy(v.levels[0]);
    while (v.levels.back().nx > 1 || v.levels.back().ny > 1 || v.levels.back().nz > 1) {
        v.levels.push_back(reduce(v.levels.back()));
        compute_alpha_normals(v.levels.back());
        compute_occupancy(v.levels.back());
    }
    for (VolumeLevel& l : v.levels) {
        fill_texels(l.alpha8, l.rgba.size() + kBrickPadding, uint8_t(0));  // padded for 32-bit gathers
        for (size_t i = 0; i < l.rgba.size(); ++i)
            l.alpha8[i] = uint8_t(std::lround(std::clamp(l.rgba[i].w, 0.0f, 1.0f) * 255.0f));
        compute_dense_cells(l);
        fill_texels(l.surface8, l.voxel_count(), uint64_t(0));
        for (size_t i = 0; i < l.surface8.size(); ++i)
            l.surface8[i] = pack_surface8(glm::vec3(l.rgba[i]), l.normals[i]);
    }
}

}  // namespace meso
