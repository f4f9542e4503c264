// OpenVDB and NanoVDB textures (src/volume/vdb.cpp) against grids made here with OpenVDB's own API:
// Beer-Lambert through a slab of constant density, a grid of a generator's field rendering as the
// generator, a level set becoming an opaque solid, the axes and resampling; round trips through
// write_texture; every prefix of a file refused cleanly; errors naming the file and the problem.
#include <gtest/gtest.h>

#include <openvdb/openvdb.h>
#include <openvdb/tools/LevelSetSphere.h>
#include <filesystem>
#include <fstream>
#include <string>

#include "meso/error.h"
#include "meso/image.h"
#include "meso/volume.h"
#include "slab.h"
#include "test_util.h"

using namespace meso;

namespace {

void write_vdb(const std::string& path, openvdb::GridPtrVec grids) {
    openvdb::initialize();
    openvdb::io::File file(path);
    file.write(grids);
    file.close();
}

// A fog volume of `value` over [0, n)^3 (voxel size `voxel`).
openvdb::FloatGrid::Ptr constant_grid(int n, float value, const char* name = "density", double voxel = 1.0) {
    openvdb::initialize();
    auto g = openvdb::FloatGrid::create(0.0f);
    g->setName(name);
    g->setGridClass(openvdb::GRID_FOG_VOLUME);
    g->fill(openvdb::CoordBBox(openvdb::Coord(0), openvdb::Coord(n - 1)), value, true);
    g->setTransform(openvdb::math::Transform::createLinearTransform(voxel));
    return g;
}

}  // namespace

TEST(VdbTexture, ConstantDensityThroughASlabIsBeerLambert) {
    // Density 0.5, sigma 4: extinction 2 per object unit, as the uniform slab's (a grid made by OpenVDB,
    // with voxels of 0.1 world units, which do not matter: the grid's box is the tile).
    test::TempDir dir;
    write_vdb(dir / "d.vdb", {constant_grid(8, 0.5f, "density", 0.1)});
    test::Slab slab(2.0);
    TextureContext ctx;
    ctx.thickness = slab.h;
    const Volume v = make_texture(dir / "d.vdb" + ":sigma=4", ctx);
    ASSERT_EQ(v.base().nz, 8);
    test::expect_slab_beer_lambert(slab, v, 2.0);
}

TEST(VdbTexture, AGridOfAGeneratorsFieldRendersAsTheGenerator) {
    // The clouds generator's texels, put in OpenVDB grids here (density = -ln(1 - alpha) / L0, Cd =
    // colour), read back as a texture and rendered over the slab against the generator itself.
    test::TempDir dir;
    test::Slab slab(2.0);
    TextureContext ctx;
    ctx.thickness = slab.h;
    const Volume gen = make_texture("clouds:res=32:depth=16", ctx);
    const VolumeLevel& l = gen.base();
    const float L0 = slab.h / float(l.nz);
    openvdb::initialize();
    auto d = openvdb::FloatGrid::create(0.0f);
    d->setName("density");
    auto c = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.0f));
    c->setName("Cd");
    auto da = d->getAccessor();
    auto ca = c->getAccessor();
    for (int z = 0; z < l.nz; ++z)
        for (int y = 0; y < l.ny; ++y)
            for (int x = 0; x < l.nx; ++x) {
                const glm::vec4 t = l.rgba[l.index(x, y, z)];
                da.setValueOn(openvdb::Coord(x, y, z),
                              float(-std::log1p(-double(std::min(t.w, 0.9999999f))) / L0));
                ca.setValueOn(openvdb::Coord(x, y, z), openvdb::Vec3s(t.x, t.y, t.z));
            }
    write_vdb(dir / "clouds.vdb", {d, c});
    const Volume file = make_texture(dir / "clouds.vdb", ctx);
    ASSERT_EQ(file.base().nx, l.nx);
    ASSERT_EQ(file.base().nz, l.nz);
    RenderSettings st;
    st.samples = 4;
    st.unit_length = L0;
    st.background = glm::vec4(0, 0, 0, 1);
    VisibilitySorter sorter;
    const Camera cam = test::slab_views()[1];
    const VisibilityOrder& o = sorter.sort(slab.shell, cam, SortMethod::Sxmpvo);
    Framebuffer a, b;
    make_cpu_renderer()->render({slab.shell, gen, cam, o.back_to_front, st}, a);
    make_cpu_renderer()->render({slab.shell, file, cam, o.back_to_front, st}, b);
    EXPECT_GE(compare_images(a, b).psnr, 40.0);
    EXPECT_GT(mean_rgb_in(a, ImageRect{0, 0, a.width, a.height}), 0.02);  // (something was drawn)
}

