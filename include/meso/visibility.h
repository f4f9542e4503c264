// Visibility order of the shell's tets (DESIGN section 4): SXMPVO (exact at the pixel centres), the
// baselines MPVONC and centroid sort, and the independent per-ray order oracle.
#pragma once
#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "meso/camera.h"
#include "meso/shell.h"

namespace meso {

enum class SortMethod { Sxmpvo, Mpvonc, Centroid };
SortMethod parse_sort_method(const std::string& text);  // throws Error listing the valid names
const char* to_string(SortMethod method);

struct SortStats {
    size_t mpvo_edges = 0;             // shared-face relations with the eye off the face's plane
    size_t abuffer_fragments = 0;      // boundary-face fragments at the pixel centres
    size_t abuffer_edges = 0;          // distinct exit->entry relations found along pixel rays
    size_t cycles = 0;                 // edges ignored because they closed a cycle
    bool convex = false;               // SXMPVO on a convex shell: no A-buffer needed (none drawn)
    std::vector<uint32_t> cycle_tets;  // tets on the reported cycles (at most kMaxCycleTets)
    double ms_mpvo = 0, ms_abuffer = 0, ms_traverse = 0, ms_total = 0;
};
constexpr size_t kMaxCycleTets = 4096;

struct VisibilityOrder {
    std::vector<uint32_t> back_to_front;  // a permutation of all tets: draw in this order
    SortStats stats;
};

// Keeps its scratch between frames (no allocation once sizes settle).
class VisibilitySorter {
  public:
    VisibilitySorter();
    ~VisibilitySorter();
    // The camera gives the eye and, for SXMPVO, the exact resolution and sample points of the A-buffer.
    const VisibilityOrder& sort(const Shell& shell, const Camera& camera, SortMethod method);

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

// Whether the shell's boundary faces bound one convex body: a closed surface (each edge in two faces),
// connected, bending inward at every edge (to within the rounding of the coordinates). A closed,
// connected, locally convex surface bounds a convex body, so a ray meets the shell in one stretch.
bool shell_is_convex(const Shell& shell);

// Depth-first traversal of a "behind" graph in CSR form (an edge u -> v: v is behind u), emitting each
// node after everything behind it (back to front). `roots` are tried first, in order; every node not
// reached from them is swept afterwards, so the result is always a permutation. An edge to a node still
// on the stack closes a cycle: it is counted, its nodes recorded, and ignored.
struct TraversalResult {
    std::vector<uint32_t> order;
    size_t cycles = 0;
    std::vector<uint32_t> cycle_nodes;
};
TraversalResult traverse_back_to_front(size_t node_count, std::span<const uint32_t> offsets,
                                       std::span<const uint32_t> targets, std::span<const uint32_t> roots);

// The ray eye + t dir (t >= 0) through a tet given by its outward face planes, in double precision:
// the segment is [t_in, t_out], empty when t_out <= t_in. What the oracle intersects with.
void exact_tet_segment(const std::array<Plane, 4>& planes, const glm::dvec3& eye, const glm::dvec3& dir,
                       double& t_in, double& t_out);

// The oracle: at every pixel centre, the ray through every tet it meets, sorted by entry depth; the
// drawing position must strictly decrease from front to back.
struct OrderCheck {
    size_t covered_pixels = 0;    // pixels whose ray meets at least one tet
    size_t violating_pixels = 0;  // pixels with at least one pair of tets drawn in the wrong order
    size_t overlap_pixels = 0;    // pixels where two tets' segments overlap (a broken mesh, not a sort error)
    size_t segments = 0;
    struct Pixel {
        int x, y;
    };
    std::vector<Pixel> first_violations;  // up to 16, for reports
    struct Overlap {
        int x, y;
        uint32_t tets[2];  // two tets whose segments overlap there: the shell intersects itself
    };
    std::vector<Overlap> first_overlaps;  // up to 16
};
OrderCheck check_order(const Shell& shell, const Camera& camera, std::span<const uint32_t> back_to_front);

}  // namespace meso
