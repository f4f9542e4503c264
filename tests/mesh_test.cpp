#include <gtest/gtest.h>
#include <glm/geometric.hpp>
#include <glm/gtc/constants.hpp>

#include <array>
#include <chrono>
#include <cmath>
#include <fstream>
#include <map>
#include <random>
#include <set>

#include "meso/error.h"
#include "meso/mesh.h"
#include "meso/scene.h"
#include "meso/shell.h"
#include "test_util.h"

using namespace meso;

namespace {
// Divergence theorem: positive for a closed mesh wound counter-clockwise seen from outside.
double signed_volume(const TriangleMesh& m) {
    double v = 0;
    for (size_t t = 0; t < m.triangle_count(); ++t) {
        glm::dvec3 a = m.positions[m.indices[3 * t]], b = m.positions[m.indices[3 * t + 1]],
                   c = m.positions[m.indices[3 * t + 2]];
        v += glm::dot(a, glm::cross(b, c)) / 6.0;
    }
    return v;
}
}  // namespace

TEST(MeshGenerators, ClosedMeshesAreOutwardWoundWithTheRightVolume) {
    const double pi = glm::pi<double>();
    EXPECT_NEAR(signed_volume(make_uv_sphere(1.0f, 128, 64)), 4.0 / 3.0 * pi, 0.01 * 4.0 / 3.0 * pi);
    EXPECT_NEAR(signed_volume(make_icosphere(2.0f, 4)), 4.0 / 3.0 * pi * 8, 0.01 * 4.0 / 3.0 * pi * 8);
    EXPECT_NEAR(signed_volume(make_torus(1.0f, 0.3f, 96, 48)), 2 * pi * pi * 1.0 * 0.09,
                0.01 * 2 * pi * pi * 0.09);
}

TEST(MeshGenerators, TriangleCountsOfThePapersMeshes) {
    EXPECT_EQ(make_plane(2.0f, 4).triangle_count(), 32u);                // Table 1 "Plane"
    EXPECT_EQ(make_cylinder(1.0f, 2.0f, 20, 3).triangle_count(), 120u);  // Table 1 "Tube"
    EXPECT_EQ(make_uv_sphere(1.0f, 8, 4).triangle_count(), 8u * 2 + 8u * 2 * 2);
    EXPECT_EQ(make_vase(2.0f, 72, 60).triangle_count(), 8640u);  // Table 1 "Vase"
}

namespace {
// Union-find over welded (by exact position) vertices: connected pieces and boundary loops.
struct Topology {
    size_t components = 0, boundary_loops = 0, nonmanifold_edges = 0;
    std::vector<uint32_t> piece;  // per mesh vertex: a label of its connected piece
};
Topology topology(const TriangleMesh& m) {
    std::map<std::array<float, 3>, uint32_t> weld;
    std::vector<uint32_t> w(m.vertex_count());
    for (size_t v = 0; v < m.vertex_count(); ++v)
        w[v] = weld.emplace(std::array<float, 3>{m.positions[v].x, m.positions[v].y, m.positions[v].z},
                            uint32_t(weld.size()))
                   .first->second;
    std::vector<uint32_t> parent(weld.size());
    for (uint32_t i = 0; i < parent.size(); ++i) parent[i] = i;
    auto find = [&](uint32_t a) {
        while (parent[a] != a) a = parent[a] = parent[parent[a]];
        return a;
    };
    std::map<std::pair<uint32_t, uint32_t>, int> edges;
    for (size_t t = 0; t < m.triangle_count(); ++t)
        for (int e = 0; e < 3; ++e) {
            uint32_t a = w[m.indices[3 * t + e]], b = w[m.indices[3 * t + (e + 1) % 3]];
            parent[find(a)] = find(b);
            ++edges[{std::min(a, b), std::max(a, b)}];
        }
    Topology r;
    std::vector<uint32_t> loop_parent(weld.size());
    for (uint32_t i = 0; i < loop_parent.size(); ++i) loop_parent[i] = i;
    auto find_loop = [&](uint32_t a) {
        while (loop_parent[a] != a) a = loop_parent[a] = loop_parent[loop_parent[a]];
        return a;
    };
    std::set<uint32_t> on_boundary;
    for (auto& [e, n] : edges) {
        r.nonmanifold_edges += n > 2;
        if (n != 1) continue;
        on_boundary.insert(e.first), on_boundary.insert(e.second);
        loop_parent[find_loop(e.first)] = find_loop(e.second);
    }
    std::set<uint32_t> roots, loops;
    for (uint32_t i = 0; i < parent.size(); ++i) roots.insert(find(i));
    for (uint32_t v : on_boundary) loops.insert(find_loop(v));
    r.components = roots.size();
    r.boundary_loops = loops.size();
    for (uint32_t v : w) r.piece.push_back(find(v));
    return r;
}
}  // namespace

