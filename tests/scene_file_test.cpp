#include <gtest/gtest.h>

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>

#include "meso/error.h"
#include "meso/image.h"
#include "meso/scene.h"
#include "test_util.h"

using namespace meso;

namespace {
SceneDescription parse(const test::TempDir& dir, const std::string& json) {
    std::ofstream(dir / "s.json") << json;
    SceneDescription d;
    read_scene_file(dir / "s.json", d);
    return d;
}
std::string error_of(const test::TempDir& dir, const std::string& json) {
    try {
        parse(dir, json);
    } catch (const Error& e) {
        return e.what();
    }
    return "";
}
}  // namespace

TEST(SceneFile, ANumberOutOfRangeIsAnErrorNotACrash) {
    // (Found by fuzz_scene: nlohmann's out_of_range escaped the reader and terminated the process.)
    test::TempDir dir;
    EXPECT_NE(error_of(dir, R"J({"samples": 77e5170})J").find("invalid JSON"), std::string::npos);
}

TEST(SceneFile, SetsEveryOptionItNames) {
    test::TempDir dir;
    SceneDescription p = parse(
        dir, R"J({"name": "Plane (trees)", "mesh": "plane:cells=4", "texture": "trees", "thickness": 0.4,
        "tiling": [2, 3], "width": 320, "height": 200, "camera": {"eye": [1, 2, 3], "target": [0, 0.5, 0], "fov": 30},
        "lights": [{"type": "dir", "direction": [0, 1, 0], "color": [1, 0.9, 0.8]}, {"type": "point", "position": [1, 1, 1]}],
        "samples": 15, "opaque": true, "background": [0, 0, 0, 0], "draw_base": false, "lod_bias": -0.5,
        "min_samples_per_voxel": 0.5, "max_samples_per_voxel": 3,
        "paper": {"triangles": 384, "samples": 15, "fps": 16, "texture": "128x128x32"}})J");
    EXPECT_EQ(p.mesh, "plane:cells=4");
    EXPECT_EQ(p.texture, "trees");
    EXPECT_FLOAT_EQ(*p.thickness, 0.4f);
    EXPECT_EQ(*p.tiling, glm::vec2(2.0f, 3.0f));
    EXPECT_EQ(p.view.width, 320);
    EXPECT_EQ(p.view.height, 200);
    EXPECT_EQ(*p.view.eye, glm::vec3(1.0f, 2.0f, 3.0f));
    EXPECT_EQ(*p.view.target, glm::vec3(0.0f, 0.5f, 0.0f));
    EXPECT_FLOAT_EQ(p.view.fov_degrees, 30.0f);
    ASSERT_EQ(p.render.lights.size(), 2u);
    EXPECT_EQ(p.render.lights[0].type, Light::Type::Directional);
    EXPECT_EQ(p.render.lights[0].vector, glm::vec3(0.0f, 1.0f, 0.0f));
    EXPECT_EQ(p.render.lights[0].colour, glm::vec3(1.0f, 0.9f, 0.8f));
    EXPECT_EQ(p.render.lights[1].type, Light::Type::Point);
    EXPECT_EQ(p.render.lights[1].vector, glm::vec3(1.0f));
    EXPECT_EQ(p.render.lights[1].colour, glm::vec3(1.0f));  // the default colour
    EXPECT_EQ(p.render.samples, 15);
    EXPECT_TRUE(p.render.opaque);
    EXPECT_FALSE(p.render.draw_base);
    EXPECT_FLOAT_EQ(p.render.lod_bias, -0.5f);
    EXPECT_FLOAT_EQ(p.render.min_samples_per_voxel, 0.5f);
    EXPECT_FLOAT_EQ(p.render.max_samples_per_voxel, 3.0f);
    EXPECT_EQ(p.render.background, glm::vec4(0.0f));
    EXPECT_EQ(p.name, "Plane (trees)");
    EXPECT_DOUBLE_EQ(p.paper.fps, 16.0);
    EXPECT_EQ(p.paper.triangles, 384);
    // Keys the file does not name keep their defaults.
    EXPECT_EQ(p.sort, SortMethod::Sxmpvo);
    EXPECT_EQ(p.render.base_colour, SceneDescription{}.render.base_colour);
}

