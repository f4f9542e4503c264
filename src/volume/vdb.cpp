// 3D textures from OpenVDB (.vdb: Houdini, Blender, EmberGen) and NanoVDB (.nvdb) files, and written to
// them. A float grid (`density` by default, `grid=NAME`) is extinction per object unit (times `sigma`)
// or, with `mode=alpha`, the alpha of a path of length L0; a vec3 grid (`Cd` or `color`, or
// `color_grid=NAME`) is the colour; a float or vec3 grid `emission` (or `emission_grid=NAME`) is radiance
// emitted per object unit of path (times `glow`). The density grid's active bounding box (or `bbox=`, in
// index space, inclusive) becomes one tile, its `up` axis w; the tile is resampled (trilinear in index
// space) to `res` x `res` x `depth` texels, by default the box's own voxels, which are then read exactly.
// A level set (its grid class, or `type=levelset`) becomes an opaque solid: alpha 1 inside, 0 outside,
// and a ramp one texel wide across the zero crossing. NanoVDB grids are turned into OpenVDB grids with
// NanoVDB's own converter, so both formats read alike.
#include "volume/vdb.h"

#include <tbb/parallel_for.h>

#include <openvdb/io/Stream.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>
#include <array>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <optional>
#include <sstream>

#define NANOVDB_USE_ZIP 1
#include <nanovdb/util/GridValidator.h>
#include <nanovdb/util/IO.h>
#include <nanovdb/util/NanoToOpenVDB.h>
#include <nanovdb/util/OpenToNanoVDB.h>

#include "meso/atomic_file.h"
#include "meso/error.h"
#include "volume/file_texture.h"