TEST(VdbTexture, ALevelSetBecomesAnOpaqueSolid) {
    test::TempDir dir;
    openvdb::initialize();
    // A sphere of radius 10 voxels at (16, 16, 16), narrow band 3 voxels each side, voxel size 0.5.
    auto s = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(5.0f, openvdb::Vec3f(8.0f), 0.5f, 3.0f);
    s->setName("surface");
    write_vdb(dir / "s.vdb", {s});
    const Volume v = make_texture(dir / "s.vdb:bbox=0,0,0,31,31,31", TextureContext{});
    const VolumeLevel& l = v.base();
    ASSERT_EQ(l.nx, 32);
    EXPECT_TRUE(v.opaque_hint);
    // Texel centres are voxel centres: inside (distance < 9.5 voxels) 1, outside (> 10.5) 0, between a
    // ramp through 1/2 at the surface.
    for (int z = 0; z < 32; ++z)
        for (int y = 0; y < 32; ++y)
            for (int x = 0; x < 32; ++x) {
                const double r = glm::length(glm::dvec3(x, y, z) - glm::dvec3(16.0));
                const float a = l.rgba[l.index(x, y, z)].w;
                if (r < 9.4) {
                    EXPECT_EQ(a, 1.0f) << x << "," << y << "," << z;
                }
                if (r > 10.6) {
                    EXPECT_EQ(a, 0.0f) << x << "," << y << "," << z;
                }
                if (std::abs(r - 10.0) < 0.6) {
                    EXPECT_NEAR(a, 0.5 - (r - 10.0), 0.15) << r;
                }
            }
    // The same grid as a fog volume (type=fog) is a density, not a solid.
    const Volume fog = make_texture(dir / "s.vdb:bbox=0,0,0,31,31,31:type=fog", TextureContext{});
    EXPECT_FALSE(fog.opaque_hint);
}

TEST(VdbTexture, TheBoxTheUpAxisAndTheResolution) {
    test::TempDir dir;
    openvdb::initialize();
    // Active voxels over x in [2, 5], y in [0, 2], z in [10, 11]: density x - 2 (mode=alpha: / 4).
    auto g = openvdb::FloatGrid::create(0.0f);
    g->setName("density");
    for (int x = 2; x <= 5; ++x)
        for (int y = 0; y <= 2; ++y)
            for (int z = 10; z <= 11; ++z) g->tree().setValue(openvdb::Coord(x, y, z), float(x - 2) / 4.0f);
    write_vdb(dir / "b.vdb", {g});
    const Volume v = make_texture(dir / "b.vdb:mode=alpha", TextureContext{});
    ASSERT_EQ(v.base().nx, 4);
    ASSERT_EQ(v.base().ny, 3);
    ASSERT_EQ(v.base().nz, 2);
    EXPECT_FLOAT_EQ(v.base().rgba[v.base().index(3, 1, 1)].w, 0.75f);
    EXPECT_EQ(check_texture_spec(dir / "b.vdb").nx, 4);  // from the metadata alone
    // up=x: the grid's x becomes w; u and v its y and z.
    const Volume w = make_texture(dir / "b.vdb:mode=alpha:up=x", TextureContext{});
    EXPECT_EQ(w.base().nx, 3);
    EXPECT_EQ(w.base().ny, 2);
    EXPECT_EQ(w.base().nz, 4);
    EXPECT_FLOAT_EQ(w.base().rgba[w.base().index(1, 1, 3)].w, 0.75f);
    // depth=8 resamples w: texel centres (k + 0.5) / 8 of the box, trilinear between voxel centres.
    const Volume r = make_texture(dir / "b.vdb:mode=alpha:up=x:depth=8", TextureContext{});
    ASSERT_EQ(r.base().nz, 8);
    // (The box is a window on the grid: past it, the grid's background, 0.)
    auto f = [](int i) { return i >= 0 && i <= 3 ? i / 4.0 : 0.0; };
    for (int k = 0; k < 8; ++k) {
        const double x = -0.5 + (k + 0.5) * 4.0 / 8.0;  // in voxels from the box's first
        const int i = int(std::floor(x));
        const double want = f(i) + (x - i) * (f(i + 1) - f(i));
        EXPECT_NEAR(r.base().rgba[r.base().index(1, 1, k)].w, want, 1e-6) << k;
    }
    EXPECT_EQ(check_texture_spec(dir / "b.vdb:depth=8:res=5").nx, 5);
}