TEST(SceneFile, BadValuesNameTheirJsonPath) {
    test::TempDir dir;
    EXPECT_NE(
        error_of(dir, R"J({"camera": {"eye": [1, 2]}})J").find("/camera/eye: expected an array of 3 numbers"),
        std::string::npos);
    EXPECT_NE(error_of(dir, R"J({"camera": {"eye": [1, "x", 3]}})J").find("/camera/eye/1: expected a number"),
              std::string::npos);
    EXPECT_NE(error_of(dir, R"J({"samples": 2.5})J").find("/samples: expected an integer"),
              std::string::npos);
    EXPECT_NE(error_of(dir, R"J({"lights": [{"type": "spot"}]})J").find("/lights/0/type"), std::string::npos);
    EXPECT_NE(error_of(dir, R"J({"bogus": 1})J").find("/bogus: unknown key (valid: name, mesh"),
              std::string::npos);
    EXPECT_NE(error_of(dir, R"J({"camera": {"fov": 40, "zoom": 2}})J").find("/camera/zoom: unknown key"),
              std::string::npos);
    EXPECT_NE(error_of(dir, R"J({"opaque": "yes"})J").find("/opaque: expected true or false"),
              std::string::npos);
    EXPECT_NE(error_of(dir, R"J({"lod_bias": "sharp"})J").find("/lod_bias: expected a number"),
              std::string::npos);
    EXPECT_NE(error_of(dir, "[1, 2]").find("/: expected an object"), std::string::npos);
    // Syntax errors give the line and column.
    EXPECT_NE(error_of(dir, "{\n  \"samples\": 10,\n  \"sort\" \"x\"\n}").find("line 3"), std::string::npos);
    EXPECT_NE(error_of(dir, R"J({"lights": [{"type": "dir", "direction": [0, 0, 0]}]})J")
                  .find("/lights/0: direction must not be zero"),
              std::string::npos);
    EXPECT_NE(error_of(dir, R"J({"sort": "bubble"})J").find("/sort: unknown method 'bubble'"),
              std::string::npos);
    EXPECT_NE(error_of(dir, R"J({"uv": "cubic"})J").find("/uv: unknown mode 'cubic'"), std::string::npos);
    SceneDescription d;
    EXPECT_THROW(read_scene_file(dir / "none.json", d), Error);
}

TEST(SceneFile, RelativeMeshPathsAreRelativeToTheSceneFile) {
    test::TempDir dir;
    std::ofstream(dir / "m.obj") << "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    SceneDescription p = parse(dir, R"J({"mesh": "m.obj"})J");
    EXPECT_EQ(p.mesh, dir / "m.obj");
}

TEST(Scene, AnOrbitPlacesTheEyeAroundTheTarget) {
    // Against the closed form: azimuth about +y from +z towards +x, elevation above the horizon, the
    // framing's distance unless given; an orbit and an eye together are refused.
    SceneDescription d;
    d.mesh = "sphere:segments=12:rings=6";
    d.texture = "fur:res=8:depth=4";
    d.view.width = d.view.height = 32;
    const Scene framed = build_scene(d);
    const float dist = glm::length(framed.camera.eye - framed.camera.target);
    struct Case {
        glm::vec3 orbit, direction;
        float distance;
    };
    const float s = std::sqrt(0.5f);
    for (const Case& c :
         {Case{{0, 0, 0}, {0, 0, 1}, dist}, Case{{90, 0, 0}, {1, 0, 0}, dist},
          Case{{180, 45, 3}, {0, s, -s}, 3.0f}, Case{{-90, -30, 2}, {-0.866025f, -0.5f, 0}, 2.0f}}) {
        d.view.orbit = c.orbit;
        const Scene sc = build_scene(d);
        const glm::vec3 want = sc.camera.target + c.distance * c.direction;
        for (int k = 0; k < 3; ++k)
            EXPECT_NEAR(sc.camera.eye[k], want[k], 1e-4f) << c.orbit.x << "," << c.orbit.y;
        EXPECT_EQ(sc.camera.target, framed.camera.target);
    }
    d.view.eye = glm::vec3(0, 0, 5);
    EXPECT_THROW(build_scene(d), Error);
    d.view.eye.reset();
    d.view.orbit = glm::vec3(0, 90, 0);
    EXPECT_THROW(build_scene(d), Error);
}

