// Volume storage and the mip pyramid (DESIGN section 7, paper section 5.2).
#include <glm/geometric.hpp>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstring>

#include "core/parallel.h"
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
    parallel_for(size_t(l.nz), [&](size_t layer) {  // (each voxel its own: the same at any thread count)
        const int z = int(layer);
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
    });
    return out;
}

// Unit normals against the gradients g (zero where g is).
void set_normals(VolumeLevel& l, const std::vector<glm::vec3>& g) {
    // One spare texel: trilinear reads a normal as 16 bytes, 4 past the last one's end.
    fill_texels(l.normals, l.voxel_count() + 1, glm::vec3(0.0f));
    for (size_t i = 0; i < g.size(); ++i)
        if (g[i] != glm::vec3(0.0f)) l.normals[i] = -glm::normalize(g[i]);
}
}  // namespace

void compute_alpha_normals(VolumeLevel& l) {
    set_normals(l, alpha_gradients(l));
}

namespace {

// Level k+1 from level k: the two layers along w composited top over bottom with the opacity
// equation, then the four combined columns averaged in u and v, colour weighted by opacity.
// The size and layer length of the level after s (no texels yet).
VolumeLevel next_level_shape(const VolumeLevel& s) {
    VolumeLevel d;
    d.nx = std::max(1, s.nx / 2), d.ny = std::max(1, s.ny / 2), d.nz = std::max(1, s.nz / 2);
    d.layer_length = s.layer_length * (s.nz > 1 ? 2.0f : 1.0f);
    return d;
}

VolumeLevel reduce(const VolumeLevel& s) {
    VolumeLevel d = next_level_shape(s);
    const bool halve_w = s.nz > 1;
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
    parallel_for(size_t(l.nz), [&](size_t layer) {  // (reads src, writes each voxel once)
        const int z = int(layer);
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
    });
}

// What a column of a matched level gathers for each of its layers from the level-0 columns it covers.
struct LayerSums {
    double above = 0, below = 0;            // the sums of T(above the layer), T(below it)
    glm::dvec3 seen{0.0};                   // of T a c: what the stopped rays see
    glm::dvec3 emitted{0.0};                // of T e
    double alpha = 0;                       // of a: the mean where no ray reaches
    glm::dvec3 premul{0.0}, straight{0.0};  // of a c, c
    glm::dvec3 seen_normal{0.0};            // of T(top) a n, n the unit normal -g / |g|
    double seen_weight = 0;                 // of T(top) a where there is a normal
    glm::dvec3 gradient{0.0};               // of the gradients (where no ray from the top sees any)
    double lengths = 0;                     // of their lengths
    double oriented = 0, unoriented = 0;    // of a where there is a gradient, and where there is none
};

// The level of d's shape (next_level_shape) made directly from level 0 s and its alpha gradients grads
// (the matched filter): each of its voxels covers fx x fy x fz level-0 voxels. Along w its texels reproduce
// the mean over the covered level-0 columns of what a ray coming down from the top of the texture sees: the
// share of them that reaches each of its layers, E[T(above)], and what they add there. A layer's opacity is
// the share of the rays reaching it that it stops, 1 - E[T(below it)] / E[T(above it)]; its colour what the
// rays it stops see, E[T(above) a c] / (E[T(above)] - E[T(below)]); its emission E[T(above) e] / E[T(above)].
// (Averaging the opacities instead, as the paper's filter does, treats matter that stands in columns, strands
// or threads, as spread evenly: it then hides what the gaps between them show, and the image brightens.)
// Where no ray from the top reaches a voxel, the opacity of its layers of the mean alpha.
VolumeLevel reduce_matched(const VolumeLevel& s, const std::vector<glm::vec3>& grads, VolumeLevel d) {
    const int nx = d.nx, ny = d.ny, nz = d.nz;
    fill_texels(d.rgba, d.voxel_count(), glm::vec4(0.0f));
    fill_texels(d.normals, d.voxel_count() + 1, glm::vec3(0.0f));  // (one spare: set_normals)
    const bool glow = !s.emission.empty();
    if (glow) d.emission.assign(d.voxel_count(), glm::vec3(0.0f));
    const int fx = s.nx / nx, fy = s.ny / ny, fz = s.nz / nz;
    const double columns = double(fx) * double(fy), n = columns * double(fz);
    // Rows in parallel: each writes its own voxels (the same at any thread count).
    parallel_for(size_t(ny), [&](size_t row) {
        const int y = int(row);
        std::vector<LayerSums> sums;
        for (int x = 0; x < nx; ++x) {
            sums.assign(size_t(nz), LayerSums{});
            for (int sy = y * fy; sy < (y + 1) * fy; ++sy)
                for (int sx = x * fx; sx < (x + 1) * fx; ++sx) {
                    double T = 1.0;
                    for (int Z = nz - 1; Z >= 0; --Z) {
                        LayerSums& m = sums[size_t(Z)];
                        m.above += T;
                        const double T_top = T;  // of this column, at the voxel's top
                        for (int sz = (Z + 1) * fz - 1; sz >= Z * fz; --sz) {
                            const size_t i = s.index(sx, sy, sz);
                            const glm::vec4 c = s.rgba[i];
                            const double a = double(c.w);
                            if (glow) m.emitted += T * glm::dvec3(s.emission[i]);
                            m.seen += T * a * glm::dvec3(c);
                            m.premul += a * glm::dvec3(c), m.straight += glm::dvec3(c), m.alpha += a;
                            // The normal: the mean of the unit normals the rays from the top see
                            // in this voxel, each weighted by its opacity and by the share of rays
                            // that reach the voxel's top in its column (the direction what they see
                            // faces, the length their coherence).
                            const glm::vec3 g = grads[i];
                            if (g != glm::vec3(0.0f)) {
                                const double len = double(glm::length(g)), w = T_top * a;
                                m.seen_normal -= (w / len) * glm::dvec3(g), m.seen_weight += w;
                                m.gradient += glm::dvec3(g), m.lengths += len, m.oriented += a;
                            } else {
                                m.unoriented += a;
                            }
                            T *= 1.0 - a;
                        }
                        m.below += T;
                    }
                }
            for (int Z = 0; Z < nz; ++Z) {
                const LayerSums& m = sums[size_t(Z)];
                const size_t k = d.index(x, y, Z);
                const double stopped = m.above - m.below;
                const bool reached = m.above > 1e-6 * columns;  // (below that, the ratio is rounding)
                if (reached && stopped > 0.0) {
                    d.rgba[k] = glm::vec4(glm::vec3(m.seen / stopped), float(stopped / m.above));
                } else if (reached) {
                    d.rgba[k] = glm::vec4(glm::vec3(m.straight / n), 0.0f);  // reached, and clear
                } else {
                    // Unreached from the top: the opacity of fz layers of the mean, colour by opacity.
                    const double a = m.alpha / n;
                    const glm::vec3 c = glm::vec3(a > 0.0 ? m.premul / m.alpha : m.straight / n);
                    d.rgba[k] = glm::vec4(c, float(1.0 - std::pow(1.0 - std::min(a, 1.0), double(fz))));
                }
                // None where most of the matter has no orientation. Where no ray from the top sees a
                // normal, the sum of the gradients over the sum of their lengths: the direction of the
                // filtered alpha's gradient.
                if (m.oriented > m.unoriented)
                    d.normals[k] = m.seen_weight > 1e-9 * columns ? glm::vec3(m.seen_normal / m.seen_weight)
                                                                  : glm::vec3(-m.gradient / m.lengths);
                if (glow && m.above > 0.0) d.emission[k] = glm::vec3(m.emitted / m.above);
            }
        }
    });
    return d;
}

// How much of level k-1's opacity level k does not keep (k >= 1): the RMS over level k-1's voxels of
// the difference between its alpha, taken to level k's path length, and level k's trilinear sample
// there, over the RMS of the first. Near 0 where level k-1 holds no detail that level k lacks (smooth
// matter, a uniform medium); 0.6 for fur's strands of a voxel or two.
double level_detail(const VolumeLevel& f, const VolumeLevel& c) {
    const float ratio = c.layer_length / f.layer_length;
    // Each layer's sums in parallel, then added in layer order (the same at any thread count).
    std::vector<double> lost_in(size_t(f.nz), 0.0), held_in(size_t(f.nz), 0.0);
    parallel_for(size_t(f.nz), [&](size_t layer) {
        const int z = int(layer);
        double& lost = lost_in[layer];
        double& held = held_in[layer];
        for (int y = 0; y < f.ny; ++y)
            for (int x = 0; x < f.nx; ++x) {
                const glm::vec3 uvw((float(x) + 0.5f) / float(f.nx), (float(y) + 0.5f) / float(f.ny),
                                    (float(z) + 0.5f) / float(f.nz));
                const float a = std::clamp(f.rgba[f.index(x, y, z)].w, 0.0f, 1.0f);
                const double at = 1.0 - std::pow(1.0 - double(a), double(ratio));
                const double d = at - double(sample_rgba(c, uvw).w);
                lost += d * d, held += at * at;
            }
    });
    double lost = 0.0, held = 0.0;
    for (size_t z = 0; z < lost_in.size(); ++z) lost += lost_in[z], held += held_in[z];
    return held > 0.0 ? std::sqrt(lost / held) : 0.0;
}

}  // namespace

