// Shell clearance: offset rays against a bounding volume hierarchy of the base triangles.
#include "clearance.h"

#include <tbb/enumerable_thread_specific.h>

#include "core/parallel.h"
#include "meso/shell.h"

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <queue>
#include <utility>

namespace meso {

namespace {

using glm::dvec3;

struct Box {
    dvec3 lo{std::numeric_limits<double>::max()}, hi{-std::numeric_limits<double>::max()};
    void add(const dvec3& p) { lo = glm::min(lo, p), hi = glm::max(hi, p); }
    void add(const Box& b) { lo = glm::min(lo, b.lo), hi = glm::max(hi, b.hi); }
};

// Median-split hierarchy, four triangles or fewer per leaf.
struct Bvh {
    struct Node {
        Box box;
        uint32_t first, count;  // leaf: its triangles in `order`; inner: children at first, first + 1
    };
    std::vector<Node> nodes;
    std::vector<uint32_t> order;

    Bvh(const std::vector<Box>& boxes) {
        order.resize(boxes.size());
        for (uint32_t i = 0; i < order.size(); ++i) order[i] = i;
        nodes.reserve(2 * boxes.size() + 1);
        nodes.push_back({});
        build(0, 0, uint32_t(order.size()), boxes);
    }

    void build(uint32_t node, uint32_t first, uint32_t count, const std::vector<Box>& boxes) {
        Box box, centres;
        for (uint32_t i = first; i < first + count; ++i) {
            box.add(boxes[order[i]]);
            centres.add(0.5 * (boxes[order[i]].lo + boxes[order[i]].hi));
        }
        nodes[node].box = box;
        if (count <= 4) {
            nodes[node].first = first, nodes[node].count = count;
            return;
        }
        const dvec3 extent = centres.hi - centres.lo;
        const int axis = extent.x >= extent.y && extent.x >= extent.z ? 0 : extent.y >= extent.z ? 1 : 2;
        const uint32_t mid = first + count / 2;
        std::nth_element(order.begin() + first, order.begin() + mid, order.begin() + first + count,
                         [&](uint32_t a, uint32_t b) {
                             return boxes[a].lo[axis] + boxes[a].hi[axis] <
                                    boxes[b].lo[axis] + boxes[b].hi[axis];
                         });
        const uint32_t children = uint32_t(nodes.size());
        nodes.push_back({});
        nodes.push_back({});
        nodes[node].first = children, nodes[node].count = 0;
        build(children, first, mid - first, boxes);
        build(children + 1, mid, first + count - mid, boxes);
    }

