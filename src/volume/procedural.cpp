// The procedural textures of the paper's figures: clouds, ellipsoids in a red medium, an interlocked
// chain, rocks, woven threads, trees and a fog layer. Geometry is laid out in voxel units of the tile
// (res x res x depth), so shapes keep their proportions in voxels; their shape on a surface follows the
// tiling and the shell thickness, as for any 3D texture.
#include "volume/procedural.h"

#include <glm/geometric.hpp>
#include <glm/gtc/constants.hpp>

#include <algorithm>

#include "core/parallel.h"
#include "meso/error.h"
#include "meso/mesh.h"

namespace meso::procedural {

namespace {
// i modulo n in [0, n) (n > 0), for negative i too: a lattice or voxel coordinate wrapped onto its tile.
int wrap_index(int i, int n) {
    i %= n;
    return i < 0 ? i + n : i;
}
}  // namespace

PeriodicNoise::PeriodicNoise(int px, int py, int pz, uint64_t seed, bool wrap_z)
    : px_(std::max(1, px)), py_(std::max(1, py)), pz_(std::max(1, pz)), wrap_z_(wrap_z) {
    Rng rng(seed);
    v_.resize(size_t(px_) * size_t(py_) * size_t(pz_ + 1));
    for (float& x : v_) x = rng.uniform();
}

float PeriodicNoise::at(float x, float y, float z) const {
    const float fx = std::floor(x), fy = std::floor(y), fz = std::floor(z);
    auto fade = [](float t) { return t * t * t * (t * (t * 6.0f - 15.0f) + 10.0f); };
    const float tx = fade(x - fx), ty = fade(y - fy), tz = fade(z - fz);
    const int ix = int(fx), iy = int(fy), iz = int(fz);
    // The cell's lattice coordinates wrapped once each (u and v every period, w every pz + 1 where it
    // wraps, else clamped), not for each of its 8 corners: 3 integer divisions a value instead of 32.
    auto next = [](int i, int n) { return i + 1 == n ? 0 : i + 1; };
    const int x0 = wrap_index(ix, px_), x1 = next(x0, px_), y0 = wrap_index(iy, py_), y1 = next(y0, py_);
    int z0, z1;
    if (wrap_z_) {
        z0 = wrap_index(iz, pz_ + 1), z1 = next(z0, pz_ + 1);
    } else {
        z0 = std::clamp(iz, 0, pz_), z1 = std::clamp(iz + 1, 0, pz_);
    }
    auto lattice = [&](int lx, int ly, int lz) {
        return v_[(size_t(lz) * size_t(py_) + size_t(ly)) * size_t(px_) + size_t(lx)];
    };
    auto lerp = [](float a, float b, float t) { return a + t * (b - a); };
    float c[2];
    for (int k = 0; k < 2; ++k) {
        const int lz = k ? z1 : z0;
        float a = lerp(lattice(x0, y0, lz), lattice(x1, y0, lz), tx);
        float b = lerp(lattice(x0, y1, lz), lattice(x1, y1, lz), tx);
        c[k] = lerp(a, b, ty);
    }
    return lerp(c[0], c[1], tz);
}

float PeriodicNoise::fbm(float x, float y, float z, int octaves) const {
    // Octave o samples at 2^o times the frequency; the periods (px, py) stay whole, so it still tiles
    // (lattice() wraps every integer coordinate).
    float sum = 0.0f, amp = 0.5f, norm = 0.0f, f = 1.0f;
    for (int o = 0; o < octaves; ++o, amp *= 0.5f, f *= 2.0f) {
        // Offset each octave so their lattices do not line up.
        sum += amp * at(x * f + 17.3f * float(o), y * f + 5.1f * float(o), z * f + 3.7f * float(o));
        norm += amp;
    }
    return sum / norm;
}

namespace {

struct Size {
    int res, depth;
};
Size tile_size(const Params& p, int res_default, int depth_default) {
    return {p.get_int("res", res_default, 1, 8192), p.get_int("depth", depth_default, 1, 8192)};
}
glm::vec3 centre(int x, int y, int z) {
    return glm::vec3(float(x) + 0.5f, float(y) + 0.5f, float(z) + 0.5f);
}

// Over every voxel of a box around a shape (wrapped in x, y), calls f(voxel, position relative to the
// shape's centre with x, y wrapped to the nearest copy). Each voxel of the box once, its layers in
// parallel: f may write its own voxel (and what belongs to it alone), nothing shared.
template <typename F>
void around(VolumeLevel& l, glm::vec3 c, glm::vec3 half, F f) {
    int x0 = int(std::floor(c.x - half.x)), x1 = int(std::ceil(c.x + half.x));
    int y0 = int(std::floor(c.y - half.y)), y1 = int(std::ceil(c.y + half.y));
    int z0 = std::max(0, int(std::floor(c.z - half.z))),
        z1 = std::min(l.nz - 1, int(std::ceil(c.z + half.z)));
    x1 = std::min(x1, x0 + l.nx - 1), y1 = std::min(y1, y0 + l.ny - 1);
    if (z1 < z0) return;
    parallel_for(size_t(z1 - z0 + 1), [&](size_t layer) {
        const int z = z0 + int(layer);
        for (int y = y0; y <= y1; ++y) {
            const int wy = wrap_index(y, l.ny);
            for (int x = x0; x <= x1; ++x) {
                const int wx = wrap_index(x, l.nx);
                glm::vec3 q = centre(wx, wy, z) - c;
                q.x = wrapped(q.x, float(l.nx)), q.y = wrapped(q.y, float(l.ny));
                f(l.rgba[l.index(wx, wy, z)], q);
            }
        }
    });
}

// Composites a solid of the given coverage and colour over a texel (the solid is opaque).
void paint(glm::vec4& t, float cover, glm::vec3 colour) {
    if (cover <= 0.0f) return;
    glm::vec3 premul = glm::vec3(t) * t.w * (1.0f - cover) + colour * cover;
    float a = cover + t.w * (1.0f - cover);
    t = glm::vec4(premul / a, a);
}

// Signed distance (approximate, in voxels) to an ellipsoid of semi-axes r.
float ellipsoid_sdf(glm::vec3 q, glm::vec3 r) {
    float k = glm::length(q / r);
    return (k - 1.0f) * std::min({r.x, r.y, r.z});
}

}  // namespace

float unit_length(const TextureContext& ctx, int nz) {
    return ctx.unit_length > 0.0f ? ctx.unit_length : ctx.thickness / float(nz);
}

Volume uniform(const Params& p, const TextureContext& ctx) {
    int n = p.get_int("size", 8, 1, 1024);
    glm::vec3 colour = p.get_vec3("color", glm::vec3(0.2f, 0.8f, 0.3f), 0.0f, 1.0f);
    double sigma = p.get_double("sigma", 10.0, 0.0, 1e9);
    glm::vec3 emission = p.get_vec3("emission", glm::vec3(0.0f), 0.0f, 1e6f);
    Volume v = make_volume(n, n, n, p.spec());
    // a_t = 1 - exp(-sigma L0): transmittance exp(-sigma * length) after opacity correction.
    float a = float(-std::expm1(-sigma * double(unit_length(ctx, n))));
    std::fill(v.levels[0].rgba.begin(), v.levels[0].rgba.end(), glm::vec4(colour, a));
    // Emission per object unit, stored per L0.
    if (emission != glm::vec3(0.0f))
        v.levels[0].emission.assign(v.levels[0].voxel_count(), emission * unit_length(ctx, n));
    return v;
}

Volume fur(const Params& p, const TextureContext& ctx) {
    int res = p.get_int("res", 64, 1, 8192), depth = p.get_int("depth", 32, 1, 8192);
    float density = float(p.get_double("density", 0.5, 0.0, 1.0));
    float radius = float(p.get_double("radius", 1.3, 0.3, 64.0));
    float min_len = float(p.get_double("length", 0.6, 0.0, 1.0));
    float tilt = float(p.get_double("tilt", 0.4, 0.0, 4.0));
    float curl = float(p.get_double("curl", 0.0, 0.0, 4.0));
    float opacity = float(p.get_double("opacity", 0.7, 0.0, 1.0));
    glm::vec3 root = p.get_vec3("color", glm::vec3(0.42f, 0.27f, 0.14f), 0.0f, 1.0f);
    glm::vec3 tip = p.get_vec3("tip", glm::vec3(0.92f, 0.82f, 0.62f), 0.0f, 1.0f);
    Rng rng(uint64_t(p.get_int("seed", 1, 0, 1 << 30)));
    Volume v = make_volume(res, res, depth, p.spec());
    VolumeLevel& l = v.levels[0];
    const float pi = glm::pi<float>();
    const int strands = int(std::lround(density * float(res) * float(res) / (pi * radius * radius)));
    // Strands lean in a common combing direction, each with its own spread; tilt is the tip's horizontal
    // offset as a fraction of the tile.
    const float comb = rng.range(0.0f, 2.0f * pi);
    for (int s = 0; s < strands; ++s) {
        float x0 = rng.range(0.0f, float(res)), y0 = rng.range(0.0f, float(res));
        float len = rng.range(min_len, 1.0f);
        float dir = comb + rng.range(-0.6f, 0.6f);
        float lean = tilt * float(res) * rng.range(0.4f, 1.0f);
        float phase = rng.range(0.0f, 2.0f * pi);
        float shade = rng.range(0.8f, 1.15f);
        int top = std::min(depth, int(std::ceil(len * float(depth))));
        for (int z = 0; z < top; ++z) {
            float h = (float(z) + 0.5f) / float(depth), f = h / std::max(len, 1e-6f);
            if (f > 1.0f) break;
            float r = radius * (1.0f - 0.75f * f);
            float cx = x0 + lean * f * f * std::cos(dir) + curl * radius * 2.0f * std::sin(6.0f * f + phase);
            float cy = y0 + lean * f * f * std::sin(dir) + curl * radius * 2.0f * std::cos(6.0f * f + phase);
            glm::vec3 colour = glm::clamp(glm::mix(root, tip, f) * shade, 0.0f, 1.0f);
            int xa = int(std::floor(cx - r - 1.0f)), xb = int(std::ceil(cx + r + 1.0f));
            int ya = int(std::floor(cy - r - 1.0f)), yb = int(std::ceil(cy + r + 1.0f));
            for (int y = ya; y <= yb; ++y)
                for (int x = xa; x <= xb; ++x) {
                    float dx = float(x) + 0.5f - cx, dy = float(y) + 0.5f - cy;
                    float cover = std::clamp(r - std::sqrt(dx * dx + dy * dy) + 0.5f, 0.0f, 1.0f);
                    if (cover <= 0.0f) continue;
                    const int wx = wrap_index(x, res), wy = wrap_index(y, res);
                    glm::vec4& t = l.rgba[l.index(wx, wy, z)];
                    float a = opacity * cover;
                    if (a > t.w) t = glm::vec4(colour, a);
                }
        }
    }
    (void)ctx;
    return v;
}

Volume clouds(const Params& p, const TextureContext&) {
    Size s = tile_size(p, 128, 32);
    const int scale = p.get_int("scale", 4, 1, 256), octaves = p.get_int("octaves", 5, 1, 10);
    const float cover = float(p.get_double("coverage", 0.5, 0.0, 1.0));
    const float soft = float(p.get_double("softness", 0.08, 1e-3, 1.0));
    const float opacity = float(p.get_double("opacity", 0.35, 0.0, 1.0));
    const float bottom = float(p.get_double("bottom", 0.15, 0.0, 1.0)),
                top = float(p.get_double("top", 0.85, 0.0, 1.0));
    if (!(top > bottom)) throw Error(p.spec(), "top must be above bottom");
    const glm::vec3 white = p.get_vec3("color", glm::vec3(1.0f), 0.0f, 1.0f);
    const glm::vec3 shade = p.get_vec3("shade", glm::vec3(0.62f, 0.65f, 0.72f), 0.0f, 1.0f);
    const uint64_t seed = uint64_t(p.get_int("seed", 1, 0, 1 << 30));
    // The noise field slides through its third axis (periodic) as phase grows: clouds that evolve.
    const float phase = float(p.get_double("phase", 0.0, -1e6, 1e6));
    const int zcells = std::max(2, int(std::lround(float(scale) * float(s.depth) / float(s.res) * 4.0f)));
    PeriodicNoise noise(scale, scale, zcells << octaves, seed, /*wrap_z=*/true);
    Volume v = make_volume(s.res, s.res, s.depth, p.spec());
    VolumeLevel& l = v.levels[0];
    std::vector<float> n(l.voxel_count());
    parallel_for(size_t(l.nz), [&](size_t layer) {  // (each voxel its own: the same at any thread count)
        const int z = int(layer);
        for (int y = 0; y < l.ny; ++y)
            for (int x = 0; x < l.nx; ++x)
                n[l.index(x, y, z)] =
                    noise.fbm(float(scale) * (float(x) + 0.5f) / float(l.nx),
                              float(scale) * (float(y) + 0.5f) / float(l.ny),
                              float(zcells) * (float(z) + 0.5f) / float(l.nz) + phase, octaves);
    });
    // The threshold is the noise's (1 - coverage) quantile in the middle of the layer, so that
    // `coverage` is the cloudy fraction there, whatever the noise's distribution.
    const int zmid = std::clamp(int(0.5f * (bottom + top) * float(l.nz)), 0, l.nz - 1);
    std::vector<float> mid(n.begin() + ptrdiff_t(l.index(0, 0, zmid)),
                           n.begin() + ptrdiff_t(l.index(0, 0, zmid) + size_t(l.nx) * size_t(l.ny)));
    std::sort(mid.begin(), mid.end());
    const float threshold =
        cover >= 1.0f ? -1.0f : mid[std::min(mid.size() - 1, size_t((1.0f - cover) * float(mid.size())))];
    for (int z = 0; z < l.nz; ++z) {
        const float w = (float(z) + 0.5f) / float(l.nz);
        // A bump across the layer: densest in its middle, nothing outside it.
        const float m = std::clamp((w - bottom) / (top - bottom), 0.0f, 1.0f);
        const float profile = 4.0f * m * (1.0f - m);
        for (int y = 0; y < l.ny; ++y)
            for (int x = 0; x < l.nx; ++x) {
                const size_t i = l.index(x, y, z);
                const float d = std::clamp((n[i] - threshold) / soft, 0.0f, 1.0f) * profile;
                l.rgba[i] = glm::vec4(glm::mix(shade, white, m), opacity * d);
            }
    }
    return v;
}

Volume ellipsoids(const Params& p, const TextureContext& ctx) {
    Size s = tile_size(p, 64, 32);
    const int count = p.get_int("count", 5, 0, 1000);
    const double sigma = p.get_double("sigma", 3.0, 0.0, 1e9);
    const glm::vec3 red = p.get_vec3("color", glm::vec3(0.85f, 0.1f, 0.08f), 0.0f, 1.0f);
    Rng rng(uint64_t(p.get_int("seed", 1, 0, 1 << 30)));
    Volume v = make_volume(s.res, s.res, s.depth, p.spec());
    VolumeLevel& l = v.levels[0];
    const float medium = float(-std::expm1(-sigma * double(unit_length(ctx, s.depth))));
    std::fill(l.rgba.begin(), l.rgba.end(), glm::vec4(red, medium));
    const glm::vec3 palette[4] = {
        {0.95f, 0.85f, 0.3f}, {0.9f, 0.9f, 0.92f}, {0.25f, 0.45f, 0.9f}, {0.3f, 0.75f, 0.35f}};
    for (int e = 0; e < count; ++e) {
        glm::vec3 r(rng.range(0.07f, 0.15f) * float(s.res), rng.range(0.07f, 0.15f) * float(s.res),
                    rng.range(0.12f, 0.28f) * float(s.depth));
        glm::vec3 c(rng.range(0.0f, float(s.res)), rng.range(0.0f, float(s.res)),
                    rng.range(r.z + 1.0f, std::max(r.z + 1.0f, float(s.depth) - r.z - 1.0f)));
        float angle = rng.range(0.0f, glm::pi<float>()), ca = std::cos(angle), sa = std::sin(angle);
        glm::vec3 colour = palette[rng.next() % 4];
        float reach = std::max(r.x, r.y) + 1.0f;
        around(l, c, glm::vec3(reach, reach, r.z + 1.0f), [&](glm::vec4& t, glm::vec3 q) {
            glm::vec3 local(ca * q.x + sa * q.y, -sa * q.x + ca * q.y, q.z);  // rotated about w
            paint(t, coverage(ellipsoid_sdf(local, r)), colour);
        });
    }
    return v;
}

Volume chain(const Params& p, const TextureContext&) {
    Size s = tile_size(p, 64, 32);
    const float wire = float(p.get_double("wire", 3.0 * s.depth / 32.0, 0.5, 64.0));
    const glm::vec3 metal = p.get_vec3("color", glm::vec3(0.72f, 0.72f, 0.76f), 0.0f, 1.0f);
    // Two links a tile along u, half a tile apart: one lying in the (u, v) plane, one standing in the
    // (u, w) plane. A link is a stadium-shaped torus: ring radius R, straight half-length L. They
    // interlock when each link's end passes through its neighbours' holes: L + R > (spacing + wire) / 2,
    // and the standing one fits the depth: R + wire < depth / 2.
    const float spacing = 0.5f * float(s.res), zc = 0.5f * float(s.depth);
    const float R = std::min(0.5f * float(s.depth) - wire - 0.5f, 0.3f * spacing);
    const float L = std::max(0.0f, 0.5f * (spacing + wire) - R + 0.3f * (R - wire));
    if (!(R > 1.5f * wire)) throw Error(p.spec(), "the depth is too small for links of this wire radius");
    Volume v = make_volume(s.res, s.res, s.depth, p.spec());
    VolumeLevel& l = v.levels[0];
    v.opaque_hint = true;
    auto link_sdf = [&](float along, float across, float normal) {
        float a = std::max(std::abs(along) - L, 0.0f);
        return std::sqrt(std::pow(std::sqrt(a * a + across * across) - R, 2.0f) + normal * normal) - wire;
    };
    const glm::vec3 half(L + R + wire + 1.0f, R + wire + 1.0f, R + wire + 1.0f);
    around(l, glm::vec3(0.25f * float(s.res), 0.5f * float(s.res), zc), half, [&](glm::vec4& t, glm::vec3 q) {
        paint(t, coverage(link_sdf(q.x, q.y, q.z)), metal);  // flat
    });
    around(l, glm::vec3(0.75f * float(s.res), 0.5f * float(s.res), zc), glm::vec3(half.x, half.z, half.y),
           [&](glm::vec4& t, glm::vec3 q) {
               paint(t, coverage(link_sdf(q.x, q.z, q.y)), metal * 0.92f);
           });  // standing
    return v;
}

Volume rocks(const Params& p, const TextureContext&) {
    Size s = tile_size(p, 128, 32);
    const int count = p.get_int("count", 6, 0, 1000);
    const float size = float(p.get_double("size", 0.16, 0.01, 0.5));
    const float rough = float(p.get_double("roughness", 0.35, 0.0, 1.0));
    const glm::vec3 colour = p.get_vec3("color", glm::vec3(0.46f, 0.42f, 0.37f), 0.0f, 1.0f);
    const uint64_t seed = uint64_t(p.get_int("seed", 1, 0, 1 << 30));
    Rng rng(seed);
    PeriodicNoise noise(8, 8, 8, seed + 101);
    Volume v = make_volume(s.res, s.res, s.depth, p.spec());
    VolumeLevel& l = v.levels[0];
    v.opaque_hint = true;
    for (int k = 0; k < count; ++k) {
        glm::vec3 r(rng.range(0.6f, 1.0f) * size * float(s.res), rng.range(0.6f, 1.0f) * size * float(s.res),
                    rng.range(0.45f, 0.9f) * float(s.depth));
        // Resting on the base, partly buried.
        glm::vec3 c(rng.range(0.0f, float(s.res)), rng.range(0.0f, float(s.res)),
                    r.z * rng.range(0.2f, 0.5f));
        float angle = rng.range(0.0f, glm::two_pi<float>()), ca = std::cos(angle), sa = std::sin(angle);
        float tint = rng.range(0.8f, 1.15f);
        float offset = rng.range(0.0f, 8.0f);
        float reach = std::max(r.x, r.y) * (1.0f + rough) + 1.0f;
        around(l, c, glm::vec3(reach, reach, r.z * (1.0f + rough) + 1.0f), [&](glm::vec4& t, glm::vec3 q) {
            glm::vec3 local(ca * q.x + sa * q.y, -sa * q.x + ca * q.y, q.z);
            glm::vec3 np = local / std::max(r.x, r.y) * 2.0f + offset;
            float bump = noise.fbm(np.x, np.y, np.z, 3) - 0.5f;
            float sdf = ellipsoid_sdf(local, r) + rough * 2.0f * bump * std::min(r.x, r.z);
            float grain = 0.85f + 0.3f * noise.at(np.x * 4.0f, np.y * 4.0f, np.z * 4.0f);
            paint(t, coverage(sdf), glm::clamp(colour * tint * grain, 0.0f, 1.0f));
        });
    }
    return v;
}

Volume weave(const Params& p, const TextureContext&) {
    Size s = tile_size(p, 64, 32);
    int threads = p.get_int("threads", 4, 2, 256);
    if (threads % 2) throw Error(p.spec(), "threads must be even (the over-under pattern repeats every 2)");
    const float spacing = float(s.res) / float(threads);
    const float r = float(p.get_double("radius", 0.33, 0.05, 0.5)) * spacing;
    const glm::vec3 cu = p.get_vec3("color", glm::vec3(0.75f, 0.18f, 0.16f), 0.0f, 1.0f);
    const glm::vec3 cv = p.get_vec3("color2", glm::vec3(0.9f, 0.84f, 0.68f), 0.0f, 1.0f);
    if (4.0f * r > float(s.depth) + 1e-3f)
        throw Error(p.spec(),
                    "the depth (" + std::to_string(s.depth) + ") is too small for threads of this radius");
    Volume v = make_volume(s.res, s.res, s.depth, p.spec());
    VolumeLevel& l = v.levels[0];
    v.opaque_hint = true;
    const float zc = 0.5f * float(s.depth), amp = r, pi = glm::pi<float>();
    for (int z = 0; z < l.nz; ++z)
        for (int y = 0; y < l.ny; ++y)
            for (int x = 0; x < l.nx; ++x) {
                glm::vec3 q = centre(x, y, z);
                // Thread i along u sits at y = (i + 0.5) spacing and goes over crossing j when i + j is even.
                int i = std::min(threads - 1, int(q.y / spacing)),
                    j = std::min(threads - 1, int(q.x / spacing));
                float zu = zc + amp * std::cos(pi * (q.x / spacing - 0.5f) + pi * float(i));
                float zv = zc - amp * std::cos(pi * (q.y / spacing - 0.5f) + pi * float(j));
                float du = std::hypot(q.y - (float(i) + 0.5f) * spacing, q.z - zu) - r;
                float dv = std::hypot(q.x - (float(j) + 0.5f) * spacing, q.z - zv) - r;
                glm::vec4& t = l.rgba[l.index(x, y, z)];
                paint(t, coverage(du), cu);
                paint(t, coverage(dv), cv);
            }
    return v;
}

Volume trees(const Params& p, const TextureContext& ctx) {
    Size s = tile_size(p, 128, 32);
    const int count = p.get_int("count", 3, 0, 100);
    const float crown = float(p.get_double("crown", 0.14, 0.01, 0.5)) * float(s.res);
    const float trunk = float(p.get_double("trunk", 0.025, 0.001, 0.2)) * float(s.res);
    const float leaves = float(p.get_double("leaves", 0.55, 0.0, 1.0));
    const float density = float(p.get_double("density", 0.5, 0.0, 1.0));
    const glm::vec3 green = p.get_vec3("color", glm::vec3(0.2f, 0.45f, 0.15f), 0.0f, 1.0f);
    const glm::vec3 bark = p.get_vec3("bark", glm::vec3(0.35f, 0.24f, 0.15f), 0.0f, 1.0f);
    const bool inside = p.get_int("inside", 0, 0, 1) != 0;
    const uint64_t seed = uint64_t(p.get_int("seed", 1, 0, 1 << 30));
    Rng rng(seed);
    PeriodicNoise noise(16, 16, 16, seed + 7);
    const double fog_sigma = p.get_double("fog", 0.0, 0.0, 1e9);
    Volume v = make_volume(s.res, s.res, s.depth, p.spec());
    VolumeLevel& l = v.levels[0];
    v.opaque_hint = fog_sigma == 0.0;
    if (fog_sigma > 0.0) {
        // Ground fog between the trees: extinction falling by e every 0.3 of the shell's height.
        const double L0 = unit_length(ctx, s.depth);
        for (int z = 0; z < l.nz; ++z) {
            const double w = (double(z) + 0.5) / double(l.nz);
            const float a = float(-std::expm1(-fog_sigma * std::exp(-w / 0.3) * L0));
            for (int y = 0; y < l.ny; ++y)
                for (int x = 0; x < l.nx; ++x) l.rgba[l.index(x, y, z)] = glm::vec4(0.86f, 0.88f, 0.92f, a);
        }
    }
    // Leaves thin out over kGapRamp of the noise around the gap threshold (a hard cut aliased at
    // every sample spacing), so the noise grows the crown's surface by at most `grow` voxels.
    constexpr float kGapRamp = 0.1f;
    const float gap = 1.0f - leaves - 0.2f;
    const float grow = std::max(0.0f, 0.5f - (gap - 0.5f * kGapRamp)) * 0.5f * crown + 0.5f;
    for (int k = 0; k < count; ++k) {
        const float scale = rng.range(0.75f, 1.1f);
        const glm::vec3 cr(crown * scale, crown * scale, 0.3f * float(s.depth) * scale);
        // ellipsoid_sdf measures in units of the shortest semi-axis: the reach along each axis.
        const glm::vec3 reach = cr * (1.0f + (grow + 1.0f) / std::min(cr.x, cr.z));
        // inside: the crown clear of the tile's edges, so that where a finite surface ends (a plane's
        // rim) no tree is cut open; otherwise anywhere, trees wrapping across the tile's edges.
        const float lo = inside ? std::min(reach.x, 0.5f * float(s.res)) : 0.0f;
        const glm::vec3 base(rng.range(lo, float(s.res) - lo), rng.range(lo, float(s.res) - lo), 0.0f);
        // The whole crown below the texture's top layer (clamped there, it showed as a flat cut).
        const glm::vec3 top =
            base + glm::vec3(0, 0,
                             std::max(0.3f * float(s.depth),
                                      std::min(float(s.depth) - reach.z - 0.5f, 0.62f * float(s.depth))));
        const float offset = rng.range(0.0f, 16.0f);
        // Trunk: from the ground into the crown.
        around(l, glm::vec3(base.x, base.y, 0.5f * top.z),
               glm::vec3(trunk + 1.0f, trunk + 1.0f, 0.5f * top.z + 1.0f), [&](glm::vec4& t, glm::vec3 q) {
                   paint(
                       t,
                       coverage(std::hypot(q.x, q.y) - trunk * (1.0f - 0.3f * (q.z + 0.5f * top.z) / top.z)),
                       bark);
               });
        // Crown: a noisy ellipsoid of foliage (a medium of `density` per voxel layer, so light enters a
        // few voxels) with gaps between clumps of leaves.
        around(l, top, reach, [&](glm::vec4& t, glm::vec3 q) {
            glm::vec3 np = q / crown * 1.5f + offset;
            float n = noise.fbm(np.x, np.y, np.z, 3);
            const float leaf = std::clamp((n - gap) / kGapRamp + 0.5f, 0.0f, 1.0f);
            if (leaf <= 0.0f) return;  // a gap
            float sdf = ellipsoid_sdf(q, cr) + (n - 0.5f) * 0.5f * crown;
            float light = 0.75f + 0.5f * std::clamp(q.z / cr.z * 0.5f + 0.5f, 0.0f, 1.0f);
            paint(t, density * leaf * coverage(sdf),
                  glm::clamp(green * light * (0.85f + 0.3f * n), 0.0f, 1.0f));
        });
    }
    return v;
}

Volume fog(const Params& p, const TextureContext& ctx) {
    Size s = tile_size(p, 8, 32);
    const double sigma = p.get_double("sigma", 4.0, 0.0, 1e9);
    const double falloff = p.get_double("falloff", 0.3, 1e-3, 100.0);
    const glm::vec3 colour = p.get_vec3("color", glm::vec3(0.86f, 0.88f, 0.92f), 0.0f, 1.0f);
    Volume v = make_volume(s.res, s.res, s.depth, p.spec());
    VolumeLevel& l = v.levels[0];
    const double L0 = unit_length(ctx, s.depth);
    for (int z = 0; z < l.nz; ++z) {
        const double w = (double(z) + 0.5) / double(l.nz);
        const float a = float(-std::expm1(-sigma * std::exp(-w / falloff) * L0));
        for (int y = 0; y < l.ny; ++y)
            for (int x = 0; x < l.nx; ++x) l.rgba[l.index(x, y, z)] = glm::vec4(colour, a);
    }
    return v;
}

}  // namespace meso::procedural