TEST(MeshGenerators, TeapotFromTheBezierPatches) {
    const TriangleMesh t = make_teapot(1.6f, 2142, 0.15f);
    // As close to the paper's 2142 triangles as grids without T-junctions allow.
    EXPECT_LE(std::abs(int(t.triangle_count()) - 2142), 12) << t.triangle_count();
    // Bottom, body and rim weld into one piece; lid, handle and spout are the other three. Open
    // boundaries: the rim's inner edge, the lid's edge, both ends of the handle and of the spout.
    const Topology top = topology(t);
    EXPECT_EQ(top.components, 4u);
    EXPECT_EQ(top.boundary_loops, 6u);
    EXPECT_EQ(top.nonmanifold_edges, 0u);
    Bounds b = compute_bounds(t.positions);
    EXPECT_NEAR(b.hi.y - b.lo.y, 1.6f, 1e-4f);
    // The spout's and handle's control points reach x = 3.525 and -3; the surface stays inside.
    EXPECT_GT(b.hi.x - b.lo.x, 1.6f / 3.15f * 6.0f);
    EXPECT_LT(b.hi.x - b.lo.x, 1.6f / 3.15f * 6.525f);
    // Winding agrees with the outward normals (all but a few triangles where a grid cell spans a tight
    // bend, the spout's curled tip), and they point out: up at the knob, down at the base, away from
    // the axis round the belly.
    size_t disagree = 0;
    for (size_t i = 0; i < t.triangle_count(); ++i) {
        const glm::vec3 a = t.positions[t.indices[3 * i]], c = t.positions[t.indices[3 * i + 1]],
                        d = t.positions[t.indices[3 * i + 2]];
        const glm::vec3 n =
            t.normals[t.indices[3 * i]] + t.normals[t.indices[3 * i + 1]] + t.normals[t.indices[3 * i + 2]];
        disagree += !(glm::dot(glm::normalize(glm::cross(c - a, d - a)), glm::normalize(n)) > 0.2f);
    }
    EXPECT_LE(disagree, t.triangle_count() / 200);
    for (size_t v = 0; v < t.vertex_count(); ++v) {
        const glm::vec3 p = t.positions[v], n = t.normals[v];
        EXPECT_NEAR(glm::length(n), 1.0f, 1e-4f);
        if (p.y > b.hi.y - 1e-5f) {
            EXPECT_GT(n.y, 0.99f);
        }
        if (p.y < b.lo.y + 1e-5f) {
            EXPECT_LT(n.y, -0.99f);
        }
        if (std::abs(p.y - (0.9f / 3.15f - 0.5f) * 1.6f) < 0.05f && std::hypot(p.x, p.z) > 0.95f &&
            std::abs(p.z) > 0.4f) {  // the belly, away from the spout and handle
            EXPECT_GT(glm::dot(n, glm::normalize(glm::vec3(p.x, 0, p.z))), 0.9f);
        }
    }
    // The spout and handle start on the body's offset at the clearance: their vertices come that close
    // to the body's, no closer (the raw patches pierce the body, down to distance 0).
    for (float clearance : {0.0f, 0.15f}) {
        const TriangleMesh m = make_teapot(1.6f, 8000, clearance);
        const Topology tm = topology(m);
        size_t lowest = 0;
        for (size_t v = 0; v < m.vertex_count(); ++v)
            if (m.positions[v].y < m.positions[lowest].y) lowest = v;
        float closest = 1e9f;
        for (size_t v = 0; v < m.vertex_count(); ++v) {
            if (tm.piece[v] == tm.piece[lowest] || m.positions[v].y > 0.3f) continue;  // not the lid
            for (size_t u = 0; u < m.vertex_count(); ++u)
                if (tm.piece[u] == tm.piece[lowest])
                    closest = std::min(closest, glm::length(m.positions[v] - m.positions[u]));
        }
        EXPECT_GT(closest, 0.7f * clearance) << clearance;
        EXPECT_LT(closest, 1.2f * clearance + 0.02f) << clearance;
    }
    EXPECT_THROW(generate_mesh(Params::parse("teapot:clearance=-1")), Error);
    try {  // a clearance past the spout's tip leaves no spout: an error, not an empty part
        make_teapot(1.6f, 2142, 5.0f);
        ADD_FAILURE() << "no error";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("clearance 5 leaves nothing"), std::string::npos) << e.what();
    }
}