int smooth_levels(const Volume& v) {
    if (v.levels.empty()) return 0;
    VolumeLevel storage[2];  // (a packed volume's levels in floats, each unpacked once)
    const VolumeLevel* below = &float_level(v.levels[0], storage[0]);
    int n = 0;
    for (size_t k = 1; k < v.levels.size(); ++k, ++n) {
        const VolumeLevel* above = &float_level(v.levels[k], storage[k & 1]);
        if (level_detail(*below, *above) >= kSmoothLevelDetail) break;
        below = above;
    }
    return n;
}

void build_mip_pyramid(Volume& v) {
    v.levels.resize(1);
    const bool was_packed = v.levels[0].packed();
    if (was_packed) v.levels[0] = unpacked_level(v.levels[0]);  // (its normals are made again below)
    if (!v.levels[0].emission.empty() && v.levels[0].emission.size() != v.levels[0].voxel_count())
        throw Error("texture", "emission size does not match the texture");
    v.levels[0].layer_length = 1.0f;
    bleed_colour(v.levels[0]);
    const std::vector<glm::vec3> grads = alpha_gradients(v.levels[0]);
    set_normals(v.levels[0], grads);
    const bool matched = v.filter == MipFilter::Matched;
    while (v.levels.back().nx > 1 || v.levels.back().ny > 1 || v.levels.back().nz > 1) {
        VolumeLevel next = matched ? reduce_matched(v.levels[0], grads, next_level_shape(v.levels.back()))
                                   : reduce(v.levels.back());
        bleed_colour(next);
        if (!matched) compute_alpha_normals(next);
        v.levels.push_back(std::move(next));
    }
    // Matched levels: read one level finer than the footprint, and one more for each level at the
    // bottom of the pyramid that loses no detail the level below holds (nothing there to alias).
    v.finer_levels = v.filter == MipFilter::Matched ? 1.0f + float(smooth_levels(v)) : 0.0f;
    v.revision = next_volume_revision();
    if (was_packed) pack_volume(v);
}