namespace meso::procedural {

Volume statue(const Params& p, const TextureContext&) {
    Size s = tile_size(p, 128, 32);
    const std::string mesh_spec = p.has("mesh") ? p.get_string("mesh") : "torus:major=1:minor=0.45";
    const float fill = float(p.get_double("fill", 0.8, 0.05, 1.0));
    const glm::vec3 colour = p.get_vec3("color", glm::vec3(0.62f, 0.5f, 0.34f), 0.0f, 1.0f);
    TriangleMesh m = make_mesh(mesh_spec);
    // Fit the mesh's box into the tile, keeping its proportions in voxels, standing on the base (its y
    // becomes the texture's w), centred in u and v.
    const Bounds b = compute_bounds(m.positions);
    const glm::vec3 ext = glm::max(b.hi - b.lo, glm::vec3(1e-30f));
    const float k = fill * std::min({float(s.res) / ext.x, float(s.res) / ext.z, float(s.depth) / ext.y});
    auto to_voxel = [&](glm::vec3 q) {
        return glm::vec3((q.x - b.centre.x) * k + 0.5f * float(s.res),
                         (q.z - b.centre.z) * k + 0.5f * float(s.res), (q.y - b.lo.y) * k);
    };
    Volume v = make_volume(s.res, s.res, s.depth, p.spec());
    VolumeLevel& l = v.levels[0];
    v.opaque_hint = true;
    // Inside by the parity of crossings along each voxel column (w), triangles binned to the columns
    // their footprint covers.
    std::vector<std::vector<float>> crossings(size_t(s.res) * size_t(s.res));
    for (size_t t = 0; t < m.triangle_count(); ++t) {
        glm::vec3 a = to_voxel(m.positions[m.indices[3 * t]]),
                  c1 = to_voxel(m.positions[m.indices[3 * t + 1]]),
                  c2 = to_voxel(m.positions[m.indices[3 * t + 2]]);
        int x0 = std::max(0, int(std::floor(std::min({a.x, c1.x, c2.x}) - 0.5f)));
        int x1 = std::min(s.res - 1, int(std::ceil(std::max({a.x, c1.x, c2.x}))));
        int y0 = std::max(0, int(std::floor(std::min({a.y, c1.y, c2.y}) - 0.5f)));
        int y1 = std::min(s.res - 1, int(std::ceil(std::max({a.y, c1.y, c2.y}))));
        const float det = (c1.x - a.x) * (c2.y - a.y) - (c2.x - a.x) * (c1.y - a.y);
        if (std::abs(det) < 1e-12f) continue;  // seen edge-on from the column direction
        for (int y = y0; y <= y1; ++y)
            for (int x = x0; x <= x1; ++x) {
                // Barycentrics of the column's centre in the triangle's footprint (half-open edges).
                const float px = float(x) + 0.5f, py = float(y) + 0.5f;
                const float l1 = ((px - a.x) * (c2.y - a.y) - (c2.x - a.x) * (py - a.y)) / det;
                const float l2 = ((c1.x - a.x) * (py - a.y) - (px - a.x) * (c1.y - a.y)) / det;
                if (l1 < 0.0f || l2 < 0.0f || l1 + l2 >= 1.0f) continue;
                crossings[size_t(y) * size_t(s.res) + size_t(x)].push_back(a.z + l1 * (c1.z - a.z) +
                                                                           l2 * (c2.z - a.z));
            }
    }
    for (int y = 0; y < s.res; ++y)
        for (int x = 0; x < s.res; ++x) {
            auto& c = crossings[size_t(y) * size_t(s.res) + size_t(x)];
            std::sort(c.begin(), c.end());
            for (size_t i = 0; i + 1 < c.size(); i += 2)
                for (int z = std::max(0, int(std::ceil(c[i] - 0.5f)));
                     z < std::min(s.depth, int(std::ceil(c[i + 1] - 0.5f))); ++z) {
                    const float h = (float(z) + 0.5f) / float(s.depth);
                    l.rgba[l.index(x, y, z)] =
                        glm::vec4(glm::clamp(colour * (0.8f + 0.4f * h), 0.0f, 1.0f), 1.0f);
                }
        }
    return v;
}

}  // namespace meso::procedural

