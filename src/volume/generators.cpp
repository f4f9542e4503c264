// Procedural 3D textures. Each is deterministic for its spec (own PRNG, no std distributions, whose
// output differs between standard libraries).
#include <glm/geometric.hpp>
#include <glm/gtc/constants.hpp>

#include <algorithm>
#include <cmath>

#include "meso/error.h"
#include "meso/volume.h"
#include "volume/procedural.h"

namespace meso {

namespace procedural {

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

}  // namespace procedural

namespace {

struct Generator {
    const char* name;
    Volume (*make)(const Params&, const TextureContext&);
    std::vector<ParamInfo> params;
};

const std::vector<Generator>& generators() {
    static const std::vector<Generator> list = {
        {"uniform",
         procedural::uniform,
         {{"color", "0.2,0.8,0.3", "albedo"},
          {"sigma", "10", "extinction per object-space unit: transmittance exp(-sigma * length)"},
          {"emission", "0,0,0", "radiance emitted per object-space unit of path (glow)"},
          {"size", "8", "voxels per side"}}},
        {"fur",
         procedural::fur,
         {{"res", "64", "voxels across u and v"},
          {"depth", "32", "voxels across the shell (w)"},
          {"density", "0.5", "fraction of the base covered by strand roots"},
          {"radius", "1.3", "strand radius at the root, in voxels"},
          {"length", "0.6", "shortest strand, as a fraction of the shell height"},
          {"tilt", "0.4", "horizontal offset of a tip, as a fraction of the tile"},
          {"curl", "0", "waviness of the strands"},
          {"opacity", "0.7", "alpha of a strand voxel"},
          {"color", "0.42,0.27,0.14", "colour at the root"},
          {"tip", "0.92,0.82,0.62", "colour at the tip"},
          {"seed", "1", "random seed"}}},
        {"clouds",
         procedural::clouds,
         {{"res", "128", "voxels across u and v"},
          {"depth", "32", "voxels across the shell"},
          {"scale", "4", "noise cells across the tile (first octave)"},
          {"octaves", "5", "fractal octaves"},
          {"coverage", "0.5", "fraction of the sky covered"},
          {"softness", "0.08", "width of the cloud edges, in noise units"},
          {"opacity", "0.35", "alpha of a voxel at full density"},
          {"bottom", "0.15", "bottom of the cloud layer, fraction of the shell"},
          {"top", "0.85", "top of the cloud layer"},
          {"color", "1,1,1", "colour of the cloud tops"},
          {"shade", "0.62,0.65,0.72", "colour of the cloud bottoms"},
          {"seed", "1", "random seed"}}},
        {"ellipsoids",
         procedural::ellipsoids,
         {{"res", "64", "voxels across u and v"},
          {"depth", "32", "voxels across the shell"},
          {"count", "5", "ellipsoids per tile"},
          {"sigma", "3", "extinction of the red medium per object-space unit"},
          {"color", "0.85,0.1,0.08", "colour of the medium"},
          {"seed", "1", "random seed"}}},
        {"chain",
         procedural::chain,
         {{"res", "64", "voxels across u and v (one tile holds two links along u)"},
          {"depth", "32", "voxels across the shell"},
          {"wire", "depth*3/32", "wire radius, voxels"},
          {"color", "0.72,0.72,0.76", "metal colour"}}},
        {"rocks",
         procedural::rocks,
         {{"res", "128", "voxels across u and v"},
          {"depth", "32", "voxels across the shell"},
          {"count", "6", "rocks per tile"},
          {"size", "0.16", "rock radius as a fraction of the tile"},
          {"roughness", "0.35", "noise displacement of the surface"},
          {"color", "0.46,0.42,0.37", "rock colour"},
          {"seed", "1", "random seed"}}},
        {"weave",
         procedural::weave,
         {{"res", "64", "voxels across u and v"},
          {"depth", "32", "voxels across the shell"},
          {"threads", "4", "threads per tile in each direction (even)"},
          {"radius", "0.33", "thread radius as a fraction of the thread spacing"},
          {"color", "0.75,0.18,0.16", "threads along u"},
          {"color2", "0.9,0.84,0.68", "threads along v"}}},
        {"trees",
         procedural::trees,
         {{"res", "128", "voxels across u and v"},
          {"depth", "32", "voxels across the shell"},
          {"count", "3", "trees per tile"},
          {"crown", "0.14", "crown radius as a fraction of the tile"},
          {"trunk", "0.025", "trunk radius as a fraction of the tile"},
          {"leaves", "0.55", "fraction of the crown filled with leaves"},
          {"color", "0.2,0.45,0.15", "foliage colour"},
          {"bark", "0.35,0.24,0.15", "trunk colour"},
          {"fog", "0", "ground fog between the trees: extinction per object-space unit at the base"},
          {"seed", "1", "random seed"}}},
        {"statue",
         procedural::statue,
         {{"res", "128", "voxels across u and v"},
          {"depth", "32", "voxels across the shell"},
          {"mesh", "torus:major=1:minor=0.45",
           "the mesh to voxelise: a generator spec or a file (closed meshes work best)"},
          {"fill", "0.8", "fraction of the tile the shape spans"},
          {"color", "0.62,0.5,0.34", "bronze"}}},
        {"glow",
         procedural::glow,
         {{"res", "64", "voxels across u and v"},
          {"depth", "32", "voxels across the shell"},
          {"count", "24", "glowing embers per tile"},
          {"radius", "2.5", "ember radius, voxels"},
          {"color", "1,0.55,0.2", "colour of the glow"},
          {"intensity", "120", "radiance emitted per object-space unit at an ember's centre"},
          {"opacity", "0.15", "alpha of an ember voxel"},
          {"seed", "1", "random seed"}}},
        {"fog",
         procedural::fog,
         {{"res", "8", "voxels across u and v"},
          {"depth", "32", "voxels across the shell"},
          {"sigma", "4", "extinction per object-space unit at the base"},
          {"falloff", "0.3", "height (fraction of the shell) over which the density falls by e"},
          {"color", "0.86,0.88,0.92", "fog colour"}}},
    };
    return list;
}

}  // namespace

std::vector<std::string> texture_generator_names() {
    std::vector<std::string> names;
    for (const auto& g : generators()) names.push_back(g.name);
    return names;
}

std::vector<ParamInfo> texture_generator_params(const std::string& name) {
    for (const auto& g : generators())
        if (name == g.name) return g.params;
    return {};
}

Volume generate_texture(const Params& p, const TextureContext& ctx) {
    for (const auto& g : generators()) {
        if (p.name() != g.name) continue;
        p.check_keys(g.params);
        Volume v = g.make(p, ctx);
        build_mip_pyramid(v);
        return v;
    }
    std::string list;
    for (auto& g : texture_generator_names()) list += (list.empty() ? "" : ", ") + g;
    throw Error(p.spec(), "no texture generator named '" + p.name() + "' (generators: " + list +
                              "; texture files are not supported yet)");
}

Volume make_texture(const std::string& spec, const TextureContext& ctx) {
    return generate_texture(Params::parse(spec), ctx);
}

}  // namespace meso