TEST(MeshGenerators, NormalsAreUnitAndOutward) {
    for (const TriangleMesh& m : {make_uv_sphere(1.0f, 32, 16), make_icosphere(1.0f, 2)}) {
        ASSERT_EQ(m.normals.size(), m.positions.size());
        std::vector<bool> used(m.vertex_count(), false);
        for (uint32_t i : m.indices) used[i] = true;
        for (size_t v = 0; v < m.vertex_count(); ++v) {
            if (!used[v]) continue;
            EXPECT_NEAR(glm::length(m.normals[v]), 1.0f, 1e-5f);
            EXPECT_GT(glm::dot(m.normals[v], glm::normalize(m.positions[v])), 0.95f);
        }
    }
    TriangleMesh c = make_cylinder(1.0f, 2.0f, 16, 2);
    for (size_t v = 0; v < c.vertex_count(); ++v)
        EXPECT_GT(glm::dot(c.normals[v], glm::vec3(c.positions[v].x, 0, c.positions[v].z)), 0.9f);
}

TEST(MeshGenerators, UnknownNameOrKeyListsTheValidOnes) {
    try {
        generate_mesh(Params::parse("blob"));
        FAIL();
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("sphere, icosphere, plane, cylinder, torus"), std::string::npos);
    }
    EXPECT_THROW(generate_mesh(Params::parse("sphere:radius=-1")), Error);
    EXPECT_THROW(generate_mesh(Params::parse("torus:major=1:minor=2")), Error);
    EXPECT_THROW(generate_mesh(Params::parse("sphere:segmnts=3")), Error);
}

TEST(UvGeneration, SphericalUvNeverSmearsAcrossTheSeam) {
    TriangleMesh m = make_icosphere(1.0f, 3);
    generate_uv(m, UvMode::Spherical);
    ASSERT_EQ(m.uvs.size(), m.positions.size());
    for (size_t t = 0; t < m.triangle_count(); ++t) {
        float lo = 1e9f, hi = -1e9f;
        for (int c = 0; c < 3; ++c)
            lo = std::min(lo, m.uvs[m.indices[3 * t + c]].x),
            hi = std::max(hi, m.uvs[m.indices[3 * t + c]].x);
        EXPECT_LT(hi - lo, 0.3f) << "triangle " << t;
    }
}

