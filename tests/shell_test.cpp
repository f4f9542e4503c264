#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>

#include "meso/error.h"
#include "meso/mesh.h"
#include "meso/shell.h"
#include "test_util.h"

using namespace meso;

namespace {

Shell shell_of(const TriangleMesh& m, float h, glm::vec2 tiling = {1, 1}) {
    ShellOptions o;
    o.thickness = h;
    o.tiling = tiling;
    return build_shell(m, o);
}

// Every tet positive, every neighbour relation mutual (what a shell with open or non-manifold parts
// still owes the visibility stage).
void expect_sound(const Shell& s) {
    ShellCheck c = check_shell(s);
    EXPECT_EQ(c.asymmetric_neighbours, 0u);
    EXPECT_EQ(c.non_positive_volumes, 0u);
}

void expect_conforming(const Shell& s, size_t boundary_expected) {
    ShellCheck c = check_shell(s);
    EXPECT_EQ(c.asymmetric_neighbours, 0u);
    EXPECT_EQ(c.same_side_pairs, 0u);
    EXPECT_EQ(c.non_positive_volumes, 0u);
    EXPECT_EQ(c.boundary_faces, boundary_expected);
    EXPECT_EQ(2 * c.interior_faces + c.boundary_faces, 4 * s.tet_count());
    EXPECT_LT(c.max_map_error, 1e-4);
    EXPECT_EQ(s.stats.nonmanifold_faces, 0u);
}

}  // namespace

TEST(Shell, ClosedMeshesGiveExactlyTwoBoundaryFacesPerTriangle) {
    for (const TriangleMesh& m :
         {make_uv_sphere(1.0f, 32, 16), make_icosphere(1.0f, 2), make_torus(1.0f, 0.35f, 24, 12)}) {
        Shell s = shell_of(m, 0.05f, {8, 4});
        EXPECT_EQ(s.tet_count(), 3 * s.stats.triangles);
        expect_conforming(s, 2 * s.stats.triangles);
        size_t inner = 0, outer = 0;
        for (auto& b : s.boundary) inner += b.kind == FaceKind::Inner, outer += b.kind == FaceKind::Outer;
        EXPECT_EQ(inner, s.stats.triangles);
        EXPECT_EQ(outer, s.stats.triangles);
    }
}

TEST(Shell, CreaseAndSurfacesOfRevolutionGiveConformingShells) {
    // Open at both ends: 2 boundary faces per triangle plus 2 per border edge (2 * segments edges).
    Shell crease = shell_of(make_creased_cylinder(1.0f, 2.0f, 0.4f, 24, 8), 0.05f);
    expect_conforming(crease, 2 * crease.stats.triangles + 2 * 2 * 24);
    Shell vase = shell_of(make_vase(2.0f, 36, 20), 0.03f);
    expect_conforming(vase, 2 * vase.stats.triangles + 2 * 2 * 36);
}

TEST(Shell, OpenPlaneHasSideWallsOnItsBorder) {
    Shell s = shell_of(make_plane(2.0f, 4), 0.1f);
    // 32 triangles: 32 inner + 32 outer faces, and 16 border edges each closed by a quad of 2 triangles.
    expect_conforming(s, 32 + 32 + 2 * 16);
    size_t side = 0;
    for (auto& b : s.boundary) side += b.kind == FaceKind::Side;
    EXPECT_EQ(side, 32u);
}

TEST(Shell, MapSendsEveryTetVertexToItsUvw) {
    Shell s = shell_of(make_torus(1.0f, 0.3f, 16, 8), 0.1f, {3, 2});
    EXPECT_LT(check_shell(s).max_map_error, 1e-4);
    for (size_t t = 0; t < s.tet_count(); ++t)
        for (int c = 0; c < 4; ++c)
            EXPECT_EQ(s.uvw[t][c].z, s.tets[t][c] >= s.base_vertex_count ? 1.0f : 0.0f);
}

