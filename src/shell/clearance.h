// How thick the shell may grow at each vertex before it runs into another part of the mesh.
#pragma once
#include <array>
#include <cstdint>
#include <glm/vec3.hpp>
#include <memory>
#include <unordered_set>
#include <utility>
#include <vector>

namespace meso {

struct Shell;

// The edges at each vertex of a triangle mesh, as offsets into one array (an edge shared by two
// triangles is listed twice; that changes nothing for taper_thickness).
struct VertexEdges {
    std::vector<uint32_t> offsets;  // vertex v's neighbours are neighbours[offsets[v] .. offsets[v + 1])
    std::vector<uint32_t> neighbours;
};
VertexEdges vertex_edges(size_t vertex_count, const std::vector<std::array<uint32_t, 3>>& triangles);

// For each vertex v (positions and unit offset directions of the welded base mesh), the largest
// thickness, at most wanted[v], whose offset stays clear of the other sheets of the mesh: the offset
// ray from v meets a triangle not around v at distance t; if that triangle faces back (its own shell
// grows towards this one) the two shells share the gap, 0.45 t each, else this one may take 0.9 t.
// The limits are then made to vary slowly (by at most half the distance between neighbours), so the
// shell's outer surface tapers instead of stepping. Lids over rims, a spout near a body, a sheet
// folding back over itself: each is found here, without any tet being built. Never below
// floor * wanted[v].
//
// A ray that first meets the back of a triangle of another part starts behind that part's surface:
// the vertex is buried in it (a leg pushed into a body, an eye set in a head), its shell is hidden
// there, and thinning it would only flatten the visible surface around it through the taper. Such
// hits are ignored.
struct Parts {
    std::vector<uint32_t> of_triangle;  // part of each triangle: connected across shared edges
    uint32_t count = 0;
};
Parts find_parts(size_t vertex_count, const std::vector<std::array<uint32_t, 3>>& triangles);

std::vector<float> clearance_limits(const std::vector<glm::vec3>& positions,
                                    const std::vector<glm::vec3>& directions,
                                    const std::vector<std::array<uint32_t, 3>>& triangles, const Parts& parts,
                                    const VertexEdges& edges, const std::vector<float>& wanted, float floor);

// Whether two triangles intersect or come within eps of each other (separating axis test).
bool triangles_touch(const glm::dvec3 (&a)[3], const glm::dvec3 (&b)[3], double eps);

// Lowers thickness[v] to at most thickness[u] + 0.5 |u - v| along every edge (u, v).
void taper_thickness(const std::vector<glm::vec3>& positions, const VertexEdges& edges,
                     std::vector<float>& thickness);

// Pairs of tets (a < b) that share no base vertex and whose interiors intersect (separating axis test
// over face normals and edge pairs): where two sheets of a shell run into each other. With `changed`
// (per base vertex), only pairs with a tet on a changed vertex: the others are as they were.
// The tolerance of the tests below for this shell: 1e-7 of its largest tet.
double intersection_tolerance(const Shell& shell);

// Whether tets a and b, sharing no base vertex, intersect (within eps, object units).
bool tet_pair_intersects(const Shell& shell, uint32_t a, uint32_t b, double eps);

// Pairs in `skip` (key a << 32 | b, a < b) are not tested (known to intersect, not to be thinned).
// With `hierarchy`, the tets' bounding volume hierarchy is built on the first call and reused by the
// next ones: valid while every tet only shrinks towards its base (a fit that only thins).
struct TetHierarchy;
std::vector<std::pair<uint32_t, uint32_t>> intersecting_tets(
    const Shell& shell, const std::vector<char>* changed = nullptr,
    const std::unordered_set<uint64_t>* skip = nullptr,
    std::shared_ptr<const TetHierarchy>* hierarchy = nullptr);

}  // namespace meso
