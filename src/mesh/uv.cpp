// Texture mapping on any mesh (DESIGN section 3, and design-notes "A tile the same size everywhere"):
// how far a uv map is from one texel density, a uv atlas rescaled to object units chart by chart, and
// a generated atlas of near-planar charts for meshes whose own uv is missing or unusable.
#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "core/position_key.h"
#include "meso/error.h"
#include "meso/mesh.h"

namespace meso {

namespace {

// Welded index of every vertex: by position alone, or by position and uv (a uv seam splits).
std::vector<uint32_t> weld(const TriangleMesh& m, bool with_uv) {
    std::vector<uint32_t> out = weld_by_position(m.positions);
    if (!with_uv) return out;
    std::unordered_map<PositionKey, uint32_t, PositionHash> by_uv;  // (welded position, uv bits) -> index
    for (size_t v = 0; v < m.vertex_count(); ++v) {
        const PositionKey key{out[v], PositionKey::bits(m.uvs[v].x), PositionKey::bits(m.uvs[v].y)};
        out[v] = by_uv.emplace(key, uint32_t(by_uv.size())).first->second;
    }
    return out;
}

// Triangles joined across edges whose welded endpoints match (each edge: its two triangles, or more).
struct EdgeAdjacency {
    std::vector<uint32_t> offsets, neighbours;  // triangle t's neighbours: [offsets[t], offsets[t + 1])
};
EdgeAdjacency edge_adjacency(const std::vector<uint32_t>& welded, const std::vector<uint32_t>& indices) {
    const size_t T = indices.size() / 3;
    std::vector<std::pair<uint64_t, uint32_t>> edges;
    edges.reserve(3 * T);
    for (uint32_t t = 0; t < T; ++t)
        for (int k = 0; k < 3; ++k) {
            const uint64_t a = welded[indices[3 * t + k]], b = welded[indices[3 * t + (k + 1) % 3]];
            if (a != b) edges.push_back({std::min(a, b) << 32 | std::max(a, b), t});
        }
    std::sort(edges.begin(), edges.end());
    EdgeAdjacency adj;
    adj.offsets.assign(T + 1, 0);
    std::vector<std::pair<uint32_t, uint32_t>> pairs;
    for (size_t i = 0; i < edges.size();) {
        size_t j = i;
        while (j < edges.size() && edges[j].first == edges[i].first) ++j;
        for (size_t a = i; a < j; ++a)
            for (size_t b = i; b < j; ++b)
                if (a != b) pairs.push_back({edges[a].second, edges[b].second});
        i = j;
    }
    for (auto [t, u] : pairs) ++adj.offsets[t + 1];
    for (size_t t = 0; t < T; ++t) adj.offsets[t + 1] += adj.offsets[t];
    adj.neighbours.resize(pairs.size());
    std::vector<uint32_t> cursor(adj.offsets.begin(), adj.offsets.end() - 1);
    for (auto [t, u] : pairs) adj.neighbours[cursor[t]++] = u;
    return adj;
}

// Area-weighted quantile of values (weights need not sum to one).
double weighted_quantile(std::vector<std::pair<double, double>> value_weight, double q) {
    if (value_weight.empty()) return 0.0;
    std::sort(value_weight.begin(), value_weight.end());
    double total = 0.0;
    for (auto& [v, w] : value_weight) total += w;
    double run = 0.0;
    for (auto& [v, w] : value_weight) {
        run += w;
        if (run >= q * total) return v;
    }
    return value_weight.back().first;
}

}  // namespace

UvStretch measure_uv(const TriangleMesh& m, glm::vec2 tiling) {
    UvStretch s;
    if (!m.has_uv()) return s;
    std::vector<std::pair<double, double>> density;
    double weight = 0.0, aniso = 0.0, degenerate = 0.0;
    for (size_t t = 0; t < m.triangle_count(); ++t) {
        const uint32_t i0 = m.indices[3 * t], i1 = m.indices[3 * t + 1], i2 = m.indices[3 * t + 2];
        const glm::dvec3 e1 = glm::dvec3(m.positions[i1]) - glm::dvec3(m.positions[i0]);
        const glm::dvec3 e2 = glm::dvec3(m.positions[i2]) - glm::dvec3(m.positions[i0]);
        const glm::dvec3 n = glm::cross(e1, e2);
        const double area = 0.5 * glm::length(n);
        if (!(area > 0.0)) continue;
        weight += area;
        const glm::dvec2 d1 = glm::dvec2(tiling * (m.uvs[i1] - m.uvs[i0]));
        const glm::dvec2 d2 = glm::dvec2(tiling * (m.uvs[i2] - m.uvs[i0]));
        const double uv_det = d1.x * d2.y - d1.y * d2.x;
        // The 3D edges in the triangle's own plane, and the 2x2 map J from uv to them: J [d1 d2] = [q1 q2].
        const glm::dvec3 x = glm::normalize(e1), y = glm::normalize(glm::cross(n, e1));
        const glm::dvec2 q1(glm::dot(e1, x), 0.0), q2(glm::dot(e2, x), glm::dot(e2, y));
        if (!(std::abs(uv_det) > 1e-30 * (glm::dot(d1, d1) + glm::dot(d2, d2) + 1e-300))) {
            degenerate += area;
            density.push_back({0.0, area});
            aniso += area * UvStretch::kDegenerateAnisotropy;
            continue;
        }
        const double inv = 1.0 / uv_det;
        // J = Q D^-1 with D = [d1 d2], Q = [q1 q2] (columns).
        const double a = (q1.x * d2.y - q2.x * d1.y) * inv, b = (-q1.x * d2.x + q2.x * d1.x) * inv;
        const double c = (q1.y * d2.y - q2.y * d1.y) * inv, d = (-q1.y * d2.x + q2.y * d1.x) * inv;
        const double e = 0.5 * (a * a + b * b + c * c + d * d), det = std::abs(a * d - b * c);
        const double root = std::sqrt(std::max(0.0, e * e - det * det));
        const double s1 = std::sqrt(e + root), s2 = std::sqrt(std::max(e - root, 0.0));
        aniso += area * std::min(s1 / std::max(s2, 1e-300), UvStretch::kDegenerateAnisotropy);
        density.push_back({1.0 / std::sqrt(s1 * s2), area});  // sqrt(uv area / surface area)
    }
    if (!(weight > 0.0)) return s;
    s.measured = true;
    const double p10 = weighted_quantile(density, 0.1), p90 = weighted_quantile(density, 0.9);
    s.density_spread = p10 > 0.0 ? float(p90 / p10) : std::numeric_limits<float>::infinity();
    s.anisotropy = float(aniso / weight);
    s.degenerate_fraction = float(degenerate / weight);
    s.texels_per_unit = float(weighted_quantile(density, 0.5));
    return s;
}

size_t normalize_uv_density(TriangleMesh& m) {
    if (!m.has_uv()) return 0;
    const std::vector<uint32_t> welded = weld(m, true);
    const EdgeAdjacency adj = edge_adjacency(welded, m.indices);
    const size_t T = m.triangle_count();
    std::vector<uint32_t> chart(T, UINT32_MAX), stack;
    std::vector<double> surface, uv_area;
    for (uint32_t seed = 0; seed < T; ++seed) {
        if (chart[seed] != UINT32_MAX) continue;
        const uint32_t id = uint32_t(surface.size());
        surface.push_back(0.0), uv_area.push_back(0.0);
        chart[seed] = id, stack.push_back(seed);
        while (!stack.empty()) {
            const uint32_t t = stack.back();
            stack.pop_back();
            const uint32_t* c = &m.indices[3 * t];
            surface[id] +=
                0.5 * glm::length(glm::cross(glm::dvec3(m.positions[c[1]]) - glm::dvec3(m.positions[c[0]]),
                                             glm::dvec3(m.positions[c[2]]) - glm::dvec3(m.positions[c[0]])));
            const glm::dvec2 d1 = glm::dvec2(m.uvs[c[1]]) - glm::dvec2(m.uvs[c[0]]);
            const glm::dvec2 d2 = glm::dvec2(m.uvs[c[2]]) - glm::dvec2(m.uvs[c[0]]);
            uv_area[id] += 0.5 * std::abs(d1.x * d2.y - d1.y * d2.x);
            for (uint32_t k = adj.offsets[t]; k < adj.offsets[t + 1]; ++k)
                if (chart[adj.neighbours[k]] == UINT32_MAX)
                    chart[adj.neighbours[k]] = id, stack.push_back(adj.neighbours[k]);
        }
    }
    // A vertex shared by two charts (welded by position and uv, but joined only at a corner) takes the
    // first chart's scale: split it so that each chart scales its own copy.
    std::vector<uint32_t> owner(m.vertex_count(), UINT32_MAX);
    for (uint32_t t = 0; t < T; ++t)
        for (int k = 0; k < 3; ++k) {
            uint32_t& v = m.indices[3 * t + k];
            if (owner[v] == UINT32_MAX) {
                owner[v] = chart[t];
            } else if (owner[v] != chart[t]) {
                m.positions.push_back(m.positions[v]);
                m.uvs.push_back(m.uvs[v]);
                if (!m.normals.empty()) m.normals.push_back(m.normals[v]);
                owner.push_back(chart[t]);
                v = uint32_t(m.positions.size() - 1);
            }
        }
    for (size_t v = 0; v < m.vertex_count(); ++v) {
        if (owner[v] == UINT32_MAX) continue;
        const double a = uv_area[owner[v]], s = surface[owner[v]];
        const double scale = a > 0.0 && s > 0.0 ? std::sqrt(s / a) : 1.0;
        m.uvs[v] = glm::vec2(glm::dvec2(m.uvs[v]) * scale);
    }
    return surface.size();
}

size_t generate_uv_atlas(TriangleMesh& m, glm::vec3 up) {
    const size_t T = m.triangle_count();
    const std::vector<uint32_t> welded = weld(m, false);
    const EdgeAdjacency adj = edge_adjacency(welded, m.indices);
    std::vector<glm::dvec3> normal(T);
    std::vector<double> area(T);
    for (size_t t = 0; t < T; ++t) {
        const uint32_t* c = &m.indices[3 * t];
        const glm::dvec3 n = glm::cross(glm::dvec3(m.positions[c[1]]) - glm::dvec3(m.positions[c[0]]),
                                        glm::dvec3(m.positions[c[2]]) - glm::dvec3(m.positions[c[0]]));
        area[t] = 0.5 * glm::length(n);
        normal[t] = area[t] > 0.0 ? n / (2.0 * area[t]) : glm::dvec3(0.0);
    }
    // Charts grown from seeds (largest triangles first) over edge neighbours whose normal is within
    // kConeCos of the seed's: projected onto the seed's plane, a triangle at angle a keeps a stretch
    // of 1 / cos a <= 1.25 and a density of sqrt(cos a) >= 0.89. Degenerate triangles join any chart.
    constexpr double kConeCos = 0.8;
    std::vector<uint32_t> by_area(T);
    for (uint32_t t = 0; t < T; ++t) by_area[t] = t;
    std::stable_sort(by_area.begin(), by_area.end(),
                     [&](uint32_t a, uint32_t b) { return area[a] > area[b]; });
    std::vector<uint32_t> chart(T, UINT32_MAX), stack;
    std::vector<glm::dvec3> axis, origin;
    for (uint32_t seed : by_area) {
        if (chart[seed] != UINT32_MAX) continue;
        const uint32_t id = uint32_t(axis.size());
        const glm::dvec3 a = area[seed] > 0.0 ? normal[seed] : glm::dvec3(0.0, 0.0, 1.0);
        axis.push_back(a);
        origin.push_back(
            glm::dvec3(m.positions[m.indices[3 * seed]]));  // uv stay small, whatever the position
        chart[seed] = id, stack.push_back(seed);
        while (!stack.empty()) {
            const uint32_t t = stack.back();
            stack.pop_back();
            for (uint32_t k = adj.offsets[t]; k < adj.offsets[t + 1]; ++k) {
                const uint32_t u = adj.neighbours[k];
                if (chart[u] != UINT32_MAX || (area[u] > 0.0 && glm::dot(normal[u], a) < kConeCos)) continue;
                chart[u] = id, stack.push_back(u);
            }
        }
    }
    // Each chart's plane spanned by u and v, v along the up axis as seen in the plane (so a directional
    // texture, fur that leans, leans the same way on every chart), u x v along the chart's normal.
    const glm::dvec3 g = glm::length(up) > 0.0f ? glm::normalize(glm::dvec3(up)) : glm::dvec3(0, 1, 0);
    std::vector<glm::dvec3> cu(axis.size()), cv(axis.size());
    for (size_t c = 0; c < axis.size(); ++c) {
        glm::dvec3 ref = std::abs(glm::dot(g, axis[c])) < 0.95 ? g : glm::dvec3(g.y, g.z, g.x);
        ref -= glm::dot(ref, axis[c]) * axis[c];
        cv[c] = glm::normalize(ref);
        cu[c] = glm::cross(cv[c], axis[c]);
    }
    // One vertex per (vertex, chart): charts meet along seams with a vertex on each side.
    TriangleMesh out;
    std::unordered_map<uint64_t, uint32_t> copy;
    copy.reserve(m.vertex_count() * 2);
    out.indices.resize(m.indices.size());
    for (uint32_t t = 0; t < T; ++t)
        for (int k = 0; k < 3; ++k) {
            const uint32_t v = m.indices[3 * t + k], c = chart[t];
            auto [it, fresh] = copy.emplace(uint64_t(v) << 32 | c, uint32_t(out.positions.size()));
            if (fresh) {
                const glm::dvec3 p = glm::dvec3(m.positions[v]) - origin[c];
                out.positions.push_back(m.positions[v]);
                out.uvs.emplace_back(float(glm::dot(p, cu[c])), float(glm::dot(p, cv[c])));
                if (!m.normals.empty()) out.normals.push_back(m.normals[v]);
            }
            out.indices[3 * t + k] = it->second;
        }
    m = std::move(out);
    return axis.size();
}

}  // namespace meso
