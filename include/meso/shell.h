// The shell (DESIGN section 3): each base triangle extruded along the vertex normals into a prism, each
// prism split into 3 tetrahedra by the smallest-index rule, with adjacency, outward face planes and the
// affine object->texture map of every tet.
#pragma once
#include <array>
#include <cstdint>
#include <glm/mat3x3.hpp>
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>
#include <string>
#include <vector>

#include "meso/mesh.h"
#include "meso/progress.h"

namespace meso {

// n . x = d with n the unit outward normal.
struct Plane {
    glm::vec3 n{0.0f};
    float d = 0.0f;
};

// Texture coordinates of an object-space point: uvw = A x + b.
struct TexMap {
    glm::mat3 A{1.0f};
    glm::vec3 b{0.0f};
};

enum class FaceKind : uint8_t { Inner, Outer, Side };

struct BoundaryFace {
    uint32_t tet;
    uint8_t face;  // face f is opposite vertex f of the tet
    FaceKind kind;
};

struct ShellOptions {
    float thickness = 0.05f;              // shell height h along the vertex normals, object units
    std::vector<float> vertex_thickness;  // optional, per mesh vertex: overrides `thickness`
    glm::vec2 tiling{1.0f, 1.0f};         // (s, t): the texture repeats s times across u in [0,1]
    // Where the shell would fold (too thick for a tight concavity) or run into another sheet of the
    // mesh (a lid in its rim, a spout near the body), thin it there, tapering, until no tet is inverted
    // and no two tets without a common vertex intersect, instead of failing; the thickness stays as
    // asked everywhere else. A prism that folds even at the thinnest fit is left out (build_shell, with
    // a warning); an update (update_shell_geometry) that folds throws, as the topology is fixed.
    bool fit_thickness = false;
    Progress progress;  // optional: each round of the fit
};

struct ShellStats {
    size_t input_triangles = 0, triangles = 0, degenerate_dropped = 0, unshellable_dropped = 0;
    size_t tets = 0;
    size_t interior_faces = 0, boundary_faces = 0, nonmanifold_faces = 0;
    size_t thinned_vertices = 0;         // with fit_thickness: welded vertices whose thickness was reduced
    float min_thickness_scale = 1.0f;    // the smallest fraction of the asked thickness kept
    float thinned_area_fraction = 0.0f;  // of the base area, at the thinned vertices
    float thinned_mean_scale = 1.0f;     // the fraction of the thickness kept there, area-weighted
    size_t intersecting_tet_pairs = 0;   // with fit_thickness: pairs left intersecting (sheets that touch)
    size_t folded_dropped = 0;           // with fit_thickness: triangles left out, folded at the thinnest
};

struct Shell {
    // Topology: fixed while the mesh animates.
    uint32_t base_vertex_count = 0;                  // N welded base vertices; offset vertex of v is v + N
    std::vector<uint32_t> weld;                      // mesh vertex -> welded base vertex
    std::vector<std::array<uint32_t, 4>> tets;       // shell vertex indices, positively oriented
    std::vector<std::array<glm::vec3, 4>> uvw;       // texture coordinate of each tet corner
    std::vector<std::array<int32_t, 4>> neighbours;  // tet across face f, -1 on the boundary
    std::vector<uint32_t> prism;                     // base triangle (index into base_triangles) of each tet
    std::vector<std::array<uint32_t, 3>> base_triangles;  // welded indices, the mesh's winding
    std::vector<BoundaryFace> boundary;
    ShellStats stats;
    std::vector<std::string> warnings;  // for the caller to show; the library prints nothing

    // Geometry: recomputed by update_shell_geometry when the mesh or thickness changes.
    std::vector<glm::vec3> vertices;           // 2N: base, then offset
    std::vector<glm::vec3> normals;            // 2N: angle-weighted normal of the welded vertex
    std::vector<std::array<Plane, 4>> planes;  // outward face planes per tet
    std::vector<TexMap> maps;
    // With fit_thickness: the heights kept per welded vertex (fitted_heights / fitted_thickness is the
    // fraction of the asked thickness), and the base positions and asked thickness they were fitted to;
    // an update with the same two reuses the heights. Empty without fit_thickness.
    std::vector<float> fitted_heights, fitted_thickness;
    std::vector<glm::vec3> fitted_base;

    // Unique to each build of the topology (build_shell, make_tet_shell) and of the geometry (each
    // computation of the planes and maps: those and update_shell_geometry): what a renderer keys its
    // uploads of the shell on (the OpenGL renderer's buffers). A shell changed by hand keeps its old
    // revisions: set them to 0 (upload every frame) or call update_shell_geometry.
    uint64_t revision = 0, geometry_revision = 0;

    size_t tet_count() const { return tets.size(); }
    glm::vec3 vertex(uint32_t tet, int corner) const { return vertices[tets[tet][corner]]; }
};

// The texture coordinates (u, v) of each base triangle's corners, from the tets over it (their w = 0
// corners), by base triangle as `base_triangles`: what a base image is mapped by.
std::vector<std::array<glm::vec2, 3>> base_triangle_uvs(const Shell& shell);

// A revision no shell has had (what the builders and update_shell_geometry give).
uint64_t next_shell_revision();

// Builds the shell over `mesh`. Throws Error("shell", ...) when no usable triangle is left, the
// thickness is not positive and finite, or the shell folds (a tet of zero or negative volume).
Shell build_shell(const TriangleMesh& mesh, const ShellOptions& options);

// Recomputes vertices, normals, planes and maps for new base positions (one per mesh vertex, as in the
// mesh the shell was built from), keeping the topology. Throws Error on a fold.
void update_shell_geometry(Shell& shell, const std::vector<glm::vec3>& mesh_positions,
                           const ShellOptions& options);

// A shell from explicit tetrahedra (tests, and any caller with a tet mesh of its own): orients them,
// finds adjacency and boundary, computes planes and maps. Tets must have non-zero volume.
Shell make_tet_shell(const std::vector<glm::vec3>& vertices, const std::vector<std::array<uint32_t, 4>>& tets,
                     const std::vector<std::array<glm::vec3, 4>>& uvw);

// Independent structural checks (DESIGN section 10).
struct ShellCheck {
    size_t interior_faces = 0;  // unordered pairs of tets sharing a face
    size_t boundary_faces = 0;
    size_t asymmetric_neighbours = 0;  // a's neighbour is b but b's is not a
    size_t same_side_pairs = 0;        // shared face whose two planes do not point opposite ways
    size_t non_positive_volumes = 0;
    double max_map_error = 0.0;  // max |M x_i - uvw_i| over tet corners
};
ShellCheck check_shell(const Shell& shell);

double tet_volume(const glm::dvec3& a, const glm::dvec3& b, const glm::dvec3& c, const glm::dvec3& d);

}  // namespace meso
