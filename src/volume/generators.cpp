// The registry of texture generators: names, keys with their defaults and meanings, and dispatch. The
// generators themselves are in procedural.cpp.
#include <functional>

#include "meso/error.h"
#include "meso/volume.h"
#include "volume/file_texture.h"
#include "volume/nrrd.h"
#include "volume/procedural.h"
#include "volume/vdb.h"

namespace meso {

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
          {"phase", "0",
           "offset of the noise along its third axis, in noise cells (animate it: evolving clouds)"},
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
          {"density", "0.5", "opacity of one voxel layer of leaves (1: a solid crown)"},
          {"color", "0.2,0.45,0.15", "foliage colour"},
          {"bark", "0.35,0.24,0.15", "trunk colour"},
          {"fog", "0", "ground fog between the trees: extinction per object-space unit at the base"},
          {"inside", "0", "1: every crown clear of the tile's edges (no tree cut open at a surface's rim)"},
          {"seed", "1", "random seed"}}},
        {"statue",
         procedural::statue,
         {{"res", "128", "voxels across u and v"},
          {"depth", "32", "voxels across the shell"},
          {"mesh", "torus:major=1:minor=0.45",
           "the mesh to voxelise: a generator spec or a file (closed meshes work best); goes last, as "
           "it takes the rest of the spec"},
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

namespace {
// The spec's generator, its keys checked; throws Error listing the generators when there is none.
const Generator& generator_for(const Params& p) {
    for (const auto& g : generators())
        if (p.name() == g.name) {
            p.check_keys(g.params);
            return g;
        }
    std::string list;
    for (auto& g : texture_generator_names()) list += (list.empty() ? "" : ", ") + g;
    throw Error(p.spec(), "no texture generator named '" + p.name() + "' (generators: " + list +
                              "; or a .vdb / .nvdb / .nrrd / .nhdr file, or PNG slices: a folder or "
                              "slice_%03d.png)");
}
}  // namespace

Volume generate_texture(const Params& p, const TextureContext& ctx) {
    Volume v = is_vdb_path(p.name())      ? vdb_texture(p, ctx)
               : is_nrrd_path(p.name())   ? nrrd_texture(p, ctx)
               : is_slice_stack(p.name()) ? slice_texture(p, ctx)
                                          : generator_for(p).make(p, ctx);
    v.filter = ctx.filter;
    build_mip_pyramid(v);
    return v;
}

TextureShape check_texture_values(const std::function<void()>& generate);  // volume.cpp

TextureShape check_texture_spec(const std::string& spec) {
    const Params p = Params::parse(spec);
    if (is_vdb_path(p.name())) return vdb_shape(p);
    if (is_nrrd_path(p.name())) return nrrd_shape(p);
    if (is_slice_stack(p.name())) return slice_shape(p);
    const Generator& g = generator_for(p);
    return check_texture_values([&] { g.make(p, TextureContext{}); });
}

std::vector<ParamDoc> texture_generator_docs(const std::string& name) {
    const std::vector<ParamInfo> keys = texture_generator_params(name);
    ParamRangeRecorder recorder;
    // Generated once at a few voxels (the ranges do not depend on the size), to record what it checks.
    std::string spec = name;
    for (const auto& k : keys)
        if (k.key == "res" || (k.key == "size" && name == "uniform"))
            spec += ":" + k.key + "=4";
        else if (k.key == "depth")
            spec += ":depth=4";
    try {
        generate_texture(Params::parse(spec), TextureContext{});
    } catch (const Error&) {
        // a generator that refuses the small sample documents no ranges
    }
    return recorder.document(keys);
}

Volume make_texture(const std::string& spec, const TextureContext& ctx) {
    return generate_texture(Params::parse(spec), ctx);
}

bool is_texture_file(const std::string& name) {
    return is_vdb_path(name) || is_nrrd_path(name) || is_slice_stack(name);
}

const std::vector<std::string>& texture_file_extensions() {
    static const std::vector<std::string> e = {".vdb", ".nvdb", ".nrrd"};
    return e;
}

void write_texture(const Volume& volume, const std::string& path, float unit_length) {
    const std::string l = file_texture::lower(path);
    if (l.ends_with(".vdb") || l.ends_with(".nvdb"))
        write_vdb_texture(volume, path, unit_length);
    else if (l.ends_with(".nrrd"))
        write_nrrd_texture(volume, path, unit_length);
    else
        throw Error(path, "a texture is written as .vdb, .nvdb or .nrrd");
}

}  // namespace meso