TEST(VdbTexture, AWrittenTextureReadsBackToTheSameTexels) {
    // Fur (colour), and a glowing uniform medium (emission), through .vdb and .nvdb.
    test::TempDir dir;
    TextureContext ctx;
    for (const std::string spec : {"fur:res=24:depth=12", "uniform:size=6:sigma=3:emission=0.4,0.2,0.1"}) {
        const Volume v = make_texture(spec, ctx);
        const VolumeLevel& l = v.base();
        const float L0 = ctx.thickness / float(l.nz);
        for (const char* ext : {".vdb", ".nvdb"}) {
            const std::string path = dir / (std::string("t") + ext);
            write_texture(v, path, L0);
            const Volume back = make_texture(path, ctx);
            const VolumeLevel& b = back.base();
            ASSERT_EQ(b.nx, l.nx) << spec << ext;
            ASSERT_EQ(b.ny, l.ny) << spec << ext;
            ASSERT_EQ(b.nz, l.nz) << spec << ext;
            ASSERT_EQ(b.emission.size(), l.emission.size()) << spec << ext;
            for (size_t i = 0; i < l.rgba.size(); ++i) {
                ASSERT_EQ(glm::vec3(b.rgba[i]), glm::vec3(l.rgba[i])) << spec << ext << " " << i;
                ASSERT_NEAR(b.rgba[i].w, l.rgba[i].w, 1e-6f * std::max(1.0f, l.rgba[i].w * 4)) << spec << ext;
                if (!l.emission.empty()) {
                    ASSERT_NEAR(glm::length(b.emission[i] - l.emission[i]), 0.0f,
                                1e-6f * glm::length(l.emission[i]) + 1e-9f);
                }
            }
        }
        // The grids a reader of the file finds: density, Cd, normal (and emission).
        openvdb::initialize();
        openvdb::io::File f(dir / "t.vdb");
        f.open();
        EXPECT_TRUE(f.hasGrid("density"));
        EXPECT_TRUE(f.hasGrid("Cd"));
        EXPECT_TRUE(f.hasGrid("normal"));
        EXPECT_EQ(f.hasGrid("emission"), !l.emission.empty());
        auto n = openvdb::gridPtrCast<openvdb::Vec3SGrid>(f.readGrid("normal"));
        f.close();
        ASSERT_TRUE(n);
        size_t checked = 0;
        for (size_t i = 0; i < l.normals.size() && i < l.voxel_count(); i += 7) {
            const int x = int(i % size_t(l.nx)), y = int(i / size_t(l.nx) % size_t(l.ny)),
                      z = int(i / size_t(l.nx * l.ny));
            const openvdb::Vec3s w = n->tree().getValue(openvdb::Coord(x, y, z));
            EXPECT_EQ(glm::vec3(w.x(), w.y(), w.z()), l.normals[i]);
            ++checked;
        }
        EXPECT_GT(checked, 10u);
    }
}