void pack_volume(Volume& v) {
    for (size_t k = 0; k < v.levels.size(); ++k) {  // all checked before any is changed
        const VolumeLevel& l = v.levels[k];
        if (l.packed()) continue;
        const std::string level = "texture level " + std::to_string(k);
        if (l.rgba.size() != l.voxel_count() || l.normals.size() < l.voxel_count())
            throw Error(level, "has no normals to pack (build_mip_pyramid makes them, and the mip levels)");
        if (!l.emission.empty() && l.emission.size() != l.voxel_count())
            throw Error(level, "emission does not match the texels");
    }
    bool changed = false;
    for (VolumeLevel& l : v.levels) {
        if (l.packed()) continue;
        pack_level(l, l.words, l.emission9e5);
        std::vector<glm::vec4>().swap(l.rgba);
        std::vector<glm::vec3>().swap(l.normals);
        std::vector<glm::vec3>().swap(l.emission);
        changed = true;
    }
    if (changed) v.revision = next_volume_revision();
}

void pack_level(const VolumeLevel& l, std::vector<uint64_t>& words, std::vector<uint32_t>& emission9e5) {
    fill_texels(words, l.voxel_count(), uint64_t(0));
    for (size_t i = 0; i < words.size(); ++i)
        words[i] = pack_texel(l.rgba[i], i < l.normals.size() ? l.normals[i] : glm::vec3(0.0f));
    emission9e5.clear();
    if (l.emission.empty()) return;
    fill_texels(emission9e5, l.voxel_count(), uint32_t(0));
    for (size_t i = 0; i < emission9e5.size() && i < l.emission.size(); ++i)
        emission9e5[i] = pack_rgb9e5(l.emission[i]);
}

VolumeLevel unpacked_level(const VolumeLevel& l) {
    if (!l.packed()) return l;
    VolumeLevel u;
    u.nx = l.nx, u.ny = l.ny, u.nz = l.nz, u.layer_length = l.layer_length;
    if (!l.emission9e5.empty()) {
        u.emission.resize(l.voxel_count());
        for (size_t i = 0; i < u.emission.size(); ++i) u.emission[i] = unpack_rgb9e5(l.emission9e5[i]);
    }
    u.rgba.resize(l.voxel_count()), u.normals.resize(l.voxel_count() + 1, glm::vec3(0.0f));  // (a spare)
    for (size_t i = 0; i < l.voxel_count(); ++i)
        u.rgba[i] = texel_rgba(l.words[i]), u.normals[i] = texel_normal(l.words[i]);
    return u;
}

const VolumeLevel& float_level(const VolumeLevel& l, VolumeLevel& storage) {
    if (!l.packed()) return l;
    storage = unpacked_level(l);
    return storage;
}

size_t volume_bytes(const Volume& v) {
    size_t n = 0;
    for (const VolumeLevel& l : v.levels)
        n += l.rgba.capacity() * sizeof(glm::vec4) + l.normals.capacity() * sizeof(glm::vec3) +
             l.emission.capacity() * sizeof(glm::vec3) + l.words.capacity() * sizeof(uint64_t) +
             l.emission9e5.capacity() * sizeof(uint32_t);
    return n;
}

}  // namespace meso