namespace {
SceneDescription file_scene(const std::string& model) {
    SceneDescription d;
    d.mesh = std::string(test::models()) + "/" + model;
    d.texture = "fur:res=8:depth=4";
    d.view.width = d.view.height = 16;
    return d;
}
bool has_note(const Scene& sc, const std::string& text) {
    for (const auto& n : sc.notes)
        if (n.text.find(text) != std::string::npos) return true;
    return false;
}
}  // namespace

TEST(Scene, AStretchedFileUvIsReplacedByAnAtlasOfOneDensity) {
    // The issue's three meshes: their own uv measures far beyond 2.5 (duck 70.9 and 14.5 under the
    // 12 x 6 tiling); with default options the texture coordinates the shell uses measure at most 2.5
    // in density spread and in anisotropy, in object units, and the command says why it replaced them.
    for (const char* model : {"Collada/duck.dae", "PLY/Wuson.ply", "OBJ/spider.obj"}) {
        const Scene sc = build_scene(file_scene(model));
        EXPECT_TRUE(has_note(sc, "too stretched")) << model;
        EXPECT_EQ(sc.uv_source.rfind("auto", 0), 0u) << model;
        EXPECT_GT(sc.tile_size, 0.0f);
        const UvStretch st = measure_uv(sc.mesh, sc.tiling * sc.tile_size);
        ASSERT_TRUE(st.measured);
        EXPECT_LE(st.density_spread, 2.5f) << model;
        EXPECT_LE(st.anisotropy, 2.5f) << model;
        EXPECT_NEAR(st.texels_per_unit, 1.0f, 0.1f) << model;
        EXPECT_FLOAT_EQ(sc.uv_stretch.anisotropy, st.anisotropy);
    }
    // 3DS/fels.3ds has no uv (its rocks were stretched by the spherical fallback): an atlas, said so.
    const Scene rock = build_scene(file_scene("3DS/fels.3ds"));
    EXPECT_TRUE(has_note(rock, "has no uv")) << rock.uv_source;
    EXPECT_EQ(rock.uv_source.rfind("auto", 0), 0u);
    EXPECT_LE(rock.uv_stretch.anisotropy, 1.25f);
    EXPECT_LE(rock.uv_stretch.density_spread, 1.25f);
}

TEST(Scene, AUsableFileUvIsRescaledAndTilesByLength) {
    // BoxTextured.glb's uv is an atlas of the cube's faces: kept, rescaled to object units, and a tile
    // spans sqrt(area / 72) by default or --tile-size; a generator mesh still counts 12 x 6 repeats.
    SceneDescription d = file_scene("glTF2/BoxTextured-glTF-Binary/BoxTextured.glb");
    Scene sc = build_scene(d);
    EXPECT_EQ(sc.uv_source.rfind("file's", 0), 0u) << sc.uv_source;
    double area = 0.0;
    for (size_t t = 0; t < sc.mesh.triangle_count(); ++t) {
        const glm::vec3 a = sc.mesh.positions[sc.mesh.indices[3 * t]];
        area += 0.5 * glm::length(glm::cross(sc.mesh.positions[sc.mesh.indices[3 * t + 1]] - a,
                                             sc.mesh.positions[sc.mesh.indices[3 * t + 2]] - a));
    }
    EXPECT_NEAR(sc.tile_size, std::sqrt(area / 72.0), 1e-4);
    EXPECT_NEAR(sc.tiling.x, 1.0f / sc.tile_size, 1e-3f);
    EXPECT_NEAR(sc.shell_options.thickness, kThicknessPerTile * sc.tile_size, 1e-5f);
    EXPECT_NEAR(measure_uv(sc.mesh).texels_per_unit, 1.0f, 1e-3f);
    d.tile_size = 0.25f;
    sc = build_scene(d);
    EXPECT_FLOAT_EQ(sc.tiling.x, 4.0f);
    EXPECT_FLOAT_EQ(sc.tiling.y, 4.0f);
    d.tile_size = -1.0f;
    EXPECT_THROW(build_scene(d), Error);

    SceneDescription g;
    g.mesh = "sphere:segments=12:rings=6";
    g.texture = "fur:res=8:depth=4";
    g.view.width = g.view.height = 16;
    sc = build_scene(g);
    EXPECT_EQ(sc.tiling, kDefaultTiling);
    EXPECT_EQ(sc.tile_size, 0.0f);
}