TEST(Shell, SeamDuplicatesInAFileGiveTheSameShellAsTheWeldedMesh) {
    test::TempDir dir;
    TriangleMesh sphere = make_uv_sphere(1.0f, 24, 12);  // seam and pole vertices duplicated
    save_obj(sphere, dir / "sphere.obj");
    TriangleMesh loaded = load_mesh(dir / "sphere.obj");
    Shell from_file = shell_of(loaded, 0.05f);
    // The welded mesh: one vertex per position, in order of first appearance, no uv.
    Shell ref = shell_of(sphere, 0.05f);
    TriangleMesh welded;
    welded.positions.resize(ref.base_vertex_count);
    for (size_t v = 0; v < sphere.vertex_count(); ++v) welded.positions[ref.weld[v]] = sphere.positions[v];
    for (uint32_t i : sphere.indices) welded.indices.push_back(ref.weld[i]);
    Shell from_welded = shell_of(welded, 0.05f);
    EXPECT_GT(loaded.vertex_count(), from_welded.base_vertex_count);
    ASSERT_EQ(from_file.tet_count(), from_welded.tet_count());
    expect_conforming(from_file, 2 * from_file.stats.triangles);
    // The same tets: welded vertices are numbered by position, so the file's own vertex order (and its
    // seam duplicates) change nothing. Positions agree to the OBJ parser's rounding.
    EXPECT_EQ(from_file.tets, from_welded.tets);
    for (size_t v = 0; v < from_file.vertices.size(); ++v)
        EXPECT_LT(glm::length(from_file.vertices[v] - from_welded.vertices[v]), 1e-6f);
}

TEST(Shell, CreaseNormalsAreSharedSoTheShellStaysClosed) {
    // A cube with split normals (24 vertices): welding must give one offset normal per corner.
    TriangleMesh cube = load_mesh(std::string(test::models()) + "/PLY/cube.ply");
    Shell s = shell_of(cube, 0.1f);
    EXPECT_EQ(s.base_vertex_count, 8u);
    expect_conforming(s, 2 * s.stats.triangles);
}

TEST(Shell, TooThickShellIsReportedAsFolded) {
    try {
        shell_of(make_torus(1.0f, 0.2f, 32, 12), 1.0f);
        FAIL() << "no error";
    } catch (const Error& e) {
        EXPECT_EQ(e.input(), "shell");
        EXPECT_NE(e.problem().find("folded"), std::string::npos);
    }
}

TEST(Shell, NonManifoldEdgesBecomeBoundaryFacesWithAWarning) {
    TriangleMesh fin;  // three triangles on one edge
    fin.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}};
    fin.indices = {0, 1, 2, 1, 0, 3, 0, 1, 4};
    Shell s = shell_of(fin, 0.01f);
    EXPECT_GT(s.stats.nonmanifold_faces, 0u);
    EXPECT_FALSE(s.warnings.empty());
    expect_sound(s);
}

TEST(Shell, DegenerateTrianglesAreDroppedAndCounted) {
    TriangleMesh m = make_plane(1.0f, 1);
    m.positions.push_back({5, 0, 0});
    m.positions.push_back({6, 0, 0});
    m.positions.push_back({7, 0, 0});  // collinear
    m.indices.insert(m.indices.end(), {4, 5, 6, 0, 0, 1});
    Shell s = shell_of(m, 0.1f);
    EXPECT_EQ(s.stats.degenerate_dropped, 2u);
    EXPECT_EQ(s.stats.triangles, 2u);
    EXPECT_FALSE(s.warnings.empty());
}

TEST(Shell, RejectsBadThicknessAndMeshesWithoutTriangles) {
    EXPECT_THROW(shell_of(make_plane(1.0f, 1), 0.0f), Error);
    EXPECT_THROW(shell_of(make_plane(1.0f, 1), -1.0f), Error);
    EXPECT_THROW(shell_of(make_plane(1.0f, 1), NAN), Error);
    TriangleMesh flat;
    flat.positions = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
    flat.indices = {0, 1, 2};
    EXPECT_THROW(shell_of(flat, 0.1f), Error);
}

