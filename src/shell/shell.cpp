// Shell construction (DESIGN section 3).
#include "meso/shell.h"

#include <glm/geometric.hpp>
#include <glm/mat3x3.hpp>
#include <glm/matrix.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <unordered_map>

#include "clearance.h"
#include "core/parallel.h"
#include "core/position_key.h"
#include "meso/error.h"

namespace meso {

uint64_t next_shell_revision() {
    static std::atomic<uint64_t> last{0};
    return ++last;
}

std::vector<std::array<glm::vec2, 3>> base_triangle_uvs(const Shell& s) {
    std::vector<std::array<glm::vec2, 3>> uv(s.base_triangles.size(),
                                             {glm::vec2(0.0f), glm::vec2(0.0f), glm::vec2(0.0f)});
    for (size_t t = 0; t < s.tet_count(); ++t) {
        const auto& tri = s.base_triangles[s.prism[t]];
        for (int c = 0; c < 4; ++c)
            for (int k = 0; k < 3; ++k)
                if (s.tets[t][size_t(c)] == tri[size_t(k)])
                    uv[s.prism[t]][size_t(k)] = glm::vec2(s.uvw[t][size_t(c)]);
    }
    return uv;
}

double tet_volume(const glm::dvec3& a, const glm::dvec3& b, const glm::dvec3& c, const glm::dvec3& d) {
    return glm::dot(glm::cross(b - a, c - a), d - a) / 6.0;
}

namespace {

// Angle-weighted normals of the welded base vertices over the kept triangles.
std::vector<glm::vec3> welded_normals(const std::vector<glm::vec3>& pos,
                                      const std::vector<std::array<uint32_t, 3>>& tris) {
    static_assert(sizeof(std::array<uint32_t, 3>) == 3 * sizeof(uint32_t));
    const std::vector<glm::vec3> angle = angle_weighted_normals(
        pos, std::span<const uint32_t>(reinterpret_cast<const uint32_t*>(tris.data()), 3 * tris.size()));
    std::vector<glm::dvec3> n(angle.begin(), angle.end());
    // A prism's tets have positive volume (for a thin shell) only if the offset direction of each of
    // its vertices points above the triangle. The angle-weighted normal can fail that where sheets of a
    // real mesh meet at one welded vertex; nudge it towards the faces it fails, a few times.
    std::vector<uint32_t> offsets(pos.size() + 1, 0), faces;
    for (const auto& t : tris)
        for (uint32_t v : t) ++offsets[v + 1];
    for (size_t v = 0; v < pos.size(); ++v) offsets[v + 1] += offsets[v];
    faces.resize(offsets.back());
    std::vector<uint32_t> cursor(offsets.begin(), offsets.end() - 1);
    std::vector<glm::dvec3> face_n(tris.size());
    parallel_for(
        tris.size(),
        [&](size_t f) {
            const auto& t = tris[f];
            glm::dvec3 c = glm::cross(glm::dvec3(pos[t[1]]) - glm::dvec3(pos[t[0]]),
                                      glm::dvec3(pos[t[2]]) - glm::dvec3(pos[t[0]]));
            double len = glm::length(c);
            face_n[f] = len > 0.0 ? c / len : glm::dvec3(0.0);
        },
        4096);
    for (size_t f = 0; f < tris.size(); ++f)
        for (uint32_t v : tris[f]) faces[cursor[v]++] = uint32_t(f);
    constexpr double kMinCos = 0.05;
    parallel_for(
        pos.size(),
        [&](size_t v) {
            for (int iter = 0; iter < 32; ++iter) {
                glm::dvec3 push(0.0);
                for (uint32_t k = offsets[v]; k < offsets[v + 1]; ++k) {
                    double c = glm::dot(n[v], face_n[faces[k]]);
                    if (c < kMinCos) push += (kMinCos - c + 0.05) * face_n[faces[k]];
                }
                if (push == glm::dvec3(0.0)) break;
                glm::dvec3 m = n[v] + push;
                double len = glm::length(m);
                if (!(len > 0.0)) break;
                n[v] = m / len;
            }
        },
        1024);
    std::vector<glm::vec3> out(pos.size());
    for (size_t v = 0; v < pos.size(); ++v) out[v] = glm::vec3(n[v]);
    return out;
}

// Adjacency by grouping the 4T faces on their vertex triples: two equal triples are neighbours, one is a
// boundary face, three or more (a non-manifold edge's side quad) are all boundary faces. The faces are
// bucketed by their smallest vertex (a counting sort: linear, where one sort of all 4T triples took a
// third of a million-tet shell's build), then each bucket's few faces sorted on the other two, buckets
// in parallel; nothing that comes out depends on the order within a bucket.
void finalize_topology(Shell& s) {
    s.revision = next_shell_revision();
    const size_t T = s.tets.size(), F = 4 * T;
    if (F > size_t(UINT32_MAX)) throw Error("shell", "too many tets (" + std::to_string(T) + ")");
    // Face id (tet * 4 + face) -> its vertices, sorted; made again where needed rather than kept (a
    // million tets' keys were 48 MB to write and, on this machine, to have the kernel zero first).
    struct Key {
        uint32_t a, b, c;  // a <= b <= c
    };
    auto key = [&](uint32_t id) {
        const auto& tet = s.tets[id / 4];
        uint32_t k[3];
        int n = 0;
        for (int c = 0; c < 4; ++c)
            if (c != int(id % 4)) k[n++] = tet[size_t(c)];
        if (k[0] > k[1]) std::swap(k[0], k[1]);
        if (k[1] > k[2]) std::swap(k[1], k[2]);
        if (k[0] > k[1]) std::swap(k[0], k[1]);
        return Key{k[0], k[1], k[2]};
    };
    uint32_t V = 0;
    for (const auto& tet : s.tets)
        for (uint32_t v : tet) V = std::max(V, v + 1);
    std::vector<uint32_t> start(size_t(V) + 1, 0), ids(F);
    for (uint32_t i = 0; i < uint32_t(F); ++i) ++start[key(i).a + 1];
    for (uint32_t v = 0; v < V; ++v) start[v + 1] += start[v];
    {
        std::vector<uint32_t> next(start.begin(), start.end() - 1);
        for (uint32_t i = 0; i < uint32_t(F); ++i) ids[next[key(i).a]++] = i;
    }
    s.neighbours.assign(T, {-1, -1, -1, -1});
    std::vector<uint8_t> kind(F, 0);  // 1: a boundary face; 2: one on a non-manifold edge
    parallel_for(
        V,
        [&](size_t v) {
            uint32_t *first = ids.data() + start[v], *last = ids.data() + start[v + 1];
            // The bucket's faces with their other two vertices, sorted on them (then on the id).
            struct Face {
                uint32_t b, c, id;
            };
            Face local[64];
            std::vector<Face> many;
            const size_t n = size_t(last - first);
            Face* f = local;
            if (n > 64) many.resize(n), f = many.data();
            for (size_t k = 0; k < n; ++k) {
                const Key q = key(first[k]);
                f[k] = {q.b, q.c, first[k]};
            }
            std::sort(f, f + n, [](const Face& x, const Face& y) {
                return x.b != y.b ? x.b < y.b : x.c != y.c ? x.c < y.c : x.id < y.id;
            });
            for (size_t i = 0; i < n;) {
                size_t j = i;
                while (j < n && f[j].b == f[i].b && f[j].c == f[i].c) ++j;
                if (j - i == 2) {
                    const uint32_t a = f[i].id, b = f[i + 1].id;
                    s.neighbours[a / 4][a % 4] = int32_t(b / 4);
                    s.neighbours[b / 4][b % 4] = int32_t(a / 4);
                } else {
                    for (size_t k = i; k < j; ++k) kind[f[k].id] = j - i > 2 ? 2 : 1;
                }
                i = j;
            }
        },
        256);
    const uint32_t N = s.base_vertex_count;
    auto kind_of = [&](uint32_t id) {
        if (N == 0) return FaceKind::Side;
        int top = 0;
        for (int c = 0; c < 4; ++c)
            if (c != int(id % 4) && s.tets[id / 4][c] >= N) ++top;
        return top == 0 ? FaceKind::Inner : top == 3 ? FaceKind::Outer : FaceKind::Side;
    };
    s.boundary.clear();
    s.stats.nonmanifold_faces = 0;
    size_t boundary = 0;
    for (uint32_t id = 0; id < uint32_t(F); ++id) boundary += kind[id] != 0;
    s.boundary.reserve(boundary);
    for (uint32_t id = 0; id < uint32_t(F); ++id) {
        if (!kind[id]) continue;
        s.stats.nonmanifold_faces += kind[id] == 2;
        s.boundary.push_back({id / 4, uint8_t(id % 4), kind_of(id)});
    }
    s.stats.interior_faces = (F - boundary) / 2;
    s.stats.boundary_faces = s.boundary.size();
    s.stats.tets = T;
}

// Planes and maps from the current vertices; counts tets of non-positive volume (listed in bad_tets,
// in order). With `dirty` (per base vertex), only tets with a dirty vertex are recomputed and `folded`
// (per tet, kept by the caller) holds every tet's state; without, all are.
size_t compute_planes_and_maps(Shell& s, std::vector<uint32_t>* bad_tets = nullptr,
                               const std::vector<char>* dirty = nullptr,
                               std::vector<char>* folded = nullptr) {
    const size_t T = s.tets.size();
    const uint32_t N = s.base_vertex_count;
    s.geometry_revision = next_shell_revision();
    s.planes.resize(T);
    s.maps.resize(T);
    std::vector<char> own;
    if (!folded || folded->size() != T) {
        dirty = nullptr;  // no earlier state: all of them
        if (!folded) folded = &own;
        folded->assign(T, 0);
    }
    parallel_for(
        T,
        [&](size_t t) {
            if (dirty) {
                bool any = false;
                for (uint32_t v : s.tets[t]) any |= (*dirty)[v >= N ? v - N : v] != 0;
                if (!any) return;
            }
            glm::dvec3 p[4];
            for (int c = 0; c < 4; ++c) p[c] = glm::dvec3(s.vertices[s.tets[t][c]]);
            (*folded)[t] = !(tet_volume(p[0], p[1], p[2], p[3]) > 0.0);
            for (int f = 0; f < 4; ++f) {
                const glm::dvec3& a = p[(f + 1) % 4];
                const glm::dvec3& b = p[(f + 2) % 4];
                const glm::dvec3& c = p[(f + 3) % 4];
                glm::dvec3 n = glm::cross(b - a, c - a);
                double len = glm::length(n);
                n = len > 0.0 ? n / len : glm::dvec3(0.0);
                if (glm::dot(n, p[f] - a) > 0.0) n = -n;  // the opposite vertex is inside
                s.planes[t][f] = {glm::vec3(n), float(glm::dot(n, (a + b + c) / 3.0))};
            }
            // M: solve [u1-u0, u2-u0, u3-u0] = A [x1-x0, x2-x0, x3-x0].
            glm::dmat3 P, U;
            for (int c = 0; c < 3; ++c) {
                P[c] = p[c + 1] - p[0];
                U[c] = glm::dvec3(s.uvw[t][c + 1]) - glm::dvec3(s.uvw[t][0]);
            }
            glm::dmat3 A = std::abs(glm::determinant(P)) > 0.0 ? U * glm::inverse(P) : glm::dmat3(0.0);
            s.maps[t] = {glm::mat3(A), glm::vec3(glm::dvec3(s.uvw[t][0]) - A * p[0])};
        },
        1024);
    size_t bad = 0;
    for (size_t t = 0; t < T; ++t)
        if ((*folded)[t]) {
            ++bad;
            if (bad_tets) bad_tets->push_back(uint32_t(t));
        }
    return bad;
}

// The offset directions of the welded base vertices (both halves of Shell::normals).
void set_normals(Shell& s, const std::vector<glm::vec3>& base) {
    const uint32_t N = s.base_vertex_count;
    s.normals = welded_normals(base, s.base_triangles);
    s.normals.resize(2 * size_t(N));
    for (uint32_t v = 0; v < N; ++v) s.normals[v + N] = s.normals[v];
}

// Base and offset vertices for heights h along the normals set_normals computed.
void place_vertices(Shell& s, const std::vector<glm::vec3>& base, const std::vector<float>& h) {
    const uint32_t N = s.base_vertex_count;
    s.vertices.resize(2 * size_t(N));
    for (uint32_t v = 0; v < N; ++v) {
        s.vertices[v] = base[v];
        s.vertices[v + N] = base[v] + h[v] * s.normals[v];
    }
}

void check_thickness(float h) {
    if (!(h > 0.0f) || !std::isfinite(h))
        throw Error("thickness", "must be a positive finite number, got " + std::to_string(h));
}

// Per welded vertex: base position and thickness (first mesh vertex that welds to it wins).
void welded_inputs(const Shell& s, const std::vector<glm::vec3>& mesh_positions, const ShellOptions& o,
                   std::vector<glm::vec3>& base, std::vector<float>& h) {
    base.assign(s.base_vertex_count, glm::vec3(0.0f));
    h.assign(s.base_vertex_count, o.thickness);
    std::vector<bool> seen(s.base_vertex_count, false);
    for (size_t v = 0; v < s.weld.size(); ++v) {
        uint32_t w = s.weld[v];
        if (seen[w]) continue;
        seen[w] = true;
        base[w] = mesh_positions[v];
        if (!o.vertex_thickness.empty()) h[w] = o.vertex_thickness[v];
    }
    for (float x : h) check_thickness(x);
}

constexpr float kMinThicknessScale = 0.01f;  // fit_thickness thins the shell down to 1% for clearance
constexpr float kMinFoldScale = 0.001f;      // and to 0.1% where it would fold
constexpr int kThinningRounds = 60;

void throw_if_folded(size_t bad, const Shell& s, const ShellOptions& o) {
    if (bad == 0) return;
    throw Error("shell", "folded: " + std::to_string(bad) + " of " + std::to_string(s.tets.size()) +
                             " tets have zero or negative volume (thickness " + std::to_string(o.thickness) +
                             " is too large for the mesh's curvature, or its normals are inconsistent)");
}

// The geometry for new base positions; with fit_thickness, thinned where it must be. A fold left at
// the thinnest fit throws, or with `folded_out` is returned there (its tets) for the caller to drop,
// with the heights reached in `restart`: a fit of the shell without those prisms starts from them.
void fit_geometry(Shell& s, const std::vector<glm::vec3>& mesh_positions, const ShellOptions& options,
                  std::vector<uint32_t>* folded_out, std::vector<float>* restart = nullptr) {
    if (folded_out) folded_out->clear();
    check_thickness(options.thickness);
    if (mesh_positions.size() != s.weld.size())
        throw Error("shell", "position count does not match the mesh the shell was built from");
    std::vector<glm::vec3> base;
    std::vector<float> h;
    welded_inputs(s, mesh_positions, options, base, h);
    set_normals(s, base);
    if (!options.fit_thickness) {
        s.fitted_heights.clear();
        place_vertices(s, base, h);
        throw_if_folded(compute_planes_and_maps(s), s, options);
        return;
    }
    // Thin the shell first where it would run into another part of the mesh (clearance.h), then, round
    // by round, at the vertices of tets that still fold or intersect another sheet: each keeps 70% of
    // its thickness per round, and the result is tapered so that no thin spot sits next to a thick one
    // (a steep step folds the shell over the thin vertex). A fold may thin down to kMinFoldScale (at a
    // small enough height every prism whose offset directions point above it unfolds); an intersection
    // down to kMinThicknessScale, and not at all where the two prisms' base triangles touch: there the
    // mesh itself intersects (parts pushed into each other), no thickness separates them, and thinning
    // would only flatten the detail around them.
    // The fit depends only on the base positions and the thickness asked: an update that changes
    // neither (a static mesh re-rendered) keeps the last fit.
    if (!s.fitted_heights.empty() && s.fitted_base == base && s.fitted_thickness == h) {
        place_vertices(s, base, s.fitted_heights);
        compute_planes_and_maps(s);
        return;
    }
    const VertexEdges edges = vertex_edges(h.size(), s.base_triangles);
    const Parts parts = find_parts(h.size(), s.base_triangles);
    const std::vector<glm::vec3> directions(s.normals.begin(), s.normals.begin() + ptrdiff_t(h.size()));
    std::vector<float> H =
        restart && restart->size() == h.size()
            ? *restart
            : clearance_limits(base, directions, s.base_triangles, parts, edges, h, kMinThicknessScale);
    double mean_h = 0.0;
    for (float x : h) mean_h += double(x) / double(h.size());
    // Which of two intersecting tets to thin: none where the prisms' base triangles touch (the mesh
    // intersects itself there; no thickness parts them); only the one whose base lies behind the
    // other's, turned the same way (under a lid's rim, a leg pushed into a body: the other sheet keeps
    // its detail); both where sheets face each other across a gap or meet at an angle (a spout by a
    // body). Bit 1: thin a, bit 2: thin b.
    auto which_to_thin = [&](uint32_t a, uint32_t b) {
        glm::dvec3 ta[3], tb[3];
        for (int c = 0; c < 3; ++c)
            ta[c] = base[s.base_triangles[s.prism[a]][size_t(c)]],
            tb[c] = base[s.base_triangles[s.prism[b]][size_t(c)]];
        if (triangles_touch(ta, tb, double(kMinThicknessScale) * mean_h)) return 0;
        const glm::dvec3 na = glm::normalize(glm::cross(ta[1] - ta[0], ta[2] - ta[0]));
        const glm::dvec3 nb = glm::normalize(glm::cross(tb[1] - tb[0], tb[2] - tb[0]));
        if (glm::dot(na, nb) > 0.3) {
            const double a_over_b = glm::dot(nb, (ta[0] + ta[1] + ta[2]) / 3.0 - tb[0]);
            const double b_over_a = glm::dot(na, (tb[0] + tb[1] + tb[2]) / 3.0 - ta[0]);
            // Layers closer than half the shell (a decal on a surface, continents on a globe, as
            // coarse as the mesh is) cannot be told apart, nor parted: both shells stay.
            if (std::abs(a_over_b) < 0.5 * mean_h && std::abs(b_over_a) < 0.5 * mean_h) return 0;
            if (a_over_b < 0.0 && b_over_a >= 0.0) return 1;
            if (b_over_a < 0.0 && a_over_b >= 0.0) return 2;
        }
        return 3;
    };
    std::vector<uint32_t> bad;
    std::vector<char> flagged(h.size()), changed(h.size());
    std::vector<float> before;
    std::vector<std::pair<uint32_t, uint32_t>> pairs;  // pairs left to part
    std::unordered_set<uint64_t> stuck;                // pairs thinning cannot part, not tested again
    std::shared_ptr<const TetHierarchy> hierarchy;     // the tets only shrink from here on
    bool checked = false;                              // for intersections, once in full
    // Thinning only shrinks prisms, so after a check the pairs that can still intersect are those of
    // prisms that did: the next rounds test just their tets, and a check over the hierarchy (of the
    // tets that changed since the last one) confirms the end.
    std::vector<std::pair<uint32_t, uint32_t>> candidates;   // prism pairs
    std::vector<char> tet_folded, moved_since(h.size(), 0);  // planes: only tets on moved vertices
    double eps = 0.0;
    for (int round = 0;; ++round) {
        if (options.progress)
            options.progress(
                "fitting the shell", -1.0f,
                "round " + std::to_string(round + 1) + " (" + std::to_string(s.tets.size()) + " tets)");
        place_vertices(s, base, H);
        bad.clear();
        const size_t folded = compute_planes_and_maps(s, &bad, round ? &moved_since : nullptr, &tet_folded);
        std::fill(moved_since.begin(), moved_since.end(), 0);
        std::fill(flagged.begin(), flagged.end(), 0);
        for (uint32_t t : bad)
            for (uint32_t v : s.tets[t]) flagged[v % s.base_vertex_count] = 2;
        pairs.clear();
        if (folded == 0) {
            std::vector<std::pair<uint32_t, uint32_t>> found;
            const bool incremental = !candidates.empty();
            if (incremental) {
                for (auto [pa, pb] : candidates)
                    for (uint32_t a = 3 * pa; a < 3 * pa + 3; ++a)
                        for (uint32_t b = 3 * pb; b < 3 * pb + 3; ++b) {
                            const auto key = std::minmax(a, b);
                            if (stuck.count(uint64_t(key.first) << 32 | key.second)) continue;
                            if (tet_pair_intersects(s, a, b, eps)) found.push_back({key.first, key.second});
                        }
            } else {
                // After the first check, only tets on vertices that moved since the last one can newly
                // intersect, and every pair left from it involves one (it was thinned).
                found = intersecting_tets(s, checked ? &changed : nullptr, &stuck, &hierarchy);
                if (!checked) eps = intersection_tolerance(s);  // the tets only shrink from here
                checked = true;
                std::fill(changed.begin(), changed.end(), 0);  // changes since this check
            }
            for (auto pair : found) {
                const int thin = which_to_thin(pair.first, pair.second);
                if (thin == 0) {
                    stuck.insert(uint64_t(pair.first) << 32 | pair.second);
                    continue;
                }
                pairs.push_back(pair);
                for (int side = 0; side < 2; ++side)
                    if (thin & (1 << side))
                        for (uint32_t v : s.tets[side ? pair.second : pair.first])
                            flagged[v % s.base_vertex_count] |= 1;
            }
            candidates.clear();
            for (auto [a, b] : pairs) candidates.push_back({s.prism[a], s.prism[b]});
            std::sort(candidates.begin(), candidates.end());
            candidates.erase(std::unique(candidates.begin(), candidates.end()), candidates.end());
            if (pairs.empty()) {
                if (!incremental) break;
                continue;  // confirm over the hierarchy
            }
        }
        bool thinner = false;
        before = H;
        for (size_t v = 0; v < h.size(); ++v) {
            if (!flagged[v]) continue;
            const float floor = (flagged[v] & 2) ? kMinFoldScale : kMinThicknessScale;
            const float k = std::max(floor * h[v], ((flagged[v] & 2) ? 0.7f : 0.5f) * H[v]);
            if (k < H[v]) H[v] = k, thinner = true;
        }
        if (!thinner || round == kThinningRounds) {
            if (folded && folded_out) {
                *folded_out = bad;
                if (restart) *restart = H;
                return;
            }
            throw_if_folded(folded, s, options);
            break;
        }
        taper_thickness(base, edges, H);
        for (size_t v = 0; v < h.size(); ++v) {
            const char moved = H[v] != before[v];
            changed[v] |= moved, moved_since[v] |= moved;
        }
    }
    // Pairs left are disjoint from the stuck ones (those are never tested again).
    s.stats.intersecting_tet_pairs = pairs.size() + stuck.size();
    s.fitted_base = base;
    s.fitted_thickness = h;
    s.fitted_heights = H;
    // What was thinned, by count and by area (a third of each triangle's area to each of its vertices).
    std::vector<double> area(h.size(), 0.0);
    for (const auto& t : s.base_triangles) {
        const double a = 0.5 * glm::length(glm::cross(glm::dvec3(base[t[1]]) - glm::dvec3(base[t[0]]),
                                                      glm::dvec3(base[t[2]]) - glm::dvec3(base[t[0]])));
        for (uint32_t v : t) area[v] += a / 3.0;
    }
    double total = 0.0, thinned = 0.0, kept = 0.0;
    s.stats.thinned_vertices = 0;
    s.stats.min_thickness_scale = 1.0f;
    for (size_t v = 0; v < h.size(); ++v) {
        const float k = std::min(1.0f, H[v] / h[v]);
        total += area[v];
        if (k < 0.999f) ++s.stats.thinned_vertices, thinned += area[v], kept += area[v] * double(k);
        s.stats.min_thickness_scale = std::min(s.stats.min_thickness_scale, k);
    }
    s.stats.thinned_area_fraction = total > 0.0 ? float(thinned / total) : 0.0f;
    s.stats.thinned_mean_scale = thinned > 0.0 ? float(kept / thinned) : 1.0f;
}

// The three tets of every base triangle's prism (corners: the mesh vertices of each triangle, for uv),
// then adjacency and boundary.
void make_prisms(Shell& s, const TriangleMesh& mesh, const std::vector<std::array<uint32_t, 3>>& corners,
                 glm::vec2 tile) {
    const uint32_t N = s.base_vertex_count;
    const size_t T = 3 * s.base_triangles.size();
    s.tets.clear(), s.uvw.clear(), s.prism.clear();  // (no copy of the old ones kept while resizing)
    s.tets.resize(T), s.uvw.resize(T), s.prism.resize(T);
    // Conforming split (Dompierre et al. 1999): i < j < k, tets (i,j,k,k'), (i,j,j',k'), (i,i',j',k').
    parallel_for(
        s.base_triangles.size(),
        [&](size_t t) {
            std::array<uint32_t, 3> w = s.base_triangles[t];
            std::array<uint32_t, 3> c = corners[t];
            bool odd = false;  // parity of the sort: an odd permutation mirrors the mesh's winding
            for (int pass = 0; pass < 2; ++pass)
                for (int q = 0; q < 2 - pass; ++q)
                    if (w[q] > w[q + 1]) std::swap(w[q], w[q + 1]), std::swap(c[q], c[q + 1]), odd = !odd;
            auto tex = [&](int local, float height) {
                glm::vec2 uv = mesh.has_uv() ? mesh.uvs[c[local]] : glm::vec2(0.0f);
                return glm::vec3(tile.x * uv.x, tile.y * uv.y, height);
            };
            const uint32_t i = w[0], j = w[1], k = w[2];
            const std::array<std::array<uint32_t, 4>, 3> split = {
                {{i, j, k, k + N}, {i, j, j + N, k + N}, {i, i + N, j + N, k + N}}};
            const std::array<std::array<glm::vec3, 4>, 3> coords = {
                {{tex(0, 0), tex(1, 0), tex(2, 0), tex(2, 1)},
                 {tex(0, 0), tex(1, 0), tex(1, 1), tex(2, 1)},
                 {tex(0, 0), tex(0, 1), tex(1, 1), tex(2, 1)}}};
            const bool negative[3] = {odd, !odd, odd};  // (i,j,j',k') has the opposite handedness
            for (int q = 0; q < 3; ++q) {
                auto tet = split[q];
                auto uvw = coords[q];
                if (negative[q]) std::swap(tet[0], tet[1]), std::swap(uvw[0], uvw[1]);
                s.tets[3 * t + size_t(q)] = tet;
                s.uvw[3 * t + size_t(q)] = uvw;
                s.prism[3 * t + size_t(q)] = uint32_t(t);
            }
        },
        1024);
    finalize_topology(s);
}

}  // namespace

Shell build_shell(const TriangleMesh& mesh, const ShellOptions& options) {
    check_thickness(options.thickness);
    if (!options.vertex_thickness.empty() && options.vertex_thickness.size() != mesh.vertex_count())
        throw Error("shell", "per-vertex thickness count does not match the mesh's vertex count");
    Shell s;
    s.stats.input_triangles = mesh.triangle_count();

    // Weld by exact position: the welded index drives the split rule and the adjacency.
    s.weld = weld_by_position(mesh.positions, &s.base_vertex_count);
    const uint32_t N = s.base_vertex_count;
    // Number the welded vertices in lexicographic order of position, so that the split diagonals, and
    // with them the whole shell, do not depend on how a file happens to order its vertices.
    {
        std::vector<glm::vec3> pos(N);
        for (size_t v = 0; v < mesh.vertex_count(); ++v) pos[s.weld[v]] = mesh.positions[v];
        std::vector<uint32_t> by_position(N), rank(N);
        for (uint32_t i = 0; i < N; ++i) by_position[i] = i;
        std::sort(by_position.begin(), by_position.end(), [&](uint32_t a, uint32_t b) {
            const glm::vec3 &p = pos[a], &q = pos[b];
            return p.x != q.x ? p.x < q.x : p.y != q.y ? p.y < q.y : p.z < q.z;
        });
        for (uint32_t i = 0; i < N; ++i) rank[by_position[i]] = i;
        for (auto& w : s.weld) w = rank[w];
    }

    // Keep non-degenerate triangles; remember the corners' uv.
    std::vector<std::array<uint32_t, 3>> corners;  // mesh vertex of each corner
    for (size_t t = 0; t < mesh.triangle_count(); ++t) {
        std::array<uint32_t, 3> c = {mesh.indices[3 * t], mesh.indices[3 * t + 1], mesh.indices[3 * t + 2]};
        std::array<uint32_t, 3> w = {s.weld[c[0]], s.weld[c[1]], s.weld[c[2]]};
        glm::dvec3 a = mesh.positions[c[0]], b = mesh.positions[c[1]], d = mesh.positions[c[2]];
        double area2 = glm::length(glm::cross(b - a, d - a));
        double scale = glm::dot(b - a, b - a) + glm::dot(d - a, d - a);
        if (w[0] == w[1] || w[1] == w[2] || w[0] == w[2] || !(area2 > 1e-12 * scale)) {
            ++s.stats.degenerate_dropped;
            continue;
        }
        corners.push_back(c);
        s.base_triangles.push_back(w);
    }
    if (s.base_triangles.empty())
        throw Error("shell", "the mesh has no usable triangle (" +
                                 std::to_string(s.stats.degenerate_dropped) + " degenerate)");
    if (s.stats.degenerate_dropped)
        s.warnings.push_back("dropped " + std::to_string(s.stats.degenerate_dropped) +
                             " degenerate triangles");

    // Where sheets of a mesh fold back onto each other at a vertex (fins, pinched parts), no offset
    // direction lies above all of the vertex's triangles, and any shell over them folds however thin.
    // Those prisms are left out (their neighbours' faces become boundary faces), with a warning.
    {
        std::vector<glm::vec3> pos(N);
        for (size_t v = 0; v < mesh.vertex_count(); ++v) pos[s.weld[v]] = mesh.positions[v];
        for (int pass = 0; pass < 4; ++pass) {
            std::vector<glm::vec3> n = welded_normals(pos, s.base_triangles);
            size_t kept = 0;
            for (size_t t = 0; t < s.base_triangles.size(); ++t) {
                const auto& w = s.base_triangles[t];
                glm::vec3 f = glm::cross(pos[w[1]] - pos[w[0]], pos[w[2]] - pos[w[0]]);
                bool ok =
                    glm::dot(n[w[0]], f) > 0.0f && glm::dot(n[w[1]], f) > 0.0f && glm::dot(n[w[2]], f) > 0.0f;
                if (!ok) continue;
                s.base_triangles[kept] = s.base_triangles[t];
                corners[kept++] = corners[t];
            }
            if (kept == s.base_triangles.size()) break;
            s.stats.unshellable_dropped += s.base_triangles.size() - kept;
            s.base_triangles.resize(kept);
            corners.resize(kept);
        }
        if (s.stats.unshellable_dropped)
            s.warnings.push_back(
                "left out " + std::to_string(s.stats.unshellable_dropped) +
                " triangles where the mesh folds onto itself (no offset direction clears them)");
        if (s.base_triangles.empty())
            throw Error("shell", "the mesh has no triangle a shell can be built on");
    }
    s.stats.triangles = s.base_triangles.size();

    make_prisms(s, mesh, corners, options.tiling);
    if (s.stats.nonmanifold_faces)
        s.warnings.push_back(std::to_string(s.stats.nonmanifold_faces) +
                             " shell faces lie on non-manifold edges; they are treated as boundary faces");
    // A prism that folds even at the thinnest fitted shell (an offset direction almost in its plane,
    // where sharp creases meet) is left out rather than failing the shell: its neighbours' faces
    // become boundary faces there.
    std::vector<uint32_t> folded;
    std::vector<float> restart;
    for (int pass = 0;; ++pass) {
        fit_geometry(s, mesh.positions, options, options.fit_thickness ? &folded : nullptr, &restart);
        if (folded.empty()) break;
        if (pass == 4) throw_if_folded(folded.size(), s, options);
        std::vector<char> drop(s.base_triangles.size(), 0);
        for (uint32_t t : folded) drop[s.prism[t]] = 1;
        size_t kept = 0;
        for (size_t t = 0; t < s.base_triangles.size(); ++t) {
            if (drop[t]) continue;
            s.base_triangles[kept] = s.base_triangles[t];
            corners[kept++] = corners[t];
        }
        s.stats.folded_dropped += s.base_triangles.size() - kept;
        s.base_triangles.resize(kept), corners.resize(kept);
        if (kept == 0) throw_if_folded(folded.size(), s, options);
        s.stats.triangles = kept;
        s.fitted_heights.clear();
        make_prisms(s, mesh, corners, options.tiling);
    }
    if (s.stats.folded_dropped)
        s.warnings.push_back("left out " + std::to_string(s.stats.folded_dropped) +
                             " triangles whose prisms folded even at the thinnest fitted shell");
    return s;
}

void update_shell_geometry(Shell& s, const std::vector<glm::vec3>& mesh_positions,
                           const ShellOptions& options) {
    fit_geometry(s, mesh_positions, options, nullptr);
}

Shell make_tet_shell(const std::vector<glm::vec3>& vertices, const std::vector<std::array<uint32_t, 4>>& tets,
                     const std::vector<std::array<glm::vec3, 4>>& uvw) {
    Shell s;
    s.vertices = vertices;
    s.normals.assign(vertices.size(), glm::vec3(0.0f));
    s.tets = tets;
    s.uvw = uvw;
    s.prism.resize(tets.size());
    for (size_t t = 0; t < tets.size(); ++t) {
        s.prism[t] = uint32_t(t);
        for (uint32_t v : tets[t])
            if (v >= vertices.size()) throw Error("tets", "vertex index out of range");
        glm::dvec3 p[4];
        for (int c = 0; c < 4; ++c) p[c] = vertices[tets[t][c]];
        if (tet_volume(p[0], p[1], p[2], p[3]) < 0.0)
            std::swap(s.tets[t][0], s.tets[t][1]), std::swap(s.uvw[t][0], s.uvw[t][1]);
    }
    finalize_topology(s);
    size_t bad = compute_planes_and_maps(s);
    if (bad) throw Error("tets", std::to_string(bad) + " tets have zero volume");
    return s;
}

ShellCheck check_shell(const Shell& s) {
    ShellCheck r;
    for (size_t t = 0; t < s.tets.size(); ++t) {
        glm::dvec3 p[4];
        for (int c = 0; c < 4; ++c) p[c] = s.vertex(uint32_t(t), c);
        if (!(tet_volume(p[0], p[1], p[2], p[3]) > 0.0)) ++r.non_positive_volumes;
        for (int c = 0; c < 4; ++c) {
            glm::dvec3 m = glm::dmat3(s.maps[t].A) * p[c] + glm::dvec3(s.maps[t].b);
            r.max_map_error = std::max(r.max_map_error, glm::length(m - glm::dvec3(s.uvw[t][c])));
        }
        for (int f = 0; f < 4; ++f) {
            int32_t nb = s.neighbours[t][f];
            if (nb < 0) {
                ++r.boundary_faces;
                continue;
            }
            int back = -1;
            for (int g = 0; g < 4; ++g)
                if (s.neighbours[nb][g] == int32_t(t)) back = g;
            if (back < 0) {
                ++r.asymmetric_neighbours;
                continue;
            }
            if (int32_t(t) < nb) {
                ++r.interior_faces;
                if (glm::dot(s.planes[t][f].n, s.planes[nb][back].n) > -0.999f) ++r.same_side_pairs;
            }
        }
    }
    return r;
}

}  // namespace meso