TEST(VdbTexture, EveryPrefixOfAFileIsRefusedCleanly) {
    test::TempDir dir;
    const Volume v = make_texture("uniform:size=4:sigma=2", TextureContext{});
    for (const char* ext : {".vdb", ".nvdb"}) {
        const std::string path = dir / (std::string("w") + ext);
        write_texture(v, path, 0.01f);
        const std::string whole = test::slurp(path);
        ASSERT_NO_THROW(make_texture(path, TextureContext{}));
        const std::string cut = dir / (std::string("cut") + ext);
        // Every prefix of a file of a few kilobytes.
        for (size_t n = 0; n < whole.size(); n += 1 + n / 512) {
            std::ofstream(cut, std::ios::binary).write(whole.data(), std::streamsize(n));
            try {
                make_texture(cut, TextureContext{});
                ADD_FAILURE() << "a prefix of " << n << " of " << whole.size() << " bytes of " << ext
                              << " was read";
            } catch (const Error& e) {
                EXPECT_NE(e.input().find("cut"), std::string::npos) << e.what();
                if (n > 64) {
                    EXPECT_NE(e.problem().find("truncated"), std::string::npos) << n << ": " << e.what();
                }
            }
        }
    }
}

TEST(VdbTexture, ErrorsNameTheFileAndTheProblem) {
    test::TempDir dir;
    EXPECT_NE(test::texture_error(dir / "none.vdb").find("no such file"), std::string::npos);
    std::ofstream(dir / "text.vdb") << "not a VDB at all\n";
    EXPECT_NE(test::texture_error(dir / "text.vdb").find("cannot be read as a VDB"), std::string::npos);
    std::ofstream(dir / "text.nvdb") << "not a VDB at all\n";
    EXPECT_NE(test::texture_error(dir / "text.nvdb").find("cannot be read as a VDB"), std::string::npos);
    auto v = openvdb::Vec3SGrid::create();
    v->setName("vel");
    v->tree().setValue(openvdb::Coord(0), openvdb::Vec3s(1.0f));
    write_vdb(dir / "g.vdb", {constant_grid(2, 1.0f, "smoke"), constant_grid(2, 1.0f, "heat"), v});
    // Two float grids, none named density: the error lists them.
    const std::string none = test::texture_error(dir / "g.vdb");
    EXPECT_NE(none.find("none named 'density'"), std::string::npos) << none;
    EXPECT_NE(none.find("smoke (float)"), std::string::npos) << none;
    EXPECT_NE(none.find("vel (vec3s)"), std::string::npos) << none;
    EXPECT_NE(test::texture_error(dir / "g.vdb:grid=fog").find("no grid named 'fog'"), std::string::npos);
    EXPECT_NE(test::texture_error(dir / "g.vdb:grid=vel").find("not a float grid"), std::string::npos);
    EXPECT_NE(test::texture_error(dir / "g.vdb:grid=heat:color_grid=smoke").find("not a vec3"),
              std::string::npos);
    EXPECT_EQ(test::texture_error(dir / "g.vdb:grid=heat:color_grid=vel"), "");
    EXPECT_NE(test::texture_error(dir / "g.vdb:grid=heat:bbox=1,2,3").find("bbox"), std::string::npos);
    EXPECT_NE(test::texture_error(dir / "g.vdb:grid=heat:bbox=0,0,0,-1,1,1").find("maximum below"),
              std::string::npos);
    EXPECT_NE(test::texture_error(dir / "g.vdb:grid=heat:type=cloud").find("type: expected"),
              std::string::npos);
    EXPECT_NE(test::texture_error(dir / "g.vdb:grid=heat:res=100000").find("res"), std::string::npos);
    EXPECT_NE(
        test::texture_error(dir / "g.vdb:grid=heat:bbox=0,0,0,9999,9999,9999").find("more than a texture"),
        std::string::npos);
    EXPECT_NE(test::texture_error(dir / "g.vdb:grid=heat:wibble=1").find("wibble"), std::string::npos);
    auto empty = openvdb::FloatGrid::create();
    empty->setName("density");
    write_vdb(dir / "e.vdb", {empty});
    EXPECT_NE(test::texture_error(dir / "e.vdb").find("no active voxels"), std::string::npos);
    auto nan = constant_grid(2, std::nanf(""));
    write_vdb(dir / "n.vdb", {nan});
    EXPECT_NE(test::texture_error(dir / "n.vdb").find("not finite"), std::string::npos);
}
