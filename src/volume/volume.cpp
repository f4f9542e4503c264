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

const char* to_string(MipFilter f) {
    return f == MipFilter::Paper ? "paper" : "matched";
}

MipFilter parse_mip_filter(const std::string& text) {
    if (text == "paper") return MipFilter::Paper;
    if (text == "matched") return MipFilter::Matched;
    throw Error("filter", "expected matched or paper, got '" + text + "'");
}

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

namespace {
// The gradient of alpha at every voxel of l (d alpha / d(u, v, w) by central differences; wider where
// it is flat next to matter, see compute_alpha_normals); zero where flat.
std::vector<glm::vec3> alpha_gradients(const VolumeLevel& l) {
    std::vector<glm::vec3> out(l.voxel_count(), glm::vec3(0.0f));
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
                // Flat alpha (uniform media, empty space) has no surface orientation.
                if (glm::length(g) > flat) out[l.index(x, y, z)] = g;
            }
    return out;
}
}  // namespace

void compute_alpha_normals(VolumeLevel& l) {
    // One spare texel: trilinear reads a normal as 16 bytes, 4 past the last one's end.
    fill_texels(l.normals, l.voxel_count() + 1, glm::vec3(0.0f));
    const std::vector<glm::vec3> g = alpha_gradients(l);
    for (size_t i = 0; i < g.size(); ++i)
        if (g[i] != glm::vec3(0.0f)) l.normals[i] = -glm::normalize(g[i]);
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

// The colour of each clear black voxel (0, 0, 0, 0: what make_volume leaves) next to matter made the mean
// of its neighbours' colours, weighted by their opacity. A clear voxel's colour is never seen by itself, but
// trilinear sampling mixes straight colours: a clear neighbour left black darkens the colour of every sample
// near a surface (a dark fringe round every strand at level 0, which the coarser levels, averaging colour by
// opacity, did not have: filtered fur came out brighter than fur seen from near).
void bleed_colour(VolumeLevel& l) {
    const std::vector<glm::vec4> src = l.rgba;
    for (int z = 0; z < l.nz; ++z)
        for (int y = 0; y < l.ny; ++y)
            for (int x = 0; x < l.nx; ++x) {
                glm::vec4& t = l.rgba[l.index(x, y, z)];
                if (t != glm::vec4(0.0f)) continue;  // (a colour given to a clear voxel is kept)
                glm::vec3 sum(0.0f);
                float weight = 0.0f;
                for (int dz = -1; dz <= 1; ++dz) {
                    const int zz = z + dz;
                    if (zz < 0 || zz >= l.nz) continue;
                    for (int dy = -1; dy <= 1; ++dy)
                        for (int dx = -1; dx <= 1; ++dx) {
                            const int xx = (x + dx + l.nx) % l.nx, yy = (y + dy + l.ny) % l.ny;
                            const glm::vec4 n = src[l.index(xx, yy, zz)];
                            sum += n.w * glm::vec3(n), weight += n.w;
                        }
                }
                if (weight > 0.0f) t = glm::vec4(sum / weight, 0.0f);
            }
}

// A level of nx x ny x nz made directly from level 0 (the matched filter): each of its voxels covers
// fx x fy x fz level-0 voxels. Along w its texels reproduce the mean over the covered level-0 columns
// of what a ray coming down from the top of the texture sees: the share of them that reaches each of
// its layers, E[T(above)], and what they add there. A layer's opacity is the share of the rays reaching
// it that it stops, 1 - E[T(below it)] / E[T(above it)]; its colour what the rays it stops see,
// E[T(above) a c] / (E[T(above)] - E[T(below)]); its emission E[T(above) e] / E[T(above)]. (Averaging
// the opacities instead, as the paper's filter does, treats matter that stands in columns, strands or
// threads, as spread evenly: it then hides what the gaps between them show, and the image brightens.)
// Where no ray from the top reaches a voxel, the paper's average of the covered opacities and colours.
VolumeLevel reduce_matched(const VolumeLevel& s, const std::vector<glm::vec3>& grads, int nx, int ny, int nz,
                           float layer_length) {
    VolumeLevel d;
    d.nx = nx, d.ny = ny, d.nz = nz, d.layer_length = layer_length;
    fill_texels(d.rgba, d.voxel_count(), glm::vec4(0.0f));
    const bool glow = !s.emission.empty();
    if (glow) d.emission.assign(d.voxel_count(), glm::vec3(0.0f));
    const int fx = s.nx / nx, fy = s.ny / ny, fz = s.nz / nz;
    const size_t layers = size_t(nz);
    std::vector<double> above(layers), below(layers), alpha_sum(layers);
    std::vector<glm::dvec3> colour(layers), straight(layers), premul(layers), emitted(layers), normal(layers);
    std::vector<double> oriented(layers), unoriented(layers), lengths(layers);
    fill_texels(d.normals, d.voxel_count() + 1, glm::vec3(0.0f));  // (one spare: compute_alpha_normals)
    for (int y = 0; y < ny; ++y)
        for (int x = 0; x < nx; ++x) {
            std::fill(above.begin(), above.end(), 0.0), std::fill(below.begin(), below.end(), 0.0);
            std::fill(alpha_sum.begin(), alpha_sum.end(), 0.0);
            std::fill(colour.begin(), colour.end(), glm::dvec3(0.0));
            std::fill(straight.begin(), straight.end(), glm::dvec3(0.0));
            std::fill(premul.begin(), premul.end(), glm::dvec3(0.0));
            std::fill(emitted.begin(), emitted.end(), glm::dvec3(0.0));
            std::fill(normal.begin(), normal.end(), glm::dvec3(0.0));
            std::fill(oriented.begin(), oriented.end(), 0.0),
                std::fill(unoriented.begin(), unoriented.end(), 0.0);
            std::fill(lengths.begin(), lengths.end(), 0.0);
            for (int sy = y * fy; sy < (y + 1) * fy; ++sy)
                for (int sx = x * fx; sx < (x + 1) * fx; ++sx) {
                    double T = 1.0;
                    for (int Z = nz - 1; Z >= 0; --Z) {
                        above[size_t(Z)] += T;
                        for (int sz = (Z + 1) * fz - 1; sz >= Z * fz; --sz) {
                            const size_t i = s.index(sx, sy, sz);
                            glm::vec4 c = s.rgba[i];
                            if (glow) emitted[size_t(Z)] += T * glm::dvec3(s.emission[i]);
                            colour[size_t(Z)] += T * double(c.w) * glm::dvec3(c);
                            premul[size_t(Z)] += double(c.w) * glm::dvec3(c);
                            straight[size_t(Z)] += glm::dvec3(c);
                            alpha_sum[size_t(Z)] += double(c.w);
                            // The normal: the sum of the gradients over the sum of their lengths (the
                            // direction of the filtered alpha's gradient, the length their coherence).
                            const glm::vec3 g = grads[i];
                            if (g != glm::vec3(0.0f))
                                normal[size_t(Z)] -= glm::dvec3(g), oriented[size_t(Z)] += double(c.w),
                                    lengths[size_t(Z)] += double(glm::length(g));
                            else
                                unoriented[size_t(Z)] += double(c.w);
                            T *= 1.0 - double(c.w);
                        }
                        below[size_t(Z)] += T;
                    }
                }
            const double n = double(fx) * double(fy) * double(fz);
            for (int Z = 0; Z < nz; ++Z) {
                const size_t z = size_t(Z);
                glm::vec4 out;
                const double stopped = above[z] - below[z];
                // (1e-6 of the columns: below that, the ratio is rounding)
                if (above[z] > 1e-6 * double(fx) * double(fy) && stopped > 0.0) {
                    out = glm::vec4(glm::vec3(colour[z] / stopped), float(stopped / above[z]));
                } else if (above[z] > 1e-6 * double(fx) * double(fy)) {
                    out = glm::vec4(glm::vec3(straight[z] / n), 0.0f);  // reached, and clear
                } else {
                    // Unreached from the top: the paper's average (the opacity of fz layers of the mean).
                    const double a = alpha_sum[z] / n;
                    const glm::vec3 c = glm::vec3(a > 0.0 ? premul[z] / alpha_sum[z] : straight[z] / n);
                    out = glm::vec4(c, float(1.0 - std::pow(1.0 - std::min(a, 1.0), double(fz))));
                }
                d.rgba[d.index(x, y, Z)] = out;
                // The mean of the oriented normals, its length their coherence (object_normal); none
                // where most of the matter has no orientation.
                if (oriented[z] > unoriented[z] && lengths[z] > 0.0)
                    d.normals[d.index(x, y, Z)] = glm::vec3(normal[z] / lengths[z]);
                if (glow && above[z] > 0.0) d.emission[d.index(x, y, Z)] = glm::vec3(emitted[z] / above[z]);
            }
        }
    return d;
}

}  // namespace

void build_mip_pyramid(Volume& v) {
    v.levels.resize(1);
    if (!v.levels[0].emission.empty() && v.levels[0].emission.size() != v.levels[0].voxel_count())
        throw Error("texture", "emission size does not match the texture");
    v.levels[0].layer_length = 1.0f;
    bleed_colour(v.levels[0]);
    compute_alpha_normals(v.levels[0]);
    const std::vector<glm::vec3> grads =
        v.filter == MipFilter::Matched ? alpha_gradients(v.levels[0]) : std::vector<glm::vec3>();
    while (v.levels.back().nx > 1 || v.levels.back().ny > 1 || v.levels.back().nz > 1) {
        VolumeLevel next = reduce(v.levels.back());
        const bool matched = v.filter == MipFilter::Matched;
        if (matched) next = reduce_matched(v.levels[0], grads, next.nx, next.ny, next.nz, next.layer_length);
        bleed_colour(next);
        v.levels.push_back(std::move(next));
        if (!matched) compute_alpha_normals(v.levels.back());
    }
    v.finer_levels = v.filter == MipFilter::Matched ? 1.0f : 0.0f;
    v.revision = next_volume_revision();
}

}  // namespace meso