TEST(Scene, MoreRaysPerPixelConvergeToASixteenRayReference) {
    // Silhouettes of a torus and its base alias at one ray per pixel: against the exact reference at 16
    // rays per pixel (its own stratified grid), the CPU renderer's PSNR rises with the ray count, and a
    // count that is not a square is refused.
    SceneDescription d;
    d.mesh = "torus:segments=24:sides=12";
    d.texture = "uniform:sigma=30:size=8";
    d.view.width = d.view.height = 40;
    d.render.samples = 32;
    const Scene sc = build_scene(d);
    VisibilitySorter sorter;
    auto reference = make_reference_renderer(8.0f);
    auto cpu = make_cpu_renderer();
    RenderSettings s = sc.settings;
    s.spp = 16;
    Framebuffer ref;
    render_frame(sc, s, sorter, *reference, ref);
    ASSERT_EQ(ref.width, 40);
    double last = 0.0;
    for (int spp : {1, 4, 16}) {
        s.spp = spp;
        Framebuffer img;
        render_frame(sc, s, sorter, *cpu, img);
        ASSERT_EQ(img.width, 40);
        const double p = compare_images(img, ref).psnr;
        std::printf("spp %d: PSNR %.1f dB\n", spp, p);
        EXPECT_GT(p, last + 3.0) << spp;
        last = p;
    }
    EXPECT_GT(last, 35.0);
    s.spp = 3;
    Framebuffer img;
    EXPECT_THROW(render_frame(sc, s, sorter, *cpu, img), Error);
}

TEST(Scene, AZUpFileStandsUpAndFacesTheDefaultView) {
    // BLEND/HUMAN.blend is a standing figure in Blender's Z-up frame: by the .blend convention it is
    // turned Y-up (tallest along y), and --up-axis y keeps it lying along z.
    auto extent = [](const Scene& sc) {
        const Bounds b = compute_bounds(sc.mesh.positions);
        return b.hi - b.lo;
    };
    SceneDescription d = file_scene("BLEND/HUMAN.blend");
    const Scene turned = build_scene(d);
    EXPECT_TRUE(has_note(turned, "Z-up"));
    glm::vec3 e = extent(turned);
    EXPECT_GT(e.y, 1.5f * std::max(e.x, e.z));
    d.up_axis = SceneDescription::UpAxis::Y;
    e = extent(build_scene(d));
    EXPECT_GT(e.z, 1.5f * std::max(e.x, e.y));
    // A Y-up generator mesh turned by --up-axis z: a cylinder along y comes out along -z turned y.
    SceneDescription g;
    g.mesh = "cylinder:radius=0.2:height=4";
    g.texture = "fur:res=8:depth=4";
    g.view.width = g.view.height = 16;
    g.up_axis = SceneDescription::UpAxis::Z;
    e = extent(build_scene(g));
    EXPECT_GT(e.z, 4.0f * e.y);
}

TEST(Scene, LongStagesReportProgressToTheCaller) {
    // Loading, mapping, each round of the shell's fit and the texture: reported as they start, in
    // order, through the caller's callback (the library prints nothing itself).
    std::vector<std::string> stages;
    const Scene sc =
        build_scene(file_scene("PLY/Wuson.ply"), [&](const std::string& stage, float, const std::string&) {
            if (stages.empty() || stages.back() != stage) stages.push_back(stage);
        });
    ASSERT_GE(stages.size(), 4u);
    EXPECT_EQ(stages.front().rfind("loading ", 0), 0u);
    EXPECT_NE(std::find(stages.begin(), stages.end(), "fitting the shell"), stages.end());
    EXPECT_EQ(stages.back(), "generating the texture");
    EXPECT_FALSE(sc.shell_options.progress);  // not kept past the call
}