namespace meso::procedural {

Volume glow(const Params& p, const TextureContext& ctx) {
    Size s = tile_size(p, 64, 32);
    const int count = p.get_int("count", 24, 0, 100000);
    const float radius = float(p.get_double("radius", 2.5, 0.3, 256.0));
    const glm::vec3 colour = p.get_vec3("color", glm::vec3(1.0f, 0.55f, 0.2f), 0.0f, 1.0f);
    const float intensity = float(p.get_double("intensity", 120.0, 0.0, 1e6));
    const float opacity = float(p.get_double("opacity", 0.15, 0.0, 1.0));
    Rng rng(uint64_t(p.get_int("seed", 1, 0, 1 << 30)));
    Volume v = make_volume(s.res, s.res, s.depth, p.spec());
    VolumeLevel& l = v.levels[0];
    l.emission.assign(l.voxel_count(), glm::vec3(0.0f));
    const float L0 = unit_length(ctx, s.depth);
    for (int k = 0; k < count; ++k) {
        const float r = radius * rng.range(0.6f, 1.2f);
        const glm::vec3 c(rng.range(0.0f, float(s.res)), rng.range(0.0f, float(s.res)),
                          rng.range(std::min(r, 0.5f * float(s.depth)),
                                    std::max(0.5f * float(s.depth), float(s.depth) - r)));
        const float bright = rng.range(0.5f, 1.0f);
        around(l, c, glm::vec3(r + 1.0f), [&](glm::vec4& t, glm::vec3 q) {
            // A soft ember: emission and opacity fall off smoothly to its rim.
            const float f = std::max(0.0f, 1.0f - glm::dot(q, q) / (r * r));
            if (f <= 0.0f) return;
            const size_t i = size_t(&t - l.rgba.data());
            l.emission[i] = glm::max(l.emission[i], colour * (intensity * bright * f * f * L0));
            t = glm::vec4(colour, std::max(t.w, opacity * f));
        });
    }
    return v;
}

}  // namespace meso::procedural