namespace meso {

using file_texture::lower;

namespace {

void initialize_openvdb() {
    static std::once_flag once;
    std::call_once(once, [] { openvdb::initialize(); });
}

bool has_meta(const openvdb::GridBase& g, const std::string& name) {
    return bool(g[name]);
}

bool is_nano(const std::string& path) {
    return lower(path).ends_with(".nvdb");
}

const std::vector<ParamInfo>& vdb_keys() {
    static const std::vector<ParamInfo> keys = [] {
        std::vector<ParamInfo> k = file_texture::keys();
        k.push_back({"grid", "density", "the float grid of density (or of a level set)"});
        k.push_back({"color_grid", "Cd", "the vec3 grid of colour (Cd or color where present; none: white)"});
        k.push_back({"emission_grid", "emission", "the float or vec3 grid of emission per unit length"});
        k.push_back({"glow", "1", "scales the emission"});
        k.push_back({"type", "auto", "fog, levelset (an opaque solid), or auto: the grid's class"});
        k.push_back({"bbox", "active", "the tile in index space: x0,y0,z0,x1,y1,z1 (inclusive)"});
        k.push_back({"res", "bbox", "texels along u and v (default: the box's voxels)"});
        k.push_back({"depth", "bbox", "texels along w (default: the box's voxels)"});
        return k;
    }();
    return keys;
}

// A NanoVDB file's grids' metadata, its segments walked to the file's end: throws on a cut file or
// on sizes past it.
std::vector<nanovdb::io::GridMetaData> nano_metadata(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    in.seekg(0, std::ios::end);
    const uint64_t size = uint64_t(in.tellg());
    in.seekg(0);
    in.exceptions(std::ios::failbit | std::ios::badbit);
    std::vector<nanovdb::io::GridMetaData> metas;
    if (size == 0) throw Error(path, "cannot be read as a VDB: the file is empty");
    while (uint64_t(in.tellg()) < size) {
        nanovdb::io::Segment s;
        s.read(in);  // (throws where the header or a grid's metadata is cut, or is not NanoVDB's)
        uint64_t end = uint64_t(in.tellg());
        for (const auto& m : s.meta) {
            if (m.gridSize > (uint64_t(1) << 34))
                throw Error(path,
                            "cannot be read as a VDB: grid '" + m.gridName + "' has an impossible size");
            if (m.fileSize > size)
                throw Error(path, "truncated: grid '" + m.gridName + "' takes " + std::to_string(m.fileSize) +
                                      " bytes of a file of " + std::to_string(size));
            end += m.fileSize;
            metas.push_back(m);
        }
        if (end > size)
            throw Error(path, "truncated: its grids end at byte " + std::to_string(end) + " of " +
                                  std::to_string(size));
        in.seekg(std::streamoff(end));
    }
    return metas;
}

// The file's grids, named and typed (of a NanoVDB file, with metadata_only, only their names, types
// and active boxes).
std::vector<openvdb::GridBase::Ptr> read_grids(const std::string& path, bool metadata_only) {
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) throw Error(path, "no such file");
    initialize_openvdb();
    std::vector<openvdb::GridBase::Ptr> grids;
    try {
        if (is_nano(path)) {
            // NanoVDB's reader trusts the sizes it reads (a cut file gives a grid of whatever the
            // buffer held): the file's segments are walked first with a stream that throws at its
            // end, and each grid is validated (structure and checksum) before it is converted.
            const std::vector<nanovdb::io::GridMetaData> metas = nano_metadata(path);
            if (metadata_only) {
                for (const nanovdb::io::GridMetaData& m : metas) {
                    // Only what vdb_shape reads: the name, the type and the active index box.
                    auto g = openvdb::BoolGrid::create();  // (its type is nano_type's)
                    g->setName(m.gridName);
                    const auto& b = m.indexBBox;
                    g->insertMeta(openvdb::GridBase::META_FILE_BBOX_MIN,
                                  openvdb::Vec3IMetadata(openvdb::Vec3i(b[0][0], b[0][1], b[0][2])));
                    g->insertMeta(openvdb::GridBase::META_FILE_BBOX_MAX,
                                  openvdb::Vec3IMetadata(openvdb::Vec3i(b[1][0], b[1][1], b[1][2])));
                    g->insertMeta("nano_type", openvdb::Int32Metadata(int(m.gridType)));
                    grids.push_back(g);
                }
                return grids;
            }
            // (Only the types a texture reads, converted by type: NanoVDB's converter for every type
            // takes minutes to compile.)
            std::ifstream in(path, std::ios::binary);
            for (const auto& handle : nanovdb::io::readGrids(in)) {
                openvdb::GridBase::Ptr g;
                auto check = [&](const auto* grid) {
                    if (!nanovdb::isValid(*grid, true))
                        throw Error(path, std::string("grid '") + grid->gridName() +
                                              "' is corrupt (its structure or check sum is wrong)");
                    return grid;
                };
                if (auto f = handle.grid<float>())
                    g = nanovdb::nanoToOpenVDB(*check(f));
                else if (auto d = handle.grid<double>())
                    g = nanovdb::nanoToOpenVDB(*check(d));
                else if (auto v = handle.grid<nanovdb::Vec3f>())
                    g = nanovdb::nanoToOpenVDB(*check(v));
                else if (const nanovdb::GridMetaData* m = handle.gridMetaData()) {
                    // Another type: kept by name, so that an error can list it.
                    g = openvdb::BoolGrid::create();
                    g->setName(m->shortGridName());
                    g->insertMeta("nano_type", openvdb::Int32Metadata(int(m->gridType())));
                }
                if (g && handle.gridMetaData()) g->setName(handle.gridMetaData()->shortGridName());
                if (g) grids.push_back(g);
            }
            return grids;
        }
        // Read from a stream that throws at its end: OpenVDB's own file reader takes a cut file's
        // missing lengths as whatever its variables held, and allocates gigabytes (seen on prefixes).
        // (So the metadata-only read reads the grids too.)
        std::ifstream in(path, std::ios::binary);
        in.exceptions(std::ios::failbit | std::ios::badbit);
        openvdb::io::Stream stream(in, false);
        openvdb::GridPtrVecPtr all = stream.getGrids();
        for (const auto& g : *all) grids.push_back(g);
    } catch (const Error&) {
        throw;
    } catch (const openvdb::Exception& e) {
        throw Error(path, std::string("cannot be read as a VDB: ") + e.what());
    } catch (const std::ios_base::failure&) {
        std::error_code ec;
        throw Error(path, "truncated: its " + std::to_string(std::filesystem::file_size(path, ec)) +
                              " bytes end before its grids do");
    } catch (const std::runtime_error& e) {
        throw Error(path, std::string("cannot be read as a VDB: ") + e.what());
    } catch (const std::bad_alloc&) {
        throw Error(path, "cannot be read as a VDB: it asks for more memory than there is (corrupt?)");
    }
    return grids;
}

std::string grid_list(const std::vector<openvdb::GridBase::Ptr>& grids) {
    std::string s;
    for (const auto& g : grids) {
        std::string type = g->valueType();
        if (has_meta(*g, "nano_type"))
            type = nanovdb::toStr(nanovdb::GridType(g->metaValue<int32_t>("nano_type")));
        s += (s.empty() ? "" : ", ") + g->getName() + " (" + type + ")";
    }
    return s.empty() ? "none" : s;
}

openvdb::GridBase::Ptr find_grid(const std::vector<openvdb::GridBase::Ptr>& grids, const std::string& name) {
    for (const auto& g : grids)
        if (g->getName() == name) return g;
    return nullptr;
}

// The grid a key names (an error where there is none), else the first of `defaults` the file has.
openvdb::GridBase::Ptr optional_grid(const Params& p, const std::vector<openvdb::GridBase::Ptr>& grids,
                                     const char* key, std::initializer_list<const char*> defaults) {
    if (p.has(key)) {
        const std::string name = p.get_string(key);
        if (auto g = find_grid(grids, name)) return g;
        throw Error(p.name(), "no grid named '" + name + "' (it has: " + grid_list(grids) + ")");
    }
    for (const char* name : defaults)
        if (auto g = find_grid(grids, name)) return g;
    return nullptr;
}

// The density grid: `grid=NAME`, else `density`, else the file's one float grid.
openvdb::GridBase::Ptr density_grid(const Params& p, const std::vector<openvdb::GridBase::Ptr>& grids) {
    if (auto g = optional_grid(p, grids, "grid", {"density"})) return g;
    openvdb::GridBase::Ptr only;
    int floats = 0;
    for (const auto& g : grids)
        if (g->isType<openvdb::FloatGrid>() || g->isType<openvdb::DoubleGrid>() ||
            (has_meta(*g, "nano_type") &&
             (g->metaValue<int32_t>("nano_type") == int(nanovdb::GridType::Float) ||
              g->metaValue<int32_t>("nano_type") == int(nanovdb::GridType::Double))))
            only = g, ++floats;
    if (floats == 1) return only;
    throw Error(p.name(),
                std::string(floats ? "several float grids and none named 'density'" : "no float grid") +
                    " (it has: " + grid_list(grids) + "); name one with grid=NAME");
}

// The tile in the grid's index space: bbox=, else the active voxels' box.
openvdb::CoordBBox tile_box(const Params& p, const openvdb::GridBase& grid) {
    const std::string& path = p.name();
    if (p.has("bbox")) {
        const std::vector<double> b = parse_numbers(p.get_string("bbox"), 6, p.spec() + ": bbox");
        openvdb::CoordBBox box;
        for (int a = 0; a < 3; ++a) {
            if (std::abs(b[size_t(a)]) > 1e9 || std::abs(b[size_t(a + 3)]) > 1e9 ||
                b[size_t(a)] != std::floor(b[size_t(a)]) || b[size_t(a + 3)] != std::floor(b[size_t(a + 3)]))
                throw Error(p.spec(), "bbox: expected six integers x0,y0,z0,x1,y1,z1");
            box.min()[a] = int(b[size_t(a)]), box.max()[a] = int(b[size_t(a + 3)]);
            if (box.max()[a] < box.min()[a]) throw Error(p.spec(), "bbox: a maximum below its minimum");
        }
        return box;
    }
    openvdb::CoordBBox box;
    if (has_meta(grid, "nano_type")) {  // (NanoVDB metadata only: its active box)
        if (!has_meta(grid, openvdb::GridBase::META_FILE_BBOX_MIN))
            return openvdb::CoordBBox();  // (unknown from the metadata: the caller reads the grid)
        const auto lo = grid.metaValue<openvdb::Vec3i>(openvdb::GridBase::META_FILE_BBOX_MIN),
                   hi = grid.metaValue<openvdb::Vec3i>(openvdb::GridBase::META_FILE_BBOX_MAX);
        box = openvdb::CoordBBox(openvdb::Coord(lo), openvdb::Coord(hi));
    } else {
        box = grid.evalActiveVoxelBoundingBox();
    }
    if (box.empty()) throw Error(path, "grid '" + grid.getName() + "' has no active voxels (give bbox=)");
    return box;
}

struct Tile {
    openvdb::CoordBBox box;
    int up = 2;
    TextureShape shape;
};

Tile tile_of(const Params& p, const openvdb::CoordBBox& box) {
    Tile t;
    t.box = box;
    t.up = file_texture::up_axis(p);
    const openvdb::Coord ext = box.dim();
    const int u = file_texture::u_axis(t.up), v = file_texture::v_axis(t.up);
    for (int a = 0; a < 3; ++a)
        if (ext[a] > 65536)
            throw Error(p.name(), "a box of " + std::to_string(ext[a]) +
                                      " voxels along an axis (at most 65536; give res=, depth=)");
    const int res = p.get_int("res", 0, 1, 8192), depth = p.get_int("depth", 0, 1, 8192);
    t.shape.nx = res ? res : ext[u];
    t.shape.ny = res ? res : ext[v];
    t.shape.nz = depth ? depth : ext[t.up];
    if (size_t(t.shape.nx) * size_t(t.shape.ny) * size_t(t.shape.nz) > kMaxVoxels)
        throw Error(p.name(), std::to_string(t.shape.nx) + "x" + std::to_string(t.shape.ny) + "x" +
                                  std::to_string(t.shape.nz) +
                                  " texels, more than a texture may have (give res=, depth=)");
    return t;
}

// Samples a grid of `GridT` at every texel centre of the tile (trilinear in index space; the box's own
// voxels exactly where the resolution is the box's), into `out(texel index, value)`.
template <typename GridT, typename Out>
void resample(const GridT& grid, const Tile& t, const Out& out) {
    const int u = file_texture::u_axis(t.up), v = file_texture::v_axis(t.up);
    const openvdb::Coord ext = t.box.dim();
    const int n[3] = {t.shape.nx, t.shape.ny, t.shape.nz};
    const int axis_of[3] = {u, v, t.up};  // texture axis -> grid axis
    tbb::parallel_for(0, t.shape.nz, [&](int z) {
        auto acc = grid.getConstAccessor();
        for (int y = 0; y < t.shape.ny; ++y)
            for (int x = 0; x < t.shape.nx; ++x) {
                const int c[3] = {x, y, z};
                openvdb::Vec3R ijk;
                for (int k = 0; k < 3; ++k) {
                    const int a = axis_of[k];
                    ijk[a] =
                        double(t.box.min()[a]) - 0.5 + (double(c[k]) + 0.5) * double(ext[a]) / double(n[k]);
                }
                out((size_t(z) * size_t(t.shape.ny) + size_t(y)) * size_t(t.shape.nx) + size_t(x),
                    openvdb::tools::BoxSampler::sample(acc, ijk));
            }
    });
}

template <typename F>
void with_float_grid(const openvdb::GridBase::Ptr& g, const std::string& path, const char* what, const F& f) {
    if (auto fg = openvdb::gridConstPtrCast<openvdb::FloatGrid>(g)) return f(*fg);
    if (auto dg = openvdb::gridConstPtrCast<openvdb::DoubleGrid>(g)) {
        // (doubles read as floats: a texel is float)
        const double bg = dg->background();
        openvdb::FloatGrid::Ptr fg = openvdb::FloatGrid::create(float(bg));
        auto acc = fg->getAccessor();
        for (auto it = dg->tree().cbeginValueAll(); it; ++it) {
            if (!it.isValueOn() && *it == bg) continue;
            if (it.isVoxelValue()) {
                acc.setValue(it.getCoord(), float(*it));
                acc.setActiveState(it.getCoord(), it.isValueOn());
            } else {
                openvdb::CoordBBox b;
                it.getBoundingBox(b);
                fg->tree().fill(b, float(*it), it.isValueOn());
            }
        }
        fg->setTransform(dg->transform().copy());
        fg->setGridClass(dg->getGridClass());
        return f(*fg);
    }
    throw Error(path, std::string("grid '") + g->getName() + "' is " + g->valueType() +
                          ", not a float grid (" + what + ")");
}

}  // namespace

