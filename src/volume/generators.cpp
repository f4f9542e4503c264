// Procedural 3D textures. Each is deterministic for its spec (own PRNG, no std distributions, whose
// output differs between standard libraries).
#include <glm/geometric.hpp>
#include <glm/gtc/constants.hpp>

#include <algorithm>
#include <cmath>

#include "meso/error.h"
#include "meso/volume.h"

namespace meso {

namespace {

struct Rng {  // splitmix64
    uint64_t state;
    explicit Rng(uint64_t seed) : state(seed * 0x9E3779B97F4A7C15ull + 0x632BE59BD9B4E019ull) {}
    uint64_t next() {
        uint64_t z = (state += 0x9E3779B97F4A7C15ull);
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
        return z ^ (z >> 31);
    }
    float uniform() { return float(next() >> 40) * (1.0f / 16777216.0f); }  // [0, 1)
    float range(float lo, float hi) { return lo + (hi - lo) * uniform(); }
};

float unit_length(const TextureContext& ctx, int nz) {
    return ctx.unit_length > 0.0f ? ctx.unit_length : ctx.thickness / float(nz);
}

Volume uniform(const Params& p, const TextureContext& ctx) {
    int n = p.get_int("size", 8, 1, 1024);
    glm::vec3 colour = p.get_vec3("color", glm::vec3(0.2f, 0.8f, 0.3f), 0.0f, 1.0f);
    double sigma = p.get_double("sigma", 10.0, 0.0, 1e9);
    Volume v = make_volume(n, n, n, p.spec());
    // a_t = 1 - exp(-sigma L0): transmittance exp(-sigma * length) after opacity correction.
    float a = float(-std::expm1(-sigma * double(unit_length(ctx, n))));
    std::fill(v.levels[0].rgba.begin(), v.levels[0].rgba.end(), glm::vec4(colour, a));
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
                    int wx = ((x % res) + res) % res, wy = ((y % res) + res) % res;
                    glm::vec4& t = l.rgba[l.index(wx, wy, z)];
                    float a = opacity * cover;
                    if (a > t.w) t = glm::vec4(colour, a);
                }
        }
    }
    (void)ctx;
    return v;
}

}  // namespace

std::vector<std::string> texture_generator_names() { return {"uniform", "fur"}; }

std::vector<ParamInfo> texture_generator_params(const std::string& name) {
    if (name == "uniform")
        return {{"color", "0.2,0.8,0.3", "albedo"},
                {"sigma", "10", "extinction per object-space unit: transmittance exp(-sigma * length)"},
                {"size", "8", "voxels per side"}};
    if (name == "fur")
        return {{"res", "64", "voxels across u and v"},
                {"depth", "32", "voxels across the shell (w)"},
                {"density", "0.5", "fraction of the base covered by strand roots"},
                {"radius", "1.3", "strand radius at the root, in voxels"},
                {"length", "0.6", "shortest strand, as a fraction of the shell height"},
                {"tilt", "0.4", "horizontal offset of a tip, as a fraction of the tile"},
                {"curl", "0", "waviness of the strands"},
                {"opacity", "0.7", "alpha of a strand voxel"},
                {"color", "0.42,0.27,0.14", "colour at the root"},
                {"tip", "0.92,0.82,0.62", "colour at the tip"},
                {"seed", "1", "random seed"}};
    return {};
}

Volume generate_texture(const Params& p, const TextureContext& ctx) {
    auto known = texture_generator_params(p.name());
    if (known.empty()) {
        std::string list;
        for (auto& g : texture_generator_names()) list += (list.empty() ? "" : ", ") + g;
        throw Error(p.spec(), "no texture generator named '" + p.name() + "' (generators: " + list +
                                  "; texture files are not supported yet)");
    }
    p.check_keys(known);
    Volume v = p.name() == "uniform" ? uniform(p, ctx) : fur(p, ctx);
    build_mip_pyramid(v);
    return v;
}

Volume make_texture(const std::string& spec, const TextureContext& ctx) { return generate_texture(Params::parse(spec), ctx); }

}  // namespace meso
