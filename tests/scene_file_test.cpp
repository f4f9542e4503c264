#include <gtest/gtest.h>

#include <glm/geometric.hpp>

#include <cmath>
#include <fstream>

#include "meso/error.h"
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

TEST(SceneFile, SetsEveryOptionItNames) {
    test::TempDir dir;
    SceneDescription p = parse(
        dir, R"J({"name": "Plane (trees)", "mesh": "plane:cells=4", "texture": "trees", "thickness": 0.4,
        "tiling": [2, 3], "width": 320, "height": 200, "camera": {"eye": [1, 2, 3], "target": [0, 0.5, 0], "fov": 30},
        "lights": [{"type": "dir", "direction": [0, 1, 0], "color": [1, 0.9, 0.8]}, {"type": "point", "position": [1, 1, 1]}],
        "samples": 15, "opaque": true, "background": [0, 0, 0, 0], "draw_base": false,
        "paper": {"triangles": 384, "samples": 15, "fps": 16, "texture": "128x128x32"}})J");
    EXPECT_EQ(p.mesh, "plane:cells=4");
    EXPECT_EQ(p.texture, "trees");
    EXPECT_FLOAT_EQ(*p.thickness, 0.4f);
    EXPECT_EQ(p.tiling, glm::vec2(2.0f, 3.0f));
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
    EXPECT_NE(error_of(dir, "[1, 2]").find("/: expected an object"), std::string::npos);
    // Syntax errors give the line and column.
    EXPECT_NE(error_of(dir, "{\n  \"samples\": 10,\n  \"sort\" \"x\"\n}").find("line 3"), std::string::npos);
    EXPECT_NE(error_of(dir, R"J({"lights": [{"type": "dir", "direction": [0, 0, 0]}]})J")
                  .find("/lights/0: direction must not be zero"),
              std::string::npos);
    EXPECT_NE(error_of(dir, R"J({"sort": "bubble"})J").find("/sort: unknown method 'bubble'"), std::string::npos);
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
    for (const Case& c : {Case{{0, 0, 0}, {0, 0, 1}, dist}, Case{{90, 0, 0}, {1, 0, 0}, dist},
                          Case{{180, 45, 3}, {0, s, -s}, 3.0f}, Case{{-90, -30, 2}, {-0.866025f, -0.5f, 0}, 2.0f}}) {
        d.view.orbit = c.orbit;
        const Scene sc = build_scene(d);
        const glm::vec3 want = sc.camera.target + c.distance * c.direction;
        for (int k = 0; k < 3; ++k) EXPECT_NEAR(sc.camera.eye[k], want[k], 1e-4f) << c.orbit.x << "," << c.orbit.y;
        EXPECT_EQ(sc.camera.target, framed.camera.target);
    }
    d.view.eye = glm::vec3(0, 0, 5);
    EXPECT_THROW(build_scene(d), Error);
    d.view.eye.reset();
    d.view.orbit = glm::vec3(0, 90, 0);
    EXPECT_THROW(build_scene(d), Error);
}