TEST(Shell, GeometryUpdateKeepsTopologyAndMatchesARebuild) {
    TriangleMesh m = make_icosphere(1.0f, 2);
    ShellOptions o;
    o.thickness = 0.1f;
    Shell s = build_shell(m, o);
    auto tets = s.tets;
    TriangleMesh moved = m;
    for (auto& p : moved.positions) p = glm::vec3(2.0f * p.x, p.y, p.z + 0.5f);
    update_shell_geometry(s, moved.positions, o);
    Shell rebuilt = build_shell(moved, o);
    EXPECT_EQ(s.tets, tets);
    ASSERT_EQ(s.vertices.size(), rebuilt.vertices.size());
    for (size_t v = 0; v < s.vertices.size(); ++v)
        EXPECT_LT(glm::length(s.vertices[v] - rebuilt.vertices[v]), 1e-6f);
    expect_conforming(s, 2 * s.stats.triangles);
}

TEST(Shell, PrismsWhereTheMeshFoldsOntoItselfAreLeftOutWithAWarning) {
    // A plane with a fin: two triangles folded back onto each other along an edge of the plane, so no
    // offset direction at the edge's vertices lies above all their triangles.
    TriangleMesh m = make_plane(2.0f, 2);
    const uint32_t a = 0, b = 1;  // an edge on the border of the plane
    m.positions.push_back(0.5f * (m.positions[a] + m.positions[b]) + glm::vec3(0, 0, -0.5f));
    const uint32_t c = uint32_t(m.positions.size() - 1);
    m.indices.insert(m.indices.end(), {a, b, c, b, a, c});
    m.normals.clear();
    Shell s = shell_of(m, 0.05f);
    EXPECT_GT(s.stats.unshellable_dropped, 0u);
    EXPECT_LE(s.stats.unshellable_dropped, 4u);
    EXPECT_FALSE(s.warnings.empty());
    expect_sound(s);
}

TEST(Shell, FitThicknessThinsOnlyWhereTheShellWouldFold) {
    // A torus of minor radius 0.2 under a shell of 1.0: the inner equator (radius 0.8, concave along
    // the ring) folds; the outer side does not and keeps nearly the full thickness (the thinning tapers
    // at a slope of one half, so the outer side may lose a little), some of it all of it.
    TriangleMesh torus = make_torus(1.0f, 0.2f, 32, 12);
    ShellOptions o;
    o.thickness = 1.0f;
    EXPECT_THROW(build_shell(torus, o), Error);
    o.fit_thickness = true;
    Shell s = build_shell(torus, o);
    EXPECT_EQ(check_shell(s).non_positive_volumes, 0u);
    EXPECT_GT(s.stats.thinned_vertices, 0u);
    EXPECT_LT(s.stats.thinned_vertices, s.base_vertex_count);
    EXPECT_LT(s.stats.min_thickness_scale, 1.0f);
    size_t full = 0;
    for (uint32_t v = 0; v < s.base_vertex_count; ++v) {
        const glm::vec3 p = s.vertices[v];
        const float height = glm::length(s.vertices[v + s.base_vertex_count] - p);
        if (std::hypot(p.x, p.z) > 1.15f) {  // the outer side
            EXPECT_GT(height, 0.9f);
        }
        full += std::abs(height - 1.0f) < 1e-4f;
        EXPECT_LE(height, 1.0f + 1e-4f);
    }
    EXPECT_GT(full, 0u);
}