TEST(UvGeneration, PlanarUvKeepsAspectAndCylindricalSpansHeight) {
    TriangleMesh m = make_plane(4.0f, 2);
    generate_uv(m, UvMode::Planar);
    float umax = 0, vmax = 0;
    for (auto& uv : m.uvs) umax = std::max(umax, uv.x), vmax = std::max(vmax, uv.y);
    EXPECT_NEAR(umax, 1.0f, 1e-6f);
    EXPECT_NEAR(vmax, 1.0f, 1e-6f);
    TriangleMesh c = make_cylinder(1.0f, 3.0f, 12, 3);
    generate_uv(c, UvMode::Cylindrical);
    for (size_t v = 0; v < c.vertex_count(); ++v)
        EXPECT_NEAR(c.uvs[v].y, (c.positions[v].y + 1.5f) / 3.0f, 1e-5f);
}

TEST(MeshLoading, RealFilesOfSeveralFormatsLoad) {
    const std::string base = test::models();
    for (const char* f : {"/OBJ/box.obj", "/OBJ/spider.obj", "/PLY/cube_binary.ply", "/STL/Spider_binary.stl",
                          "/glTF2/BoxTextured-glTF-Binary/BoxTextured.glb", "/Collada/duck.dae"}) {
        TriangleMesh m = load_mesh(base + f);
        EXPECT_GT(m.triangle_count(), 0u) << f;
        EXPECT_EQ(m.normals.size(), m.vertex_count()) << f;
        validate(m, f);
    }
}

TEST(MeshLoading, BrokenFilesGiveAnErrorNamingTheFile) {
    const std::string base = test::models();
    for (const char* f :
         {"/invalid/empty.obj", "/invalid/empty.ply", "/invalid/malformed.obj", "/OBJ/point_cloud.obj",
          "/glTF2/IndexOutOfRange/AllIndicesOutOfRange.gltf", "/glTF2/MissingBin/BoxTextured.gltf",
          "/glTF2/BoxWithInfinites-glTF-Binary/BoxWithInfinites.glb", "/no/such/file.obj"}) {
        try {
            TriangleMesh m = load_mesh(base + f);
            ADD_FAILURE() << f << " loaded with " << m.triangle_count() << " triangles";
        } catch (const Error& e) {
            EXPECT_EQ(e.input(), base + f);
            EXPECT_FALSE(e.problem().empty());
        }
    }
    // A file assimp reads whole but as incomplete (a Collada scene of lights): it says so, not
    // "unreadable".
    try {
        load_mesh(base + "/Collada/lights.dae");
        ADD_FAILURE() << "lights.dae loaded";
    } catch (const Error& e) {
        EXPECT_NE(e.problem().find("no scene of meshes"), std::string::npos) << e.problem();
    }
}

TEST(MeshLoading, SavedObjRoundTrips) {
    test::TempDir dir;
    TriangleMesh m = make_torus(1.0f, 0.4f, 12, 8);
    save_obj(m, dir / "t.obj");
    TriangleMesh r = load_mesh(dir / "t.obj");
    ASSERT_EQ(r.triangle_count(), m.triangle_count());
    EXPECT_NEAR(signed_volume(r), signed_volume(m), 1e-5);
    EXPECT_TRUE(r.has_uv());
}