    // Calls leaf(item) for the items of every leaf whose box passes enters(box). A median split keeps
    // the depth at log2(items / 4) + 1, so a fixed stack serves (no allocation per query).
    template <typename Enters, typename Leaf>
    void visit(Enters enters, Leaf leaf) const {
        uint32_t stack[96];
        int top = 0;
        stack[top++] = 0;
        while (top > 0) {
            const Node& node = nodes[stack[--top]];
            if (!enters(node.box)) continue;
            if (node.count == 0) {
                stack[top++] = node.first, stack[top++] = node.first + 1;
                continue;
            }
            for (uint32_t k = node.first; k < node.first + node.count; ++k) leaf(order[k]);
        }
    }
};

bool segment_hits_box(const Box& b, const dvec3& o, const dvec3& inv_dir, double t_max) {
    double t0 = 0.0, t1 = t_max;
    for (int a = 0; a < 3; ++a) {
        double n = (b.lo[a] - o[a]) * inv_dir[a], f = (b.hi[a] - o[a]) * inv_dir[a];
        if (n > f) std::swap(n, f);
        t0 = std::max(t0, n), t1 = std::min(t1, f);
        if (t0 > t1) return false;
    }
    return true;
}

// Möller-Trumbore; the distance along the ray, or infinity.
double ray_triangle(const dvec3& o, const dvec3& d, const dvec3& a, const dvec3& b, const dvec3& c) {
    const dvec3 e1 = b - a, e2 = c - a, p = glm::cross(d, e2);
    const double det = glm::dot(e1, p);
    if (std::abs(det) < 1e-300) return std::numeric_limits<double>::infinity();
    const double inv = 1.0 / det;
    const dvec3 s = o - a;
    const double u = glm::dot(s, p) * inv;
    if (u < 0.0 || u > 1.0) return std::numeric_limits<double>::infinity();
    const dvec3 q = glm::cross(s, e1);
    const double v = glm::dot(d, q) * inv;
    if (v < 0.0 || u + v > 1.0) return std::numeric_limits<double>::infinity();
    const double t = glm::dot(e2, q) * inv;
    return t > 0.0 ? t : std::numeric_limits<double>::infinity();
}

bool boxes_overlap(const Box& a, const Box& b) {
    return a.lo.x <= b.hi.x && b.lo.x <= a.hi.x && a.lo.y <= b.hi.y && b.lo.y <= a.hi.y && a.lo.z <= b.hi.z &&
           b.lo.z <= a.hi.z;
}

// Whether the projections of two point sets onto `axis` are apart by more than `margin` (object
// units; a negative margin: they may overlap by that much and still count as apart).
template <int A, int B>
bool separated_along(const dvec3& axis, const dvec3 (&a)[A], const dvec3 (&b)[B], double margin) {
    const double len = glm::length(axis);
    if (!(len > 1e-300)) return false;
    double a0 = std::numeric_limits<double>::max(), a1 = -a0, b0 = a0, b1 = -a0;
    for (int i = 0; i < A; ++i)
        a0 = std::min(a0, glm::dot(a[i], axis)), a1 = std::max(a1, glm::dot(a[i], axis));
    for (int i = 0; i < B; ++i)
        b0 = std::min(b0, glm::dot(b[i], axis)), b1 = std::max(b1, glm::dot(b[i], axis));
    return a1 < b0 - margin * len || b1 < a0 - margin * len;
}

// Separating axis test for two tetrahedra; touching (within `eps` along an axis) counts as apart.
bool tets_intersect(const dvec3 (&a)[4], const dvec3 (&b)[4], double eps) {
    auto separated = [&](const dvec3& axis) { return separated_along(axis, a, b, -eps); };
    static constexpr int kFace[4][3] = {{1, 2, 3}, {0, 2, 3}, {0, 1, 3}, {0, 1, 2}};
    static constexpr int kEdge[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
    for (const auto* t : {&a, &b})
        for (const auto& f : kFace)
            if (separated(glm::cross((*t)[f[1]] - (*t)[f[0]], (*t)[f[2]] - (*t)[f[0]]))) return false;
    for (const auto& e : kEdge)
        for (const auto& g : kEdge)
            if (separated(glm::cross(a[e[1]] - a[e[0]], b[g[1]] - b[g[0]]))) return false;
    return true;
}

}  // namespace

bool triangles_touch(const dvec3 (&a)[3], const dvec3 (&b)[3], double eps) {
    const dvec3 ea[3] = {a[1] - a[0], a[2] - a[1], a[0] - a[2]},
                eb[3] = {b[1] - b[0], b[2] - b[1], b[0] - b[2]};
    const dvec3 na = glm::cross(ea[0], ea[1]), nb = glm::cross(eb[0], eb[1]);
    if (separated_along(na, a, b, eps) || separated_along(nb, a, b, eps)) return false;
    for (const dvec3& e : ea)
        for (const dvec3& g : eb)
            if (separated_along(glm::cross(e, g), a, b, eps)) return false;
    // Coplanar (or parallel-edged) pairs: the in-plane edge normals.
    for (const dvec3& e : ea)
        if (separated_along(glm::cross(na, e), a, b, eps)) return false;
    for (const dvec3& g : eb)
        if (separated_along(glm::cross(nb, g), a, b, eps)) return false;
    return true;
}

Parts find_parts(size_t vertex_count, const std::vector<std::array<uint32_t, 3>>& triangles) {
    // Union-find over triangles joined at shared edges (edges found by sorting their vertex pairs).
    const size_t T = triangles.size();
    std::vector<uint32_t> root(T);
    for (uint32_t t = 0; t < T; ++t) root[t] = t;
    auto find = [&](uint32_t x) {
        while (root[x] != x) x = root[x] = root[root[x]];
        return x;
    };
    std::vector<std::pair<uint64_t, uint32_t>> edges;
    edges.reserve(3 * T);
    for (uint32_t t = 0; t < T; ++t)
        for (int k = 0; k < 3; ++k) {
            const uint64_t a = triangles[t][size_t(k)], b = triangles[t][size_t((k + 1) % 3)];
            edges.push_back({std::min(a, b) * uint64_t(vertex_count) + std::max(a, b), t});
        }
    std::sort(edges.begin(), edges.end());
    for (size_t k = 1; k < edges.size(); ++k)  // the triangles of one edge are adjacent once sorted
        if (edges[k].first == edges[k - 1].first) root[find(edges[k].second)] = find(edges[k - 1].second);
    Parts p;
    p.of_triangle.resize(T);
    std::vector<uint32_t> label(T, UINT32_MAX);
    for (uint32_t t = 0; t < T; ++t) {
        const uint32_t r = find(t);
        if (label[r] == UINT32_MAX) label[r] = p.count++;
        p.of_triangle[t] = label[r];
    }
    return p;
}

double intersection_tolerance(const Shell& s) {
    double size = 0.0;
    for (uint32_t t = 0; t < s.tets.size(); ++t) {
        Box box;
        for (int c = 0; c < 4; ++c) box.add(dvec3(s.vertex(t, c)));
        size = std::max(size, glm::length(box.hi - box.lo));
    }
    return 1e-7 * size;
}

bool tet_pair_intersects(const Shell& s, uint32_t a, uint32_t b, double eps) {
    const uint32_t N = s.base_vertex_count;
    // Neighbours touch along faces and edges; their folds are found apart.
    for (uint32_t va : s.tets[a])
        for (uint32_t vb : s.tets[b])
            if ((va >= N ? va - N : va) == (vb >= N ? vb - N : vb)) return false;
    // Cheap rejection first: all of b outside one face plane of a (or a of b).
    auto outside_a_face = [&](uint32_t x, uint32_t y) {
        for (const Plane& p : s.planes[x]) {
            bool all = true;
            for (uint32_t v : s.tets[y]) all &= double(glm::dot(p.n, s.vertices[v])) - double(p.d) >= -eps;
            if (all) return true;
        }
        return false;
    };
    if (outside_a_face(a, b) || outside_a_face(b, a)) return false;
    dvec3 pa[4], pb[4];
    for (int c = 0; c < 4; ++c) pa[c] = s.vertex(a, c), pb[c] = s.vertex(b, c);
    return tets_intersect(pa, pb, eps);
}

struct TetHierarchy {
    Bvh bvh;
};

std::vector<std::pair<uint32_t, uint32_t>> intersecting_tets(const Shell& s, const std::vector<char>* changed,
                                                             const std::unordered_set<uint64_t>* skip,
                                                             std::shared_ptr<const TetHierarchy>* hierarchy) {
    const size_t n = s.tets.size();
    const uint32_t N = s.base_vertex_count;
    std::vector<Box> boxes(n);
    std::vector<char> moved(n, 1);  // tets with a vertex in `changed`
    for (size_t t = 0; t < n; ++t) {
        for (int c = 0; c < 4; ++c) boxes[t].add(dvec3(s.vertex(uint32_t(t), c)));
        if (changed) {
            moved[t] = 0;
            for (uint32_t v : s.tets[t]) moved[t] |= (*changed)[v % N];
        }
    }
    std::vector<std::pair<uint32_t, uint32_t>> pairs;
    if (n == 0) return pairs;
    std::vector<char> in_skip(skip ? n : 0, 0);  // tets of a pair in skip: most candidates need no look-up
    if (skip)
        for (uint64_t key : *skip) in_skip[key >> 32] = in_skip[key & 0xffffffffu] = 1;
    std::shared_ptr<const TetHierarchy> own;
    if (!hierarchy || !*hierarchy) {
        // Kept for later calls, the boxes also hold the base of each offset vertex: a thinner shell's
        // tet lies within them (its offset vertices slide towards their bases).
        std::vector<Box> grown = boxes;
        if (hierarchy)
            for (size_t t = 0; t < n; ++t)
                for (uint32_t v : s.tets[t])
                    if (v >= N) grown[t].add(dvec3(s.vertices[v - N]));
        own = std::make_shared<const TetHierarchy>(TetHierarchy{Bvh(grown)});
        if (hierarchy) *hierarchy = own;
    }
    const Bvh& bvh = (hierarchy ? *hierarchy : own)->bvh;
    const double eps = intersection_tolerance(s);
    tbb::enumerable_thread_specific<std::vector<std::pair<uint32_t, uint32_t>>> found;
    parallel_for(
        n,
        [&](size_t index) {
            const uint32_t a = uint32_t(index);
            if (!moved[a]) return;
            auto& out = found.local();
            bvh.visit([&](const Box& box) { return boxes_overlap(box, boxes[a]); },
                      [&](uint32_t b) {
                          // Each pair once: from its smaller tet, or from the one that moved.
                          if (b == a || (moved[b] && b < a) || !boxes_overlap(boxes[a], boxes[b])) return;
                          if (skip && in_skip[a] && in_skip[b] &&
                              skip->count(uint64_t(std::min(a, b)) << 32 | std::max(a, b)))
                              return;
                          if (tet_pair_intersects(s, a, b, eps))
                              out.push_back({std::min(a, b), std::max(a, b)});
                      });
        },
        64);
    for (auto& f : found) pairs.insert(pairs.end(), f.begin(), f.end());
    std::sort(pairs.begin(), pairs.end());
    return pairs;
}

VertexEdges vertex_edges(size_t vertex_count, const std::vector<std::array<uint32_t, 3>>& triangles) {
    VertexEdges e;
    e.offsets.assign(vertex_count + 1, 0);
    for (const auto& t : triangles)
        for (uint32_t v : t) e.offsets[v + 1] += 2;
    for (size_t v = 0; v < vertex_count; ++v) e.offsets[v + 1] += e.offsets[v];
    e.neighbours.resize(e.offsets.back());
    std::vector<uint32_t> cursor(e.offsets.begin(), e.offsets.end() - 1);
    for (const auto& t : triangles)
        for (int k = 0; k < 3; ++k) {
            const uint32_t v = t[size_t(k)];
            e.neighbours[cursor[v]++] = t[size_t((k + 1) % 3)],
            e.neighbours[cursor[v]++] = t[size_t((k + 2) % 3)];
        }
    return e;
}

void taper_thickness(const std::vector<glm::vec3>& positions, const VertexEdges& edges,
                     std::vector<float>& thickness) {
    // Dijkstra from every vertex at once: the result is the largest function below `thickness` with
    // slope at most kSlope along edges.
    constexpr double kSlope = 0.5;
    const size_t n = positions.size();
    using Item = std::pair<double, uint32_t>;
    std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
    std::vector<double> limit(thickness.begin(), thickness.end());
    for (uint32_t v = 0; v < n; ++v) queue.push({limit[v], v});
    while (!queue.empty()) {
        const auto [value, v] = queue.top();
        queue.pop();
        if (value > limit[v]) continue;
        for (uint32_t k = edges.offsets[v]; k < edges.offsets[v + 1]; ++k) {
            const uint32_t u = edges.neighbours[k];
            const double reach = value + kSlope * glm::length(dvec3(positions[u]) - dvec3(positions[v]));
            if (reach < limit[u]) limit[u] = reach, queue.push({reach, u});
        }
    }
    for (size_t v = 0; v < n; ++v) thickness[v] = float(std::min(double(thickness[v]), limit[v]));
}

std::vector<float> clearance_limits(const std::vector<glm::vec3>& positions,
                                    const std::vector<glm::vec3>& directions,
                                    const std::vector<std::array<uint32_t, 3>>& triangles, const Parts& parts,
                                    const VertexEdges& edges, const std::vector<float>& wanted, float floor) {
    const size_t n = positions.size();
    std::vector<uint32_t> part_of_vertex(n, UINT32_MAX);
    for (size_t t = 0; t < triangles.size(); ++t)
        for (uint32_t v : triangles[t]) part_of_vertex[v] = parts.of_triangle[t];
    std::vector<Box> boxes(triangles.size());
    for (size_t t = 0; t < triangles.size(); ++t)
        for (uint32_t v : triangles[t]) boxes[t].add(dvec3(positions[v]));
    const Bvh bvh(boxes);

    constexpr double kShareFacing = 0.45, kShareAway = 0.9;
    std::vector<double> limit(n);
    for (size_t v = 0; v < n; ++v) {
        limit[v] = wanted[v];
        const dvec3 o(positions[v]), d(directions[v]);
        if (!(glm::dot(d, d) > 0.0) || triangles.empty()) continue;
        const double reach = wanted[v] / kShareFacing;
        const dvec3 inv(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
        bvh.visit([&](const Box& box) { return segment_hits_box(box, o, inv, reach); },
                  [&](uint32_t t) {
                      const auto& tri = triangles[t];
                      if (tri[0] == v || tri[1] == v || tri[2] == v) return;  // v's own triangles
                      const dvec3 a(positions[tri[0]]), b(positions[tri[1]]), c(positions[tri[2]]);
                      const double hit = ray_triangle(o, d, a, b, c);
                      if (!(hit < reach)) return;
                      const bool facing = glm::dot(glm::cross(b - a, c - a), d) < 0.0;
                      const uint32_t p = parts.of_triangle[t];
                      if (!facing && p != part_of_vertex[v]) return;  // buried
                      limit[v] = std::min(limit[v], (facing ? kShareFacing : kShareAway) * hit);
                  });
    }

    std::vector<float> out(n);
    for (size_t v = 0; v < n; ++v) out[v] = float(std::max(limit[v], double(floor) * wanted[v]));
    taper_thickness(positions, edges, out);
    return out;
}

}  // namespace meso