namespace {
// Appends `part` to `mesh` (as another part: no shared vertices).
void append(TriangleMesh& mesh, const TriangleMesh& part) {
    const uint32_t base = uint32_t(mesh.vertex_count());
    mesh.positions.insert(mesh.positions.end(), part.positions.begin(), part.positions.end());
    mesh.uvs.insert(mesh.uvs.end(), part.uvs.begin(), part.uvs.end());
    for (uint32_t i : part.indices) mesh.indices.push_back(base + i);
}

// Of the base vertices where `far` holds, how many there are and how many kept the full thickness h.
std::pair<size_t, size_t> full_where(const Shell& s, float h, const std::function<bool(glm::vec3)>& far) {
    const uint32_t N = s.base_vertex_count;
    size_t count = 0, full = 0;
    for (uint32_t v = 0; v < N; ++v)
        if (far(s.vertices[v])) ++count, full += glm::length(s.vertices[v + N] - s.vertices[v]) > 0.999f * h;
    return {count, full};
}

// Two parallel 2 x 2 plates 0.1 apart: the upper one facing down towards the lower (facing = true),
// or up, away from it.
TriangleMesh two_plates(bool facing) {
    TriangleMesh lower = make_plane(2.0f, 4), upper = make_plane(2.0f, 4);
    for (auto& p : upper.positions) p.y += 0.1f;
    if (facing)
        for (size_t t = 0; t < upper.triangle_count(); ++t)
            std::swap(upper.indices[3 * t + 1], upper.indices[3 * t + 2]);
    append(lower, upper);
    compute_normals(lower);
    return lower;
}
}  // namespace

TEST(Shell, FitThicknessKeepsSheetsThatFaceEachOtherApart) {
    ShellOptions o;
    o.thickness = 0.08f;  // two such shells need 0.16 and have 0.1
    o.fit_thickness = true;
    const Shell s = build_shell(two_plates(true), o);
    EXPECT_EQ(s.stats.intersecting_tet_pairs, 0u);
    EXPECT_EQ(s.stats.thinned_vertices, s.base_vertex_count);
    float lower_top = 0.0f, upper_bottom = 1.0f;
    for (uint32_t v = 0; v < s.base_vertex_count; ++v) {
        const float y = s.vertices[v + s.base_vertex_count].y;
        if (s.vertices[v].y < 0.05f)
            lower_top = std::max(lower_top, y);
        else
            upper_bottom = std::min(upper_bottom, y);
        EXPECT_GT(std::abs(y - s.vertices[v].y), 0.03f);  // thinned to share the gap, not collapsed
    }
    EXPECT_LT(lower_top, upper_bottom);
    expect_sound(s);

    // An update with the same mesh keeps the fit bit for bit; a moved mesh is fitted anew.
    const TriangleMesh plates = two_plates(true);
    Shell again = s;
    update_shell_geometry(again, plates.positions, o);
    EXPECT_EQ(again.vertices, s.vertices);
    std::vector<glm::vec3> closer = plates.positions;
    for (auto& p : closer)
        if (p.y > 0.05f) p.y -= 0.04f;  // 0.06 apart
    update_shell_geometry(again, closer, o);
    float closer_top = 0.0f;
    for (uint32_t v = 0; v < again.base_vertex_count; ++v)
        if (again.vertices[v].y < 0.03f)
            closer_top = std::max(closer_top, again.vertices[v + again.base_vertex_count].y);
    EXPECT_LT(closer_top, 0.031f);
    EXPECT_EQ(again.stats.intersecting_tet_pairs, 0u);

    // Without fitting, the two shells overlap (and nothing fails: the overlap is the caller's call).
    o.fit_thickness = false;
    const Shell raw = build_shell(two_plates(true), o);
    EXPECT_NEAR(raw.vertices[raw.base_vertex_count].y - raw.vertices[0].y, 0.08f, 1e-6f);

    // Stacked the same way up, the lower shell fits under the upper plate: nothing is thinned.
    o.fit_thickness = true;
    const Shell stacked = build_shell(two_plates(false), o);
    EXPECT_EQ(stacked.stats.thinned_vertices, 0u);
    EXPECT_EQ(stacked.stats.intersecting_tet_pairs, 0u);
}

