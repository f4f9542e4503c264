// Mesh files that move (src/mesh/motion.cpp) against independent oracles: numbered OBJ frames against
// the positions written, a glTF node animation written here against its closed form (and its frames
// against still renders of the mesh posed by hand), glTF skinning against the glTF specification's
// formula evaluated here from the file's own JSON and buffers, and the animated test models of
// assimp-testmodels moving with finite positions.
#include <gtest/gtest.h>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/quaternion.hpp>
#include <glm/gtc/type_ptr.hpp>

#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "meso/image.h"
#include "meso/mesh.h"
#include "meso/render.h"
#include "meso/scene.h"
#include "meso/visibility.h"
#include "test_util.h"

using namespace meso;
using nlohmann::json;

namespace {

const char kB64[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

std::string base64(const std::vector<uint8_t>& b) {
    std::string s;
    for (size_t i = 0; i < b.size(); i += 3) {
        const size_t n = std::min<size_t>(3, b.size() - i);
        uint32_t v = uint32_t(b[i]) << 16;
        if (n > 1) v |= uint32_t(b[i + 1]) << 8;
        if (n > 2) v |= uint32_t(b[i + 2]);
        for (size_t k = 0; k < 4; ++k) s += k <= n ? kB64[(v >> (18 - 6 * k)) & 63] : '=';
    }
    return s;
}

std::vector<uint8_t> unbase64(const std::string& s) {
    std::vector<uint8_t> out;
    uint32_t v = 0;
    int n = 0;
    for (char c : s) {
        const char* p = std::strchr(kB64, c);
        if (c == '=' || !p || !c) break;
        v = v << 6 | uint32_t(p - kB64);
        if (++n == 4) {
            out.push_back(uint8_t(v >> 16)), out.push_back(uint8_t(v >> 8)), out.push_back(uint8_t(v));
            v = 0, n = 0;
        }
    }
    if (n == 3) out.push_back(uint8_t(v >> 10)), out.push_back(uint8_t(v >> 2));
    if (n == 2) out.push_back(uint8_t(v >> 4));
    return out;
}

// A 3x3 grid of vertices in z = 0 over [-0.5, 0.5]^2 with uv, as positions, uvs and indices.
struct Grid {
    std::vector<glm::vec3> p;
    std::vector<glm::vec2> uv;
    std::vector<uint16_t> idx;
    Grid() {
        for (int y = 0; y < 3; ++y)
            for (int x = 0; x < 3; ++x) {
                p.emplace_back(0.5f * float(x) - 0.5f, 0.5f * float(y) - 0.5f, 0.0f);
                uv.emplace_back(0.5f * float(x), 0.5f * float(y));
            }
        for (int y = 0; y < 2; ++y)
            for (int x = 0; x < 2; ++x) {
                const uint16_t a = uint16_t(y * 3 + x);
                for (uint16_t i : {a, uint16_t(a + 1), uint16_t(a + 4), a, uint16_t(a + 4), uint16_t(a + 3)})
                    idx.push_back(i);
            }
    }
};

template <typename T>
void append(std::vector<uint8_t>& b, const std::vector<T>& v) {
    while (b.size() % 4) b.push_back(0);
    const size_t at = b.size();
    b.resize(at + v.size() * sizeof(T));
    std::memcpy(b.data() + at, v.data(), v.size() * sizeof(T));
}

// The grid in a glTF whose one node moves: translation (0,0,0) -> (1,0,0) and rotation 0 -> 90 degrees
// about y, both linear over two seconds.
void write_moving_grid(const std::string& path) {
    const Grid g;
    std::vector<uint8_t> buf;
    json views = json::array(), acc = json::array();
    auto add = [&](const auto& data, int type, const char* kind, size_t count, json extra = json::object()) {
        const size_t at = (buf.size() + 3) / 4 * 4;
        append(buf, data);
        views.push_back({{"buffer", 0}, {"byteOffset", at}, {"byteLength", buf.size() - at}});
        json a = {
            {"bufferView", views.size() - 1}, {"componentType", type}, {"count", count}, {"type", kind}};
        a.update(extra);
        acc.push_back(a);
    };
    add(g.p, 5126, "VEC3", g.p.size(), {{"min", {-0.5, -0.5, 0}}, {"max", {0.5, 0.5, 0}}});
    add(g.uv, 5126, "VEC2", g.uv.size());
    add(g.idx, 5123, "SCALAR", g.idx.size());
    add(std::vector<float>{0.0f, 2.0f}, 5126, "SCALAR", 2, {{"min", {0}}, {"max", {2}}});
    add(std::vector<float>{0, 0, 0, 1, 0, 0}, 5126, "VEC3", 2);
    const float s = std::sqrt(0.5f);
    add(std::vector<float>{0, 0, 0, 1, 0, s, 0, s}, 5126, "VEC4", 2);
    const json j = {
        {"asset", {{"version", "2.0"}}},
        {"scene", 0},
        {"scenes", {{{"nodes", {0}}}}},
        {"nodes", {{{"mesh", 0}, {"name", "grid"}}}},
        {"meshes",
         {{{"primitives", {{{"attributes", {{"POSITION", 0}, {"TEXCOORD_0", 1}}}, {"indices", 2}}}}}}},
        {"buffers",
         {{{"byteLength", buf.size()}, {"uri", "data:application/octet-stream;base64," + base64(buf)}}}},
        {"bufferViews", views},
        {"accessors", acc},
        {"animations",
         {{{"name", "slide"},
           {"channels",
            {{{"sampler", 0}, {"target", {{"node", 0}, {"path", "translation"}}}},
             {{"sampler", 1}, {"target", {{"node", 0}, {"path", "rotation"}}}}}},
           {"samplers",
            {{{"input", 3}, {"output", 4}, {"interpolation", "LINEAR"}},
             {{"input", 3}, {"output", 5}, {"interpolation", "LINEAR"}}}}}}}};
    std::ofstream(path) << j.dump();
}

// The closed form of write_moving_grid's node at time t (0..2).
glm::vec3 moved(glm::vec3 p, float t) {
    const float a = glm::radians(45.0f * t);  // (slerp of a single axis: the angle goes linearly)
    return glm::vec3(std::cos(a) * p.x + std::sin(a) * p.z, p.y, -std::sin(a) * p.x + std::cos(a) * p.z) +
           glm::vec3(0.5f * t, 0, 0);
}

void write_obj(const std::string& path, const std::vector<glm::vec3>& p, const Grid& g) {
    std::ofstream o(path);
    for (const glm::vec3& v : p) o << "v " << v.x << " " << v.y << " " << v.z << "\n";
    // (assimp turns glTF's uv, whose v runs down, to v up: the OBJ is given what the glTF gives.)
    for (const glm::vec2& t : g.uv) o << "vt " << t.x << " " << 1.0f - t.y << "\n";
    for (size_t i = 0; i < g.idx.size(); i += 3)
        o << "f " << g.idx[i] + 1 << "/" << g.idx[i] + 1 << " " << g.idx[i + 1] + 1 << "/" << g.idx[i + 1] + 1
          << " " << g.idx[i + 2] + 1 << "/" << g.idx[i + 2] + 1 << "\n";
}

// The rest vertex of `mesh` at p (a loader may reorder a file's vertices).
size_t vertex_at(const TriangleMesh& mesh, glm::vec3 p) {
    for (size_t i = 0; i < mesh.positions.size(); ++i)
        if (glm::length(mesh.positions[i] - p) < 1e-5f) return i;
    ADD_FAILURE() << "no vertex at " << p.x << "," << p.y << "," << p.z;
    return 0;
}

}  // namespace

TEST(MeshMotion, ANumberedSequenceIsItsFramesAtTheirTimes) {
    test::TempDir dir;
    const Grid g;
    for (int k = 0; k < 3; ++k) {
        std::vector<glm::vec3> p = g.p;
        for (glm::vec3& v : p) v += glm::vec3(0.25f * float(k), 0.0f, 0.1f * float(k) * v.x);
        write_obj(dir / ("f_" + std::to_string(1000 + k).substr(1) + ".obj"), p, g);
    }
    MotionOptions o;
    o.fps = 10.0f;
    const auto m = load_mesh_motion(dir / "f_%03d.obj", o);
    ASSERT_TRUE(m);
    EXPECT_FLOAT_EQ(m->duration(), 0.3f);
    const TriangleMesh rest = make_mesh(dir / "f_%03d.obj");  // the first frame
    for (const float t : {0.0f, 0.1f, 0.25f, 0.31f}) {
        const int k = t < 0.1f ? 0 : t < 0.2f ? 1 : t < 0.3f ? 2 : 0;  // (past the end: from the start)
        const std::vector<glm::vec3> p = m->positions(t);
        ASSERT_EQ(p.size(), rest.positions.size());
        for (size_t i = 0; i < p.size(); ++i) {
            const glm::vec3 r = rest.positions[i];
            EXPECT_NEAR(glm::length(p[i] - (r + glm::vec3(0.25f * float(k), 0.0f, 0.1f * float(k) * r.x))),
                        0.0f, 1e-5f)
                << t;
        }
    }
    // A frame of other triangles: an error naming it and the first frame.
    {
        std::ofstream o(dir / "f_001.obj");
        o << "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    }
    try {
        m->positions(0.15f);
        ADD_FAILURE() << "a frame of other topology was read";
    } catch (const Error& e) {
        EXPECT_NE(e.input().find("f_001.obj"), std::string::npos) << e.what();
        EXPECT_NE(e.problem().find("f_000.obj"), std::string::npos) << e.what();
    }
    EXPECT_THROW(load_mesh_motion(dir / "g_%03d.obj"), Error);  // no frames
}

TEST(MeshMotion, AGltfNodeAnimationIsItsClosedForm) {
    test::TempDir dir;
    write_moving_grid(dir / "m.gltf");
    const TriangleMesh rest = make_mesh(dir / "m.gltf");
    const auto m = load_mesh_motion(dir / "m.gltf");
    ASSERT_TRUE(m);
    EXPECT_NEAR(m->duration(), 2.0f, 1e-5f);
    EXPECT_NE(m->description().find("'slide'"), std::string::npos) << m->description();
    for (const float t : {0.0f, 0.5f, 1.3f, 1.99f}) {
        const std::vector<glm::vec3> p = m->positions(t);
        ASSERT_EQ(p.size(), rest.positions.size());
        for (size_t i = 0; i < p.size(); ++i)
            EXPECT_NEAR(glm::length(p[i] - moved(rest.positions[i], t)), 0.0f, 1e-5f) << t << " " << i;
    }
    EXPECT_EQ(m->positions(2.5f), m->positions(0.5f));  // (it loops)
    auto animation = [](const char* name) {
        MotionOptions o;
        o.animation = name;
        return o;
    };
    EXPECT_FALSE(load_mesh_motion(dir / "m.gltf", animation("none")));
    EXPECT_TRUE(load_mesh_motion(dir / "m.gltf", animation("0")));
    EXPECT_TRUE(load_mesh_motion(dir / "m.gltf", animation("slide")));
    try {
        load_mesh_motion(dir / "m.gltf", animation("walk"));
        ADD_FAILURE();
    } catch (const Error& e) {
        EXPECT_NE(e.problem().find("0 'slide'"), std::string::npos) << e.what();  // the ones it has
    }
}

TEST(MeshMotion, FramesOfAnAnimatedGltfAreStillRendersOfTheMeshPosedByHand) {
    test::TempDir dir;
    write_moving_grid(dir / "m.gltf");
    const Grid g;
    auto describe = [&](const std::string& mesh, float time) {
        SceneDescription d;
        d.mesh = mesh;
        d.texture = "fur:res=32:depth=16";
        d.thickness = 0.1f;
        d.tiling = glm::vec2(2.0f);
        d.time = time;
        d.view.width = 96, d.view.height = 96;
        d.view.eye = glm::vec3(0.4f, 1.1f, 2.2f);
        d.view.target = glm::vec3(0.4f, 0.0f, 0.0f);
        d.render.lights.push_back(Light{});  // (one light for both, not one from each view)
        return d;
    };
    VisibilitySorter sorter;
    auto renderer = make_cpu_renderer();
    for (const float t : {0.6f, 1.5f}) {
        std::vector<glm::vec3> p = g.p;
        for (glm::vec3& v : p) v = moved(v, t);
        write_obj(dir / "still.obj", p, g);
        Framebuffer a, b;
        const Scene animated = build_scene(describe(dir / "m.gltf", t));
        ASSERT_TRUE(animated.motion);
        render_frame(animated, sorter, *renderer, a);
        render_frame(build_scene(describe(dir / "still.obj", 0.0f)), sorter, *renderer, b);
        EXPECT_GE(compare_images(a, b).psnr, 40.0) << t;
        EXPECT_GT(mean_rgb_in(a, ImageRect{0, 0, 96, 96}), 0.01);
    }
}

TEST(MeshMotion, GltfSkinningIsTheSpecificationsFormula) {
    // simple_skin.gltf (assimp-testmodels): the glTF specification's skinning, v' = sum_i w_i
    // G(joint_i) IBM_i v, evaluated here from the file's JSON and buffers, node poses from its LINEAR
    // samplers (rotation by slerp), against the motion assimp's import gives.
    const std::string path = std::string(test::models()) + "/glTF2/simple_skin/simple_skin.gltf";
    std::ifstream in(path);
    if (!in) GTEST_SKIP() << "assimp-testmodels is not installed";
    const json j = json::parse(in);
    std::vector<std::vector<uint8_t>> buffers;
    for (const json& b : j["buffers"]) {
        const std::string uri = b["uri"];
        buffers.push_back(unbase64(uri.substr(uri.find(',') + 1)));
    }
    auto read = [&](int a) {  // an accessor's values as floats
        const json& ac = j["accessors"][size_t(a)];
        const json& v = j["bufferViews"][size_t(ac["bufferView"].get<int>())];
        const int type = ac["componentType"], count = ac["count"];
        const std::string kind = ac["type"];
        const int n = kind == "SCALAR" ? 1
                      : kind == "VEC2" ? 2
                      : kind == "VEC3" ? 3
                      : kind == "VEC4" ? 4
                                       : 16;
        const int size = type == 5126 || type == 5125 ? 4 : type == 5123 ? 2 : 1;
        const int stride = v.value("byteStride", n * size);
        const uint8_t* base = buffers[size_t(v["buffer"].get<int>())].data() + v.value("byteOffset", 0) +
                              ac.value("byteOffset", 0);
        std::vector<float> out;
        for (int i = 0; i < count; ++i)
            for (int c = 0; c < n; ++c) {
                const uint8_t* p = base + i * stride + c * size;
                float f = 0.0f;
                if (type == 5126) std::memcpy(&f, p, 4);
                if (type == 5123) f = float(uint16_t(p[0] | p[1] << 8));
                if (type == 5121) f = float(p[0]);
                out.push_back(f);
            }
        return out;
    };
    const json& prim = j["meshes"][0]["primitives"][0];
    const std::vector<float> pos = read(prim["attributes"]["POSITION"]),
                             joints = read(prim["attributes"]["JOINTS_0"]),
                             weights = read(prim["attributes"]["WEIGHTS_0"]);
    const json& skin = j["skins"][0];
    const std::vector<float> ibm = read(skin["inverseBindMatrices"]);
    const json& anim = j["animations"][0];
    auto global = [&](int node, float t) {  // the node's world transform at t, its parents' applied
        std::vector<int> parent(j["nodes"].size(), -1);
        for (size_t n = 0; n < j["nodes"].size(); ++n)
            for (const json& c : j["nodes"][n].value("children", json::array()))
                parent[size_t(c.get<int>())] = int(n);
        glm::mat4 g(1.0f);
        for (int n = node; n >= 0; n = parent[size_t(n)]) {
            const json& nd = j["nodes"][size_t(n)];
            glm::vec3 tr(0.0f);
            glm::quat q(1, 0, 0, 0);
            if (nd.contains("translation"))
                tr = glm::vec3(nd["translation"][0], nd["translation"][1], nd["translation"][2]);
            if (nd.contains("rotation"))
                q = glm::quat(nd["rotation"][3], nd["rotation"][0], nd["rotation"][1], nd["rotation"][2]);
            for (const json& ch : anim["channels"]) {
                if (ch["target"]["node"] != n || ch["target"]["path"] != "rotation") continue;
                const json& s = anim["samplers"][size_t(ch["sampler"].get<int>())];
                const std::vector<float> in = read(s["input"]), out = read(s["output"]);
                size_t k = 0;
                while (k + 2 < in.size() && t >= in[k + 1]) ++k;
                const float f = std::clamp((t - in[k]) / (in[k + 1] - in[k]), 0.0f, 1.0f);
                const glm::quat a(out[4 * k + 3], out[4 * k], out[4 * k + 1], out[4 * k + 2]),
                    b(out[4 * k + 7], out[4 * k + 4], out[4 * k + 5], out[4 * k + 6]);
                q = glm::normalize(glm::slerp(a, b, f));  // (the file's are off unit by 1e-4)
            }
            g = glm::translate(glm::mat4(1.0f), tr) * glm::mat4_cast(q) * g;
        }
        return g;
    };
    const TriangleMesh rest = make_mesh(path);
    const auto m = load_mesh_motion(path);
    ASSERT_TRUE(m);
    for (const float t : {0.0f, 1.25f, 2.7f, 4.0f}) {
        const std::vector<glm::vec3> got = m->positions(t);
        for (size_t v = 0; v < pos.size() / 3; ++v) {
            const glm::vec4 p(pos[3 * v], pos[3 * v + 1], pos[3 * v + 2], 1.0f);
            glm::vec4 want(0.0f);
            for (int i = 0; i < 4; ++i) {
                const float w = weights[4 * v + size_t(i)];
                if (w == 0.0f) continue;
                const int joint = skin["joints"][size_t(joints[4 * v + size_t(i)])];
                want +=
                    w * (global(joint, t) * glm::make_mat4(&ibm[16 * size_t(joints[4 * v + size_t(i)])]) * p);
            }
            const glm::vec3 g = got[vertex_at(rest, glm::vec3(p))];
            EXPECT_NEAR(glm::length(g - glm::vec3(want)), 0.0f, 1e-4f) << "t " << t << " vertex " << v;
        }
    }
}

TEST(MeshMotion, TheAnimatedTestModelsMoveWithFinitePositions) {
    // assimp-testmodels' skinned FBX, morph-target glTF and nested Collada animation.
    for (const char* file : {"/FBX/animation_with_skeleton.fbx",
                             "/glTF2/glTF-Sample-Models/AnimatedMorphCube-glTF/AnimatedMorphCube.gltf",
                             "/Collada/box_nested_animation.dae"}) {
        const std::string path = std::string(test::models()) + file;
        if (!std::ifstream(path)) GTEST_SKIP() << "assimp-testmodels is not installed";
        const TriangleMesh rest = make_mesh(path);
        const auto m = load_mesh_motion(path);
        ASSERT_TRUE(m) << file;
        ASSERT_GT(m->duration(), 0.0f) << file;
        const std::vector<glm::vec3> a = m->positions(0.0f), b = m->positions(0.4f * m->duration());
        ASSERT_EQ(a.size(), rest.positions.size()) << file;
        float moved_by = 0.0f;
        for (size_t i = 0; i < a.size(); ++i) {
            ASSERT_TRUE(std::isfinite(a[i].x + a[i].y + a[i].z + b[i].x + b[i].y + b[i].z)) << file;
            moved_by = std::max(moved_by, glm::length(a[i] - b[i]));
        }
        EXPECT_GT(moved_by, 1e-3f * compute_bounds(rest.positions).radius) << file;
        const std::vector<glm::vec3> c = m->positions(m->duration() * 1.4f);  // (it loops)
        for (size_t i = 0; i < b.size(); ++i)
            ASSERT_NEAR(glm::length(c[i] - b[i]), 0.0f, 1e-4f * compute_bounds(rest.positions).radius)
                << file;
    }
}