bool is_vdb_path(const std::string& name) {
    const std::string l = lower(name);
    return (l.size() > 4 && l.ends_with(".vdb")) || (l.size() > 5 && l.ends_with(".nvdb"));
}

TextureShape vdb_shape(const Params& p) {
    p.check_keys(vdb_keys());
    std::vector<openvdb::GridBase::Ptr> grids = read_grids(p.name(), true);
    openvdb::GridBase::Ptr g = density_grid(p, grids);
    openvdb::CoordBBox box = tile_box(p, *g);
    if (box.empty()) {  // (no bounds in the metadata: read the grid)
        grids = read_grids(p.name(), false);
        g = density_grid(p, grids);
        box = tile_box(p, *g);
    }
    return tile_of(p, box).shape;
}

Volume vdb_texture(const Params& p, const TextureContext& ctx) {
    p.check_keys(vdb_keys());
    const std::string& path = p.name();
    const std::vector<openvdb::GridBase::Ptr> grids = read_grids(path, false);
    const openvdb::GridBase::Ptr dg = density_grid(p, grids);
    const Tile t = tile_of(p, tile_box(p, *dg));
    const file_texture::Conversion conv(p, ctx, t.shape.nz);
    const std::string type = p.has("type") ? lower(p.get_string("type")) : "auto";
    if (type != "auto" && type != "fog" && type != "levelset")
        throw Error(p.spec(), "type: expected fog, levelset or auto, got '" + type + "'");
    const bool level_set =
        type == "levelset" || (type == "auto" && dg->getGridClass() == openvdb::GRID_LEVEL_SET);
    const float glow = float(p.get_double("glow", 1.0, 0.0, 1e9));

    Volume vol = make_volume(t.shape.nx, t.shape.ny, t.shape.nz, path);
    VolumeLevel& l = vol.levels[0];
    std::vector<float> density(l.voxel_count());
    with_float_grid(dg, path, "the density", [&](const openvdb::FloatGrid& g) {
        resample(g, t, [&](size_t i, float d) { density[i] = d; });
    });
    // A level set's distances are in world units: one texel's width there makes the ramp.
    const openvdb::Coord ext = t.box.dim();
    double texel_world = 0.0;
    for (int k = 0; k < 3; ++k) {
        const int a = k == 0 ? file_texture::u_axis(t.up) : k == 1 ? file_texture::v_axis(t.up) : t.up;
        const int n = k == 0 ? t.shape.nx : k == 1 ? t.shape.ny : t.shape.nz;
        texel_world = std::max(texel_world, dg->transform().voxelSize()[a] * double(ext[a]) / double(n));
    }
    bool finite = true;
    for (size_t i = 0; i < density.size(); ++i) {
        const float d = density[i];
        finite = finite && std::isfinite(d);
        const float a =
            level_set ? std::clamp(float(0.5 - double(d) / texel_world), 0.0f, 1.0f) : conv.alpha_of(d);
        l.rgba[i] = glm::vec4(conv.colour, a);
    }
    if (!finite) throw Error(path, "grid '" + dg->getName() + "' holds values that are not finite");
    vol.opaque_hint = level_set;

    // Colour: color_grid=, else Cd or color where present.
    const openvdb::GridBase::Ptr cg = optional_grid(p, grids, "color_grid", {"Cd", "color"});
    if (cg) {
        auto vg = openvdb::gridConstPtrCast<openvdb::Vec3SGrid>(cg);
        if (!vg)
            throw Error(path, "grid '" + cg->getName() + "' is " + cg->valueType() +
                                  ", not a vec3 float grid (the colour)");
        resample(*vg, t, [&](size_t i, const openvdb::Vec3s& c) {
            l.rgba[i] = glm::vec4(glm::clamp(glm::vec3(c.x(), c.y(), c.z()), 0.0f, 1.0f), l.rgba[i].w);
        });
    }
    // Emission: per object unit of path, as L0 of it in the texel.
    const openvdb::GridBase::Ptr eg = optional_grid(p, grids, "emission_grid", {"emission"});
    if (eg) {
        l.emission.assign(l.voxel_count(), glm::vec3(0.0f));
        const float s = glow * conv.L0;
        if (auto vg = openvdb::gridConstPtrCast<openvdb::Vec3SGrid>(eg))
            resample(*vg, t, [&](size_t i, const openvdb::Vec3s& e) {
                l.emission[i] = glm::max(glm::vec3(e.x(), e.y(), e.z()) * s, glm::vec3(0.0f));
            });
        else
            with_float_grid(eg, path, "the emission", [&](const openvdb::FloatGrid& g) {
                resample(g, t, [&](size_t i, float e) { l.emission[i] = glm::vec3(std::max(e * s, 0.0f)); });
            });
        for (const glm::vec3& e : l.emission)
            if (!std::isfinite(e.x + e.y + e.z))
                throw Error(path, "grid '" + eg->getName() + "' holds values that are not finite");
    }
    return vol;
}

