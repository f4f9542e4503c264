// Volume storage and the mip pyramid (DESIGN section 7, paper section 5.2).
#include <glm/geometric.hpp>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstring>

#include "core/texel_array.h"
#include "meso/error.h"
#include "meso/volume.h"

#include <functional>

namespace meso {

uint64_t next_volume_revision() {
    static std::atomic<uint64_t> last{0};
    return ++last;
}

namespace {
// check_texture_spec runs a generator up to its first allocation: every generator reads and checks all
// of its keys before it makes its volume.
thread_local TextureShape* g_check_only = nullptr;
struct CheckOnlyStop {};
}  // namespace

int TextureShape::level_count() const {
    int n = 1;
    for (int x = nx, y = ny, z = nz; x > 1 || y > 1 || z > 1; ++n)
        x = std::max(1, x / 2), y = std::max(1, y / 2), z = std::max(1, z / 2);
    return n;
}

TextureShape check_texture_values(const std::function<void()>& generate) {
    TextureShape shape;
    g_check_only = &shape;
    try {
        generate();
    } catch (const CheckOnlyStop&) {
    } catch (...) {
        g_check_only = nullptr;
        throw;
    }
    g_check_only = nullptr;
    return shape;
}

Volume make_volume(int nx, int ny, int nz, const std::string& what) {
    if (nx <= 0 || ny <= 0 || nz <= 0)
        throw Error(what, "texture size must be positive, got " + std::to_string(nx) + "x" +
                              std::to_string(ny) + "x" + std::to_string(nz));
    const double voxels = double(nx) * double(ny) * double(nz);
    if (voxels > double(kMaxVoxels))
        throw Error(what, "texture of " + std::to_string(nx) + "x" + std::to_string(ny) + "x" +
                              std::to_string(nz) + " voxels is too large (at most " +
                              std::to_string(kMaxVoxels) + " voxels)");
    if (g_check_only) {
        *g_check_only = {nx, ny, nz};
        throw CheckOnlyStop{};
    }
    Volume v;
    v.revision = next_volume_revision();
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

void build_mip_pyramid(Volume& v) {
    v.levels.resize(1);
    if (!v.levels[0].emission.empty() && v.levels[0].emission.size() != v.levels[0].voxel_count())
        throw Error("texture", "emission size does not match the texture");
    v.levels[0].layer_length = 1.0f;
    compute_alpha_normals(v.levels[0]);
    while (v.levels.back().nx > 1 || v.levels.back().ny > 1 || v.levels.back().nz > 1) {
        v.levels.push_back(reduce(v.levels.back()));
        compute_alpha_normals(v.levels.back());
    }
    v.revision = next_volume_revision();
}

}  // namespace meso
