// Consistent, outward winding (issue 10): the shell grows along the vertex normals, so a file whose
// triangles face inward (OFF/Wuson.off of assimp-testmodels) grew its shell inward and showed the bare
// base.
#include <glm/geometric.hpp>

#include <algorithm>
#include <unordered_map>
#include <utility>

#include "core/position_key.h"
#include "meso/mesh.h"

namespace meso {

Orientation orient_outward(TriangleMesh& mesh) {
    Orientation r;
    const size_t T = mesh.triangle_count();
    const std::vector<uint32_t> weld = weld_by_position(mesh.positions);
    auto corner = [&](size_t t, int c) { return weld[mesh.indices[3 * t + size_t(c)]]; };
    // Each undirected welded edge and the triangles that use it, with the direction they run it in.
    struct Use {
        uint32_t tri;
        bool forward;  // runs the edge from its smaller welded vertex to its larger
    };
    std::unordered_map<uint64_t, std::vector<Use>> edges;
    std::vector<uint8_t> usable(T, 0);
    for (size_t t = 0; t < T; ++t) {
        const uint32_t w[3] = {corner(t, 0), corner(t, 1), corner(t, 2)};
        if (w[0] == w[1] || w[1] == w[2] || w[2] == w[0]) continue;  // degenerate: no winding
        usable[t] = 1;
        for (int e = 0; e < 3; ++e) {
            const uint32_t a = w[e], b = w[(e + 1) % 3];
            edges[uint64_t(std::min(a, b)) << 32 | std::max(a, b)].push_back({uint32_t(t), a < b});
        }
    }
    // Grow each connected part (across edges shared by exactly two triangles) from a seed, flipping a
    // neighbour that runs the shared edge the same way; then turn the whole part over if it is closed
    // and encloses a negative volume, or open and mostly (by area) against the file's winding.
    std::vector<int8_t> flip(T, -1);  // -1: not reached; 0 keep; 1 reverse
    std::vector<uint32_t> part, stack;
    auto edge_uses = [&](size_t t, int e) -> const std::vector<Use>& {
        const uint32_t a = corner(t, e), b = corner(t, (e + 1) % 3);
        return edges.at(uint64_t(std::min(a, b)) << 32 | std::max(a, b));
    };
    for (size_t seed = 0; seed < T; ++seed) {
        if (!usable[seed] || flip[seed] >= 0) continue;
        part.clear();
        stack.assign(1, uint32_t(seed));
        flip[seed] = 0;
        bool closed = true;
        while (!stack.empty()) {
            const uint32_t t = stack.back();
            stack.pop_back();
            part.push_back(t);
            for (int e = 0; e < 3; ++e) {
                const std::vector<Use>& uses = edge_uses(t, e);
                if (uses.size() != 2) {
                    closed = false;  // an open border, or a non-manifold edge: not crossed
                    continue;
                }
                const Use& mine = uses[0].tri == t ? uses[0] : uses[1];
                const Use& other = uses[0].tri == t ? uses[1] : uses[0];
                if (flip[other.tri] >= 0) continue;
                // Consistent neighbours run a shared edge in opposite directions.
                flip[other.tri] = int8_t(flip[t] ^ (mine.forward == other.forward ? 1 : 0));
                stack.push_back(other.tri);
            }
        }
        double volume = 0.0, area_kept = 0.0, area_reversed = 0.0;
        for (uint32_t t : part) {
            const glm::dvec3 p0(mesh.positions[mesh.indices[3 * t]]),
                p1(mesh.positions[mesh.indices[3 * t + 1]]), p2(mesh.positions[mesh.indices[3 * t + 2]]);
            const double v = glm::dot(p0, glm::cross(p1, p2));
            volume += flip[t] ? -v : v;
            (flip[t] ? area_reversed : area_kept) += glm::length(glm::cross(p1 - p0, p2 - p0));
        }
        const bool turn = closed ? volume < 0.0 : area_reversed > area_kept;
        size_t reversed = 0;
        for (uint32_t t : part) {
            if (turn) flip[t] ^= 1;
            reversed += size_t(flip[t]);
        }
        ++r.parts;
        if (reversed) {
            ++r.parts_changed;
            r.reversed_triangles += reversed;
        }
    }
    for (size_t t = 0; t < T; ++t)
        if (flip[t] == 1) std::swap(mesh.indices[3 * t + 1], mesh.indices[3 * t + 2]);
    if (r.reversed_triangles && !mesh.normals.empty()) compute_normals(mesh);
    return r;
}

}  // namespace meso
