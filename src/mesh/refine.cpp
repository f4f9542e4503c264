// Splitting long edges, so that a shell whose thickness varies per vertex can vary over distances of
// the order of the thickness: a fitted shell thins around a conflict, not over a whole large triangle.
#include <glm/geometric.hpp>

#include <algorithm>
#include <unordered_map>

#include "core/position_key.h"
#include "meso/mesh.h"

namespace meso {

size_t refine_long_edges(TriangleMesh& m, float max_edge, size_t max_triangles,
                         std::vector<std::array<uint32_t, 2>>* parents) {
    if (!(max_edge > 0.0f)) return 0;
    const float limit2 = max_edge * max_edge;
    size_t added = 0;
    for (int pass = 0; pass < 12; ++pass) {
        // Welded ids, so that both sides of a uv or normal seam split an edge at the same point.
        const std::vector<uint32_t> weld = weld_by_position(m.positions);
        const size_t T = m.triangle_count();
        auto long_edge = [&](uint32_t a, uint32_t b) {
            const glm::vec3 d = m.positions[b] - m.positions[a];
            return glm::dot(d, d) > limit2;
        };
        size_t marked = 0;
        for (size_t t = 0; t < T; ++t)
            for (int k = 0; k < 3; ++k)
                marked += long_edge(m.indices[3 * t + k], m.indices[3 * t + (k + 1) % 3]);
        if (marked == 0 || T + marked > max_triangles) break;
        // One midpoint vertex per (mesh vertex pair): uv and normal interpolate along the edge; its
        // position is the same from either side.
        std::unordered_map<uint64_t, uint32_t> midpoint;
        auto mid = [&](uint32_t a, uint32_t b) {
            const uint64_t key = uint64_t(std::min(a, b)) << 32 | std::max(a, b);
            auto [it, fresh] = midpoint.emplace(key, uint32_t(m.positions.size()));
            if (fresh) {
                // The same float position from either side of a seam: ordered by welded id.
                const bool swap = weld[a] > weld[b] || (weld[a] == weld[b] && a > b);
                const uint32_t p = swap ? b : a, q = swap ? a : b;
                m.positions.push_back(0.5f * (m.positions[p] + m.positions[q]));
                if (parents) parents->push_back({p, q});
                if (m.has_uv()) m.uvs.push_back(0.5f * (m.uvs[a] + m.uvs[b]));
                if (!m.normals.empty()) {
                    const glm::vec3 n = m.normals[a] + m.normals[b];
                    const float len = glm::length(n);
                    m.normals.push_back(len > 0.0f ? n / len : m.normals[a]);
                }
                ++added;
            }
            return it->second;
        };
        std::vector<uint32_t> out;
        out.reserve(3 * (T + marked));
        auto tri = [&](uint32_t a, uint32_t b, uint32_t c) { out.insert(out.end(), {a, b, c}); };
        for (size_t t = 0; t < T; ++t) {
            const uint32_t v[3] = {m.indices[3 * t], m.indices[3 * t + 1], m.indices[3 * t + 2]};
            bool split[3];
            int count = 0;
            for (int k = 0; k < 3; ++k) count += split[k] = long_edge(v[k], v[(k + 1) % 3]);
            if (count == 0) {
                tri(v[0], v[1], v[2]);
                continue;
            }
            if (count == 3) {  // into four
                const uint32_t a = mid(v[0], v[1]), b = mid(v[1], v[2]), c = mid(v[2], v[0]);
                tri(v[0], a, c), tri(a, v[1], b), tri(c, b, v[2]), tri(a, b, c);
                continue;
            }
            // Rotate so that edge (r0, r1) is split, and with two, (r1, r2) as well.
            int s = 0;
            if (count == 1)
                while (!split[s]) ++s;
            else
                while (!(split[s] && split[(s + 1) % 3])) ++s;
            const uint32_t r0 = v[s], r1 = v[(s + 1) % 3], r2 = v[(s + 2) % 3];
            const uint32_t m01 = mid(r0, r1);
            if (count == 1) {
                tri(r0, m01, r2), tri(m01, r1, r2);
            } else {
                const uint32_t m12 = mid(r1, r2);
                tri(m01, r1, m12), tri(r0, m01, m12), tri(r0, m12, r2);
            }
        }
        m.indices = std::move(out);
    }
    return added;
}

}  // namespace meso