TEST(MeshLoading, EveryPrefixOfABinaryPlyFailsCleanlyOrLoads) {
    test::TempDir dir;
    // A binary PLY with 8 vertices and 12 triangles (a cube), written here so the test knows its bytes.
    std::string header =
        "ply\nformat binary_little_endian 1.0\nelement vertex 8\nproperty float x\nproperty float y\n"
        "property float z\nelement face 12\nproperty list uchar int vertex_indices\nend_header\n";
    std::string body;
    for (int i = 0; i < 8; ++i) {
        float p[3] = {float(i & 1), float((i >> 1) & 1), float((i >> 2) & 1)};
        body.append(reinterpret_cast<char*>(p), 12);
    }
    int faces[12][3] = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                        {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
    for (auto& f : faces) {
        body.push_back(char(3));
        body.append(reinterpret_cast<char*>(f), 12);
    }
    const std::string full = header + body;
    {
        std::ofstream(dir / "full.ply", std::ios::binary) << full;
        EXPECT_EQ(load_mesh(dir / "full.ply").triangle_count(), 12u);
    }
    for (size_t n = 0; n < full.size(); n += 7) {
        const std::string path = dir / "prefix.ply";
        std::ofstream(path, std::ios::binary | std::ios::trunc) << full.substr(0, n);
        try {
            TriangleMesh m = load_mesh(path);
            validate(m, path);  // a prefix that loads must still be a valid mesh
        } catch (const Error& e) {
            EXPECT_EQ(e.input(), path);
        }
    }
}

namespace {
// Every edge two triangles share is run in opposite directions by them (positions welded).
bool consistently_wound(const TriangleMesh& m) {
    std::map<std::pair<std::array<float, 3>, std::array<float, 3>>, int> runs;
    auto key = [&](uint32_t i) {
        return std::array<float, 3>{m.positions[i].x, m.positions[i].y, m.positions[i].z};
    };
    for (size_t t = 0; t < m.triangle_count(); ++t)
        for (int e = 0; e < 3; ++e)
            ++runs[{key(m.indices[3 * t + size_t(e)]), key(m.indices[3 * t + size_t(e + 1) % 3])}];
    for (const auto& run : runs)
        if (run.second > 1) return false;
    return true;
}
void reverse_triangle(TriangleMesh& m, size_t t) {
    std::swap(m.indices[3 * t + 1], m.indices[3 * t + 2]);
}
}  // namespace

TEST(Orientation, ClosedPartsAreWoundOutwardByTheirVolume) {
    // A uv sphere (seam and pole vertices duplicated, welded by position) wound inward, a torus with a
    // random third of its triangles reversed, and the two as one mesh with only the sphere inward.
    TriangleMesh sphere = make_uv_sphere(1.0f, 24, 12);
    const double volume = signed_volume(sphere);
    ASSERT_GT(volume, 4.0);
    for (size_t t = 0; t < sphere.triangle_count(); ++t) reverse_triangle(sphere, t);
    Orientation r = orient_outward(sphere);
    EXPECT_EQ(r.reversed_triangles, sphere.triangle_count());
    EXPECT_EQ(r.parts, 1u);
    EXPECT_NEAR(signed_volume(sphere), volume, 1e-9);
    EXPECT_TRUE(consistently_wound(sphere));

    TriangleMesh torus = make_torus(1.0f, 0.35f, 32, 16);
    std::mt19937 rng(4);
    size_t reversed = 0;
    for (size_t t = 0; t < torus.triangle_count(); ++t)
        if (rng() % 3 == 0) reverse_triangle(torus, t), ++reversed;
    ASSERT_FALSE(consistently_wound(torus));
    r = orient_outward(torus);
    EXPECT_EQ(r.reversed_triangles, reversed);
    EXPECT_TRUE(consistently_wound(torus));
    EXPECT_GT(signed_volume(torus), 0.0);

    TriangleMesh both = make_uv_sphere(1.0f, 16, 8), outward = make_icosphere(0.5f, 2);
    for (size_t t = 0; t < both.triangle_count(); ++t) reverse_triangle(both, t);
    const uint32_t base = uint32_t(both.positions.size());
    for (auto& p : outward.positions) both.positions.push_back(p + glm::vec3(3.0f, 0.0f, 0.0f));
    for (uint32_t i : outward.indices) both.indices.push_back(base + i);
    both.uvs.clear(), both.normals.clear();
    r = orient_outward(both);
    EXPECT_EQ(r.parts, 2u);
    EXPECT_EQ(r.parts_changed, 1u);
    EXPECT_EQ(r.reversed_triangles, make_uv_sphere(1.0f, 16, 8).triangle_count());
}

TEST(Orientation, OpenPartsKeepTheWindingOfMostOfTheirArea) {
    TriangleMesh plane = make_plane(2.0f, 6);
    const TriangleMesh original = plane;
    for (size_t t = 0; t < plane.triangle_count(); t += 4) reverse_triangle(plane, t);  // a quarter
    const Orientation r = orient_outward(plane);
    EXPECT_EQ(r.reversed_triangles, (plane.triangle_count() + 3) / 4);
    EXPECT_EQ(plane.indices, original.indices);  // back to the file's majority: the original
    // Generated meshes are wound outward already: nothing changes.
    for (const char* spec : {"sphere", "torus", "vase", "crease", "teapot", "cylinder"}) {
        TriangleMesh m = make_mesh(spec);
        EXPECT_EQ(orient_outward(m).reversed_triangles, 0u) << spec;
    }
}

TEST(Orientation, AnInwardFileGrowsItsShellOutward) {
    // OFF/Wuson.off (assimp-testmodels) is wound inward: its default shell grew into the body and the fur
    // never showed (0 segments rendered). Built as a scene now, it is turned and its fur rendered.
    const std::string path = std::string(meso::test::models()) + "/OFF/Wuson.off";
    TriangleMesh m = make_mesh(path);
    EXPECT_GT(orient_outward(m).reversed_triangles, m.triangle_count() / 2);
    EXPECT_GT(signed_volume(m), 0.0);
    SceneDescription d;
    d.mesh = path;
    d.texture = "fur:res=16:depth=8";
    d.view.width = 64, d.view.height = 64;
    const Scene scene = build_scene(d);
    bool told = false;
    for (const SceneNote& n : scene.notes) told = told || n.text.find("faced inward") != std::string::npos;
    EXPECT_TRUE(told);
    VisibilitySorter sorter;
    Framebuffer fb;
    EXPECT_GT(render_frame(scene, sorter, *make_cpu_renderer(), fb).stats.segments, 2000u);
}

TEST(Uv, StretchOfTheUvSphereAndOfAMapInObjectUnits) {
    // The uv sphere's map squeezes u towards the poles: under the default scene's 12 x 6 tiling its
    // density spread (90th over 10th percentile, area-weighted) and mean anisotropy are what the issue
    // measured, 1.45 and 1.53.
    const UvStretch sphere = measure_uv(make_uv_sphere(1.0f, 96, 48), {12.0f, 6.0f});
    ASSERT_TRUE(sphere.measured);
    EXPECT_NEAR(sphere.density_spread, 1.45f, 0.08f);
    EXPECT_NEAR(sphere.anisotropy, 1.53f, 0.08f);
    // A plane whose uv is its own xz in object units has no stretch at all; scaled 3 x 1, anisotropy 3.
    TriangleMesh plane = make_plane(2.0f, 4);
    for (size_t v = 0; v < plane.vertex_count(); ++v)
        plane.uvs[v] = {plane.positions[v].x, plane.positions[v].z};
    UvStretch flat = measure_uv(plane);
    EXPECT_NEAR(flat.density_spread, 1.0f, 1e-5f);
    EXPECT_NEAR(flat.anisotropy, 1.0f, 1e-5f);
    EXPECT_NEAR(flat.texels_per_unit, 1.0f, 1e-5f);
    for (auto& uv : plane.uvs) uv.x *= 3.0f;
    flat = measure_uv(plane);
    EXPECT_NEAR(flat.anisotropy, 3.0f, 1e-4f);
    EXPECT_NEAR(flat.texels_per_unit, std::sqrt(3.0f), 1e-4f);
    // No uv: nothing measured.
    plane.uvs.clear();
    EXPECT_FALSE(measure_uv(plane).measured);
}

TEST(Uv, ChartsOfAnAtlasAreRescaledToOneDensity) {
    // Two plates side by side, one mapped at 10 texels per unit and the other at 1: the spread of their
    // densities is 10 before and 1 after; each chart keeps its shape (no anisotropy).
    TriangleMesh a = make_plane(1.0f, 2), b = make_plane(1.0f, 2);
    for (size_t v = 0; v < a.vertex_count(); ++v)
        a.uvs[v] = 10.0f * glm::vec2(a.positions[v].x, a.positions[v].z);
    for (size_t v = 0; v < b.vertex_count(); ++v) {
        b.positions[v].x += 3.0f;
        b.uvs[v] = glm::vec2(b.positions[v].x, b.positions[v].z);
    }
    const uint32_t base = uint32_t(a.vertex_count());
    a.positions.insert(a.positions.end(), b.positions.begin(), b.positions.end());
    a.uvs.insert(a.uvs.end(), b.uvs.begin(), b.uvs.end());
    for (uint32_t i : b.indices) a.indices.push_back(base + i);
    EXPECT_GT(measure_uv(a).density_spread, 9.0f);
    EXPECT_EQ(normalize_uv_density(a), 2u);
    const UvStretch after = measure_uv(a);
    EXPECT_NEAR(after.density_spread, 1.0f, 1e-4f);
    EXPECT_NEAR(after.anisotropy, 1.0f, 1e-4f);
    EXPECT_NEAR(after.texels_per_unit, 1.0f, 1e-4f);
}

TEST(Uv, AnAutoAtlasHasLowStretchOnACurvedMesh) {
    // The torus curves both ways; the atlas's charts keep the stretch under 1.25 and the density within
    // a few percent, in object units, and every triangle keeps its position.
    TriangleMesh torus = make_torus(1.0f, 0.35f, 48, 24);
    const size_t triangles = torus.triangle_count();
    const size_t charts = generate_uv_atlas(torus);
    EXPECT_GT(charts, 4u);
    EXPECT_LT(charts, triangles / 10);
    EXPECT_EQ(torus.triangle_count(), triangles);
    const UvStretch s = measure_uv(torus);
    EXPECT_LT(s.anisotropy, 1.25f);
    EXPECT_LT(s.density_spread, 1.15f);
    EXPECT_NEAR(s.texels_per_unit, 1.0f, 0.1f);
}

TEST(MeshLoading, FilesTheImporterCrashedOnLoadOrFailCleanly) {
    // OpenGEX/camera.ogex and collada.ogex made assimp's PretransformVertices assert (exit 134) and the
    // RAW files crash it (exit 139): the node tree is now walked here, and the import runs in a child
    // process, so whatever the importer does, the caller gets a mesh or an Error.
    const std::string base = test::models();
    for (const char* f :
         {"/OpenGEX/camera.ogex", "/OpenGEX/collada.ogex", "/RAW/WithColor.raw", "/RAW/WithTexture.raw"}) {
        try {
            const TriangleMesh m = load_mesh(base + f);
            EXPECT_GT(m.triangle_count(), 0u) << f;
            validate(m, f);
        } catch (const Error& e) {
            EXPECT_EQ(e.input(), base + f);
        }
    }
}

TEST(MeshLoading, DeclaredCountsBeyondTheFileSizeAreRefusedBeforeLoading) {
    // 309 bytes claiming 353,535,235,358 vertices: refused at once, naming the counts.
    const std::string f = std::string(test::models()) + "/invalid/OutOfMemory.off";
    try {
        load_mesh(f);
        ADD_FAILURE() << "loaded";
    } catch (const Error& e) {
        EXPECT_EQ(e.input(), f);
        EXPECT_NE(e.problem().find("353535235358 vertices"), std::string::npos) << e.problem();
    }
}

#if !defined(__SANITIZE_ADDRESS__)  // ASan reserves more address space than any budget: no cap there
TEST(MeshLoading, AnImportBeyondTheMemoryBudgetIsAnError) {
    // The child's address space capped at 1 MiB: the import cannot allocate and the caller gets an
    // Error naming the file (the budget, or the importer's failure), and keeps running.
    LoadOptions tight;
    tight.max_memory = size_t(1) << 20;
    const std::string f = std::string(test::models()) + "/Collada/duck.dae";
    EXPECT_THROW(load_mesh(f, tight), Error);
    EXPECT_GT(load_mesh(f).triangle_count(), 0u);  // and with the default budget it loads
}
#endif

TEST(MeshLoading, TheIsolatedImportReturnsWhatAnImportInProcessDoes) {
    // The mesh that comes back through the pipe is the one the importer built, bit for bit.
    const std::string f = std::string(test::models()) + "/Collada/duck.dae";
    LoadOptions here;
    here.isolate = false;
    const TriangleMesh a = load_mesh(f), b = load_mesh(f, here);
    EXPECT_EQ(a.positions, b.positions);
    EXPECT_EQ(a.normals, b.normals);
    EXPECT_EQ(a.uvs, b.uvs);
    EXPECT_EQ(a.indices, b.indices);
}

TEST(Refine, SplitsLongEdgesWithoutCracksOrChangingTheSurface) {
    // An icosphere's edges split until none is longer than 0.2: the surface area is the same (the
    // splits lie in the triangles' planes), every edge is short enough, and the result is still closed
    // (every edge has two triangles: no T-junction), which its shell shows as no side faces.
    TriangleMesh m = make_icosphere(1.0f, 1);
    const double before = surface_area(m);
    const size_t triangles = m.triangle_count();
    EXPECT_GT(refine_long_edges(m, 0.2f, 1000000), 0u);
    EXPECT_GT(m.triangle_count(), 4 * triangles);
    EXPECT_NEAR(surface_area(m), before, 1e-4 * before);
    for (size_t t = 0; t < m.triangle_count(); ++t)
        for (int k = 0; k < 3; ++k)
            EXPECT_LE(
                glm::length(m.positions[m.indices[3 * t + k]] - m.positions[m.indices[3 * t + (k + 1) % 3]]),
                0.2f + 1e-6f);
    validate(m, "refined");
    compute_normals(m);
    ShellOptions o;
    o.thickness = 0.02f;
    const Shell s = build_shell(m, o);
    size_t sides = 0;
    for (const auto& f : s.boundary) sides += f.kind == FaceKind::Side;
    EXPECT_EQ(sides, 0u);
    // A budget of triangles stops it.
    TriangleMesh capped = make_icosphere(1.0f, 1);
    refine_long_edges(capped, 0.01f, 500);
    EXPECT_LE(capped.triangle_count(), 500u);
}

TEST(MeshLoading, AnImportPastItsProcessorTimeIsStoppedWithAnError) {
    // The child's processor time capped at one second: an import that runs longer (an importer looping
    // on a malformed file) is stopped, not waited for. Here: a million-triangle ASCII OBJ, which takes
    // assimp several seconds; on a machine that parses it within the second, it must come back whole.
    test::TempDir dir;
    {
        std::ofstream out(dir / "big.obj");
        const int n = 700;  // n x n grid: about a million triangles of text
        for (int j = 0; j < n; ++j)
            for (int i = 0; i < n; ++i) out << "v " << i << " " << j << " 0\n";
        for (int j = 0; j + 1 < n; ++j)
            for (int i = 0; i + 1 < n; ++i) {
                const int a = j * n + i + 1;
                out << "f " << a << " " << a + 1 << " " << a + n << "\nf " << a + 1 << " " << a + n + 1 << " "
                    << a + n << "\n";
            }
    }
    LoadOptions quick;
    quick.max_seconds = 1;
    try {
        const TriangleMesh m = load_mesh(dir / "big.obj", quick);
        // A machine fast enough to parse it in a second: then it must be whole.
        EXPECT_EQ(m.triangle_count(), size_t(2 * 699 * 699));
    } catch (const Error& e) {
        EXPECT_NE(e.problem().find("processor time"), std::string::npos) << e.problem();
    }
}