TEST(Shell, FitThicknessDoesNotFlattenWhereTheMeshCrossesItself) {
    // Two plates crossing at right angles (as parts of real files cross): their shells meet along the
    // crossing whatever the thickness. They are thinned only in the corners, where each runs into the
    // other's, not flattened along the plates; the crossing itself is reported.
    TriangleMesh x = make_plane(2.0f, 8), upright = make_plane(2.0f, 8);
    for (auto& p : upright.positions) p = glm::vec3(p.x, p.z, 0.013f);  // the xy plane, facing +z or -z
    append(x, upright);
    compute_normals(x);
    ShellOptions o;
    o.thickness = 0.1f;
    o.fit_thickness = true;
    const Shell s = build_shell(x, o);
    const auto [far, far_full] =
        full_where(s, o.thickness, [](glm::vec3 p) { return std::hypot(p.y, p.z - 0.013f) > 0.3f; });
    EXPECT_GT(far, 100u);
    EXPECT_EQ(far_full, far);
    EXPECT_GT(s.stats.thinned_vertices, 0u);
    EXPECT_LT(s.stats.thinned_area_fraction, 0.35f);
    EXPECT_GT(s.stats.intersecting_tet_pairs, 0u);
    EXPECT_EQ(check_shell(s).non_positive_volumes, 0u);
}

TEST(Shell, FitThicknessLeavesASurfaceWholeWhereAPartIsBuriedInIt) {
    // A small sphere pushed halfway into a big one (a leg in a body): thinning stays near the junction
    // (the big sphere keeps its full thickness three thicknesses away from it), and the thinned share
    // of the area and the fraction kept there are reported. Which of two stacked sheets thins is the
    // next test's.
    TriangleMesh body = make_icosphere(1.0f, 3), leg = make_icosphere(0.3f, 2);
    for (auto& p : leg.positions) p += glm::vec3(0.0f, 1.0f, 0.0f);
    leg.uvs.clear(), body.uvs.clear();
    append(body, leg);
    compute_normals(body);
    ShellOptions o;
    o.thickness = 0.08f;
    o.fit_thickness = true;
    const Shell s = build_shell(body, o);
    EXPECT_EQ(check_shell(s).non_positive_volumes, 0u);
    const auto [far, far_full] = full_where(s, o.thickness, [&](glm::vec3 p) {
        const bool on_body = std::abs(glm::length(p) - 1.0f) < 1e-3f;
        return on_body && glm::length(p - glm::vec3(0, 1, 0)) > 0.3f + 3.0f * o.thickness;
    });
    EXPECT_GT(far, 100u);
    EXPECT_EQ(far_full, far);
    EXPECT_GT(s.stats.thinned_area_fraction, 0.0f);
    EXPECT_LT(s.stats.thinned_area_fraction, 0.2f);
    EXPECT_GT(s.stats.thinned_mean_scale, 0.0f);
    EXPECT_LT(s.stats.thinned_mean_scale, 1.0f);
}

TEST(Shell, FitThicknessThinsOnlyTheSheetUnderAnother) {
    // Two plates 0.1 apart, both facing up (a lid over a rim), under a shell of 0.15: the lower one's
    // shell would push through the upper plate, so it alone is thinned, below the gap; the upper one,
    // whose shell grows away into free space, keeps its full thickness everywhere.
    ShellOptions o;
    o.thickness = 0.15f;
    o.fit_thickness = true;
    const Shell s = build_shell(two_plates(false), o);
    const auto [upper, upper_full] = full_where(s, o.thickness, [](glm::vec3 p) { return p.y > 0.05f; });
    EXPECT_GT(upper, 0u);
    EXPECT_EQ(upper_full, upper);
    const uint32_t N = s.base_vertex_count;
    for (uint32_t v = 0; v < N; ++v) {
        if (s.vertices[v].y < 0.05f) {
            EXPECT_LT(s.vertices[v + N].y, 0.1f) << v;
        }
    }
    EXPECT_EQ(s.stats.intersecting_tet_pairs, 0u);
}
