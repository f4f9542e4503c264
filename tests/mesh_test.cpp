#include <gtest/gtest.h>
#include <glm/geometric.hpp>
#include <glm/gtc/constants.hpp>

#include <cmath>
#include <fstream>

#include "meso/error.h"
#include "meso/mesh.h"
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