void write_vdb_texture(const Volume& volume, const std::string& path, float unit_length) {
    if (volume.levels.empty()) throw Error(path, "the texture has no levels");
    if (!(unit_length > 0.0f)) throw Error(path, "the unit length must be positive");
    initialize_openvdb();
    VolumeLevel unpacked;  // (a packed volume's floats back from its words)
    const VolumeLevel& l = float_level(volume.base(), unpacked);
    // Voxels of the unit length's size: a renderer reading the density as extinction per unit gets
    // the texture's opacity per voxel, at the tile's proportions when the unit length is the layer's.
    const auto xform = openvdb::math::Transform::createLinearTransform(double(unit_length));
    auto density = openvdb::FloatGrid::create(0.0f);
    density->setName("density");
    density->setGridClass(openvdb::GRID_FOG_VOLUME);
    auto colour = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.0f));
    colour->setName("Cd");
    auto normal = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.0f));
    normal->setName("normal");
    normal->setVectorType(openvdb::VEC_COVARIANT_NORMALIZE);
    openvdb::Vec3SGrid::Ptr emission;
    if (!l.emission.empty()) {
        emission = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.0f));
        emission->setName("emission");
    }
    {
        auto da = density->getAccessor();
        auto ca = colour->getAccessor();
        auto na = normal->getAccessor();
        std::optional<openvdb::Vec3SGrid::Accessor> ea;
        if (emission) ea = emission->getAccessor();
        for (int z = 0; z < l.nz; ++z)
            for (int y = 0; y < l.ny; ++y)
                for (int x = 0; x < l.nx; ++x) {
                    const size_t i = l.index(x, y, z);
                    const openvdb::Coord c(x, y, z);
                    const glm::vec4 t = l.rgba[i];
                    if (t.w > 0.0f) da.setValue(c, file_texture::density_of(t.w, unit_length));
                    if (t.x != 0.0f || t.y != 0.0f || t.z != 0.0f)
                        ca.setValue(c, openvdb::Vec3s(t.x, t.y, t.z));
                    if (i < l.normals.size() && l.normals[i] != glm::vec3(0.0f))
                        na.setValue(c, openvdb::Vec3s(l.normals[i].x, l.normals[i].y, l.normals[i].z));
                    if (ea && l.emission[i] != glm::vec3(0.0f)) {
                        const glm::vec3 e = l.emission[i] / unit_length;
                        ea->setValue(c, openvdb::Vec3s(e.x, e.y, e.z));
                    }
                }
        // The tile's two far corners active, so that its active box is the whole tile where its
        // outer layers are empty (a reader takes the active box as the tile).
        da.setValueOn(openvdb::Coord(0, 0, 0));
        da.setValueOn(openvdb::Coord(l.nx - 1, l.ny - 1, l.nz - 1));
    }
    openvdb::GridPtrVec grids{density, colour, normal};
    if (emission) grids.push_back(emission);
    for (auto& g : grids) g->setTransform(xform->copy());
    openvdb::MetaMap meta;
    meta.insertMeta("meso_unit_length", openvdb::FloatMetadata(unit_length));
    meta.insertMeta(
        "meso_note",
        openvdb::StringMetadata("density: extinction per object unit (alpha of a path of length L0 = "
                                "1 - exp(-density L0)); Cd: straight colour; normal: out of dense matter"));
    write_atomically(path, [&](const std::string& tmp) {
        try {
            if (is_nano(path)) {
                std::vector<nanovdb::GridHandle<nanovdb::HostBuffer>> handles;
                handles.push_back(nanovdb::openToNanoVDB(*density));
                handles.push_back(nanovdb::openToNanoVDB(*colour));
                handles.push_back(nanovdb::openToNanoVDB(*normal));
                if (emission) handles.push_back(nanovdb::openToNanoVDB(*emission));
                nanovdb::io::writeGrids(tmp, handles, nanovdb::io::Codec::ZIP);
            } else {
                openvdb::io::File file(tmp);
                file.write(grids, meta);
                file.close();
            }
        } catch (const openvdb::Exception& e) {
            throw Error(path, std::string("cannot be written: ") + e.what());
        } catch (const std::runtime_error& e) {
            throw Error(path, std::string("cannot be written: ") + e.what());
        }
    });
}

}  // namespace meso
