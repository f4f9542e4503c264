// meso textures [NAME], meso meshes [NAME]: the generators, every key with its default, range and
// meaning (the ranges recorded from the checks the generators run), and the mesh file formats.
#include <cmath>
#include <cstdio>

#include "cli.h"
#include "meso/mesh.h"
#include "meso/volume.h"

namespace meso::app {

namespace {

void list_keys(const std::string& name, const std::vector<ParamDoc>& docs) {
    std::printf("%s\n", name.c_str());
    size_t key_w = 3, def_w = 7, range_w = 5;
    for (const auto& d : docs)
        key_w = std::max(key_w, d.info.key.size()), def_w = std::max(def_w, d.info.default_value.size()),
        range_w = std::max(range_w, d.range.size());
    for (const auto& d : docs)
        std::printf("  %-*s  %-*s  %-*s  %s\n", int(key_w), d.info.key.c_str(), int(def_w),
                    d.info.default_value.c_str(), int(range_w), d.range.empty() ? "-" : d.range.c_str(),
                    d.info.help.c_str());
}

template <typename Docs>
int list(const std::string& what, const std::string& name, const std::vector<std::string>& names, Docs docs) {
    if (!name.empty()) {
        bool known = false;
        for (const auto& n : names) known = known || n == name;
        if (!known) {
            std::string all;
            for (const auto& n : names) all += (all.empty() ? "" : ", ") + n;
            throw Error(name, "no " + what + " generator of that name (generators: " + all + ")");
        }
    }
    std::printf("%s generators: NAME[:key=value...]; each key: default, range, meaning\n", what.c_str());
    for (const auto& n : names)
        if (name.empty() || n == name) list_keys(n, docs(n));
    return 0;
}

}  // namespace

int run_textures(const std::string& name) {
    return list("texture", name, texture_generator_names(), texture_generator_docs);
}

int run_meshes(const std::string& name, bool formats) {
    if (formats) {
        for (const auto& e : mesh_file_extensions()) std::printf("%s\n", e.c_str());
        return 0;
    }
    list("mesh", name, mesh_generator_names(), mesh_generator_docs);
    if (name.empty()) {
        std::printf("mesh files (--mesh PATH):");
        for (const auto& e : mesh_file_extensions()) std::printf(" %s", e.c_str());
        std::printf("\n");
    }
    return 0;
}

int run_texture(const std::string& spec, const std::string& output, float thickness, float unit_length) {
    check_output(output, texture_file_extensions());
    if (!(thickness > 0.0f) || !std::isfinite(thickness)) throw Error("--thickness", "must be positive");
    if (!(unit_length >= 0.0f) || !std::isfinite(unit_length))
        throw Error("--unit-length", "must not be negative");
    check_texture_spec(spec);
    TextureContext ctx;
    ctx.thickness = thickness, ctx.unit_length = unit_length;
    const Volume v = make_texture(spec, ctx);
    const VolumeLevel& l = v.base();
    const float L0 = unit_length > 0.0f ? unit_length : thickness / float(l.nz);
    write_texture(v, output, L0);
    std::printf("meso: texture %s: %dx%dx%d, alpha per L0 = %g -> %s\n", spec.c_str(), l.nx, l.ny, l.nz,
                double(L0), output.c_str());
    return 0;
}

}  // namespace meso::app
