#include <gtest/gtest.h>

#include <fstream>

#include "meso/error.h"
#include "options.h"
#include "test_util.h"

using namespace meso;
using namespace meso::app;

namespace {
struct Parsed {
    SceneOptions scene;
    RenderOptions render;
    PaperRow paper;
};
Parsed parse(const test::TempDir& dir, const std::string& json) {
    std::ofstream(dir / "s.json") << json;
    Parsed p;
    apply_scene_file(dir / "s.json", p.scene, p.render, p.paper);
    return p;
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

TEST(SceneFile, SetsEveryOptionItNames) {
    test::TempDir dir;
    Parsed p = parse(
        dir, R"J({"name": "Plane (trees)", "mesh": "plane:cells=4", "texture": "trees", "thickness": 0.4,
        "tiling": [2, 3], "width": 320, "height": 200, "camera": {"eye": [1, 2, 3], "target": [0, 0.5, 0], "fov": 30},
        "lights": [{"type": "dir", "direction": [0, 1, 0], "color": [1, 0.9, 0.8]}, {"type": "point", "position": [1, 1, 1]}],
        "samples": 15, "opaque": true, "background": [0, 0, 0, 0], "draw_base": false,
        "paper": {"triangles": 384, "samples": 15, "fps": 16, "texture": "128x128x32"}})J");
    EXPECT_EQ(p.scene.mesh, "plane:cells=4");
    EXPECT_EQ(p.scene.texture, "trees");
    EXPECT_FLOAT_EQ(*p.scene.thickness, 0.4f);
    EXPECT_EQ(p.scene.tiling, "2,3");
    EXPECT_EQ(p.scene.width, 320);
    EXPECT_EQ(p.scene.eye, "1,2,3");
    EXPECT_EQ(p.scene.target, "0,0.5,0");
    EXPECT_FLOAT_EQ(p.scene.fov, 30.0f);
    ASSERT_EQ(p.render.lights.size(), 2u);
    EXPECT_EQ(p.render.lights[0], "dir:0,1,0:1,0.9,0.8");
    EXPECT_EQ(p.render.lights[1], "point:1,1,1");
    EXPECT_EQ(p.render.samples, 15);
    EXPECT_TRUE(p.render.opaque);
    EXPECT_TRUE(p.render.no_base);
    EXPECT_EQ(p.paper.name, "Plane (trees)");
    EXPECT_DOUBLE_EQ(p.paper.fps, 16.0);
    // Keys the file does not name keep their defaults.
    EXPECT_EQ(p.render.sort, "sxmpvo");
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
    EXPECT_NE(error_of(dir, "[1, 2]").find("/: expected an object"), std::string::npos);
    // Syntax errors give the line and column.
    EXPECT_NE(error_of(dir, "{\n  \"samples\": 10,\n  \"sort\" \"x\"\n}").find("line 3"), std::string::npos);
    Parsed p;
    EXPECT_THROW(apply_scene_file(dir / "none.json", p.scene, p.render, p.paper), Error);
}

TEST(SceneFile, RelativeMeshPathsAreRelativeToTheSceneFile) {
    test::TempDir dir;
    std::ofstream(dir / "m.obj") << "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    Parsed p = parse(dir, R"J({"mesh": "m.obj"})J");
    EXPECT_EQ(p.scene.mesh, dir / "m.obj");
}
