// SXMPVO (DESIGN section 4): MPVO relations across shared faces, plus exit->entry relations between
// tets found along the pixel rays by an A-buffer of the boundary faces, then a depth-first traversal.
#include <tbb/enumerable_thread_specific.h>
#include <glm/geometric.hpp>
#if defined(__AVX2__) && defined(__FMA__)
#include <immintrin.h>
#endif

#include <algorithm>
#include <array>
#include <bit>
#include <chrono>
#include <cmath>

#include "core/parallel.h"
#include "meso/error.h"
#include "meso/visibility.h"
#include "view/binning.h"

namespace meso {

SortMethod parse_sort_method(const std::string& text) {
    if (text == "sxmpvo") return SortMethod::Sxmpvo;
    if (text == "mpvonc") return SortMethod::Mpvonc;
    if (text == "centroid") return SortMethod::Centroid;
    throw Error("sort", "unknown method '" + text + "' (valid: sxmpvo, mpvonc, centroid)");
}

const char* to_string(SortMethod m) {
    switch (m) {
        case SortMethod::Sxmpvo:
            return "sxmpvo";
        case SortMethod::Mpvonc:
            return "mpvonc";
        case SortMethod::Centroid:
            return "centroid";
    }
    return "?";
}

namespace {

struct Frame {
    uint32_t node, next;
};
struct TraversalScratch {
    std::vector<uint8_t> state;
    std::vector<Frame> stack;
};

// The traversal into caller-owned buffers, so that a sorter reuses them frame after frame.
void traverse_into(size_t n, std::span<const uint32_t> offsets, std::span<const uint32_t> targets,
                   std::span<const uint32_t> roots, TraversalResult& r, TraversalScratch& scratch) {
    r.order.clear();
    r.order.reserve(n);
    r.cycles = 0;
    r.cycle_nodes.clear();
    enum : uint8_t { White, Grey, Black };
    std::vector<uint8_t>& state = scratch.state;
    state.assign(n, White);
    std::vector<Frame>& stack = scratch.stack;
    stack.clear();
    auto visit = [&](uint32_t root) {
        if (state[root] != White) return;
        state[root] = Grey;
        stack.push_back({root, offsets[root]});
        while (!stack.empty()) {
            Frame& top = stack.back();
            if (top.next < offsets[top.node + 1]) {
                uint32_t v = targets[top.next++];
                if (state[v] == White) {
                    state[v] = Grey;
                    stack.push_back({v, offsets[v]});
                } else if (state[v] == Grey) {
                    ++r.cycles;  // v is on the stack: the edge closes a cycle; ignore it
                    for (size_t s = stack.size(); s-- > 0 && r.cycle_nodes.size() < kMaxCycleTets;) {
                        r.cycle_nodes.push_back(stack[s].node);
                        if (stack[s].node == v) break;
                    }
                }
            } else {
                state[top.node] = Black;
                r.order.push_back(top.node);  // everything behind it is already out
                stack.pop_back();
            }
        }
    };
    for (uint32_t root : roots) visit(root);
    for (uint32_t v = 0; v < n; ++v) visit(v);
    std::sort(r.cycle_nodes.begin(), r.cycle_nodes.end());
    r.cycle_nodes.erase(std::unique(r.cycle_nodes.begin(), r.cycle_nodes.end()), r.cycle_nodes.end());
}

}  // namespace

TraversalResult traverse_back_to_front(size_t n, std::span<const uint32_t> offsets,
                                       std::span<const uint32_t> targets, std::span<const uint32_t> roots) {
    TraversalResult r;
    TraversalScratch scratch;
    traverse_into(n, offsets, targets, roots, r, scratch);
    return r;
}

namespace {

// A boundary edge's two faces (indices into shell.boundary) and, for each, its corner off the edge.
struct BoundaryHinge {
    uint32_t face[2];
    uint32_t far[2];  // shell vertex of face[k] not on the edge
};

// The corners of boundary face bf, as the A-buffer draws it.
std::array<uint32_t, 3> face_corners(const Shell& s, const BoundaryFace& bf) {
    const auto& t = s.tets[bf.tet];
    return {t[size_t((bf.face + 1) % 4)], t[size_t((bf.face + 2) % 4)], t[size_t((bf.face + 3) % 4)]};
}

// The hinges of a closed, connected boundary (every edge in exactly two faces, one component);
// false for any other.
bool boundary_hinges(const Shell& s, std::vector<BoundaryHinge>& hinges) {
    hinges.clear();
    const size_t F = s.boundary.size();
    if (F == 0) return false;
    struct Side {
        uint64_t key;
        uint32_t face, far;
        bool operator<(const Side& o) const { return key != o.key ? key < o.key : face < o.face; }
    };
    std::vector<Side> sides;
    sides.reserve(3 * F);
    for (size_t i = 0; i < F; ++i) {
        const std::array<uint32_t, 3> c = face_corners(s, s.boundary[i]);
        for (int e = 0; e < 3; ++e) {
            const uint32_t a = c[size_t(e)], b = c[size_t((e + 1) % 3)];
            sides.push_back(
                {(uint64_t(std::min(a, b)) << 32) | std::max(a, b), uint32_t(i), c[size_t((e + 2) % 3)]});
        }
    }
    std::sort(sides.begin(), sides.end());
    std::vector<uint32_t> parent(F);
    for (size_t i = 0; i < F; ++i) parent[i] = uint32_t(i);
    auto root = [&](uint32_t x) {
        while (parent[x] != x) x = parent[x] = parent[parent[x]];
        return x;
    };
    size_t components = F;
    for (size_t i = 0; i < sides.size();) {
        size_t j = i;
        while (j < sides.size() && sides[j].key == sides[i].key) ++j;
        if (j - i != 2) return false;  // an open or non-manifold edge
        hinges.push_back({{sides[i].face, sides[i + 1].face}, {sides[i].far, sides[i + 1].far}});
        const uint32_t ra = root(sides[i].face), rb = root(sides[i + 1].face);
        if (ra != rb) parent[ra] = rb, --components;
        i = j;
    }
    return components == 1;
}

// Whether every hinge bends inward: each face's far corner on or behind the other face's plane, to
// within the rounding of the coordinates.
bool hinges_convex(const Shell& s, const std::vector<BoundaryHinge>& hinges) {
    for (const BoundaryHinge& h : hinges)
        for (int k = 0; k < 2; ++k) {
            const BoundaryFace& bf = s.boundary[h.face[k]];
            const Plane& pl = s.planes[bf.tet][bf.face];
            const glm::vec3 x = s.vertices[h.far[1 - k]];
            const glm::vec3 a = s.vertices[face_corners(s, bf)[0]];
            const float scale =
                std::max({std::abs(x.x), std::abs(x.y), std::abs(x.z), std::abs(pl.d)}) + glm::length(x - a);
            if (!(glm::dot(pl.n, x) - pl.d <= 4e-6f * scale)) return false;
        }
    return true;
}

}  // namespace

bool shell_is_convex(const Shell& s) {
    std::vector<BoundaryHinge> hinges;
    return boundary_hinges(s, hinges) && hinges_convex(s, hinges);
}

struct VisibilitySorter::Impl {
    VisibilityOrder result;
    std::vector<uint8_t> mpvo_mask;  // bit f: the neighbour across face f is behind this tet
    std::vector<uint32_t> offsets, targets, indegree, roots;
    std::vector<float> depth;
    TraversalResult traversal;
    TraversalScratch traversal_scratch;
    // A-buffer
    struct FaceSetup {
        // The ray's side of each edge is e_i = k_i - o . c_i + d . c'_i, o the ray's origin less the eye:
        // perspective, c'_i the edge's plane through the eye and the rest zero; orthographic (d = f for
        // every ray), k_i = f . (a x b) and c_i = f x (a - b) for the edge's corners a, b less the eye.
        glm::vec3 c0, c1, c2;
        float k0 = 0.0f, k1 = 0.0f, k2 = 0.0f;
        glm::vec3 n;
        float num;  // d - n . eye
        uint32_t tet;
    };
    std::vector<FaceSetup> faces;
    TileBins bins;
    struct Fragment {
        uint32_t pixel;
        float t;
        uint32_t tet;
        uint32_t exit;
        bool operator<(const Fragment& o) const {
            if (pixel != o.pixel) return pixel < o.pixel;
            if (t != o.t) return t < o.t;
            if (exit != o.exit) return exit > o.exit;
            return tet < o.tet;
        }
    };
    struct Scratch {
        std::vector<Fragment> fragments, sorted;
        std::vector<uint32_t> start, cursor;
#if defined(__AVX2__) && defined(__FMA__)
        // The tile's ray directions and origins less the eye, a component an array (8 floats of
        // padding: a row's last group of 8 reads past its end).
        alignas(32) std::array<float, kTileSize * kTileSize + 8> d[3], o[3];
#else
        std::array<glm::vec3, kTileSize * kTileSize> dir, origin;  // origin: less the eye
#endif
    };
    tbb::enumerable_thread_specific<Scratch> scratch;
    std::vector<std::vector<uint64_t>> tile_edges;
    std::vector<size_t> tile_fragments;
    std::vector<uint64_t> edges;
    // shell_is_convex, kept for the shell's topology (its hinges) and geometry (the answer).
    std::vector<BoundaryHinge> hinges;
    bool closed = false, convex = false;
    uint64_t hinges_of = 0, convex_of = 0;
    bool is_convex(const Shell& s) {
        if (s.revision == 0 || s.revision != hinges_of) {
            closed = boundary_hinges(s, hinges);
            hinges_of = s.revision, convex_of = 0;
        }
        if (s.geometry_revision == 0 || s.geometry_revision != convex_of) {
            convex = closed && hinges_convex(s, hinges);
            convex_of = s.geometry_revision;
        }
        return convex;
    }

    // eye: the eye (w = 1) or, for an orthographic view, the direction -f towards the viewer (w = 0: the
    // eye at infinity), in homogeneous coordinates.
    void compute_mpvo(const Shell& s, glm::dvec3 eye, double w) {
        const size_t T = s.tet_count();
        mpvo_mask.assign(T, 0);
        parallel_for(
            T,
            [&](size_t t) {
                uint8_t mask = 0;
                for (int f = 0; f < 4; ++f) {
                    if (s.neighbours[t][f] < 0) continue;
                    const Plane& p = s.planes[t][f];
                    double ne = glm::dot(glm::dvec3(p.n), eye);
                    double side = ne - w * double(p.d);
                    // No relation within a relative 1e-6 of the face's plane: from the eye at a point, of
                    // the terms' size; from the eye at infinity, of the unit normal (an angle of 1e-6
                    // radians from parallel), or the rounding of the two tets' copies of the face's
                    // normal decides, and may close a cycle.
                    double eps = w > 0.0 ? 1e-6 * (std::abs(ne) + std::abs(double(p.d)) + 1e-30) : 1e-6;
                    // The eye inside this tet's half-space: this tet hides its neighbour.
                    if (side < -eps) mask |= uint8_t(1u << f);
                }
                mpvo_mask[t] = mask;
            },
            1024);
    }

    void compute_abuffer(const Shell& s, const Camera& cam) {
        const glm::vec3 e = cam.eye;
        const bool ortho = cam.is_orthographic();
        const size_t F = s.boundary.size();
        faces.resize(F);
        bin_items(bins, cam, F, nullptr, [&](size_t i, PixelRect& rect) {
            const BoundaryFace& bf = s.boundary[i];
            const std::array<uint32_t, 3> corners = face_corners(s, bf);
            glm::vec3 p[3];
            for (int c = 0; c < 3; ++c) p[c] = s.vertices[corners[size_t(c)]];
            glm::vec3 a = p[0] - e, b = p[1] - e, c = p[2] - e;
            const Plane& pl = s.planes[bf.tet][bf.face];
            FaceSetup& fs = faces[i];
            fs.n = pl.n, fs.num = pl.d - glm::dot(pl.n, e), fs.tet = bf.tet;
            if (ortho) {
                const glm::vec3 f = cam.f;
                fs.c0 = glm::cross(f, a - b), fs.c1 = glm::cross(f, b - c), fs.c2 = glm::cross(f, c - a);
                fs.k0 = glm::dot(f, glm::cross(a, b)), fs.k1 = glm::dot(f, glm::cross(b, c)),
                fs.k2 = glm::dot(f, glm::cross(c, a));
            } else {
                fs.c0 = glm::cross(a, b), fs.c1 = glm::cross(b, c), fs.c2 = glm::cross(c, a);
            }
            return pixel_rect(cam, p, 3, rect);
        });
        const int tiles = bins.tile_count();
        tile_edges.resize(size_t(tiles));
        tile_fragments.assign(size_t(tiles), 0);
        parallel_for(size_t(tiles), [&](size_t tile) {
            Scratch& sc = scratch.local();
            auto& frags = sc.fragments;
            frags.clear();
            auto& out = tile_edges[tile];
            out.clear();
            const PixelRect tr = bins.tile_rect(int(tile), cam.width, cam.height);
            const int tw = tr.x1 - tr.x0 + 1, th = tr.y1 - tr.y0 + 1;
#if defined(__AVX2__) && defined(__FMA__)
            for (int y = 0; y < th; ++y)
                for (int x = 0; x < tw; ++x) {
                    const size_t q = size_t(y * tw + x);
                    const glm::vec3 d = cam.ray_dir(tr.x0 + x, tr.y0 + y),
                                    o = cam.ray_origin(tr.x0 + x, tr.y0 + y) - e;
                    for (int c = 0; c < 3; ++c) sc.d[c][q] = d[c], sc.o[c][q] = o[c];
                }
            for (int c = 0; c < 3; ++c)
                for (size_t q = size_t(tw * th); q < size_t(tw * th) + 8; ++q) sc.d[c][q] = sc.o[c][q] = 0.0f;
            // 8 pixels of a face's row at once: the same edge, plane and depth tests as one at a time below.
            for_each_binned_row(bins, tile, tr, [&](uint32_t face, int y, int xa, int xb) {
                const FaceSetup& fs = faces[face];
                using V = __m256;
                auto set = [](float v) { return _mm256_set1_ps(v); };
                auto dot = [&](const V* a, glm::vec3 b) {
                    return _mm256_fmadd_ps(a[2], set(b.z),
                                           _mm256_fmadd_ps(a[1], set(b.y), _mm256_mul_ps(a[0], set(b.x))));
                };
                const V zero = _mm256_setzero_ps();
                const size_t row = size_t(y - tr.y0) * size_t(tw);
                for (int x = xa; x <= xb; x += 8) {
                    const size_t i = row + size_t(x - tr.x0);
                    const V d[3] = {_mm256_loadu_ps(&sc.d[0][i]), _mm256_loadu_ps(&sc.d[1][i]),
                                    _mm256_loadu_ps(&sc.d[2][i])};
                    V e0, e1, e2, num = set(fs.num);
                    if (ortho) {
                        const V o[3] = {_mm256_loadu_ps(&sc.o[0][i]), _mm256_loadu_ps(&sc.o[1][i]),
                                        _mm256_loadu_ps(&sc.o[2][i])};
                        e0 = _mm256_sub_ps(set(fs.k0), dot(o, fs.c0)),
                        e1 = _mm256_sub_ps(set(fs.k1), dot(o, fs.c1)),
                        e2 = _mm256_sub_ps(set(fs.k2), dot(o, fs.c2));
                        num = _mm256_sub_ps(num, dot(o, fs.n));
                    } else {
                        e0 = dot(d, fs.c0), e1 = dot(d, fs.c1), e2 = dot(d, fs.c2);
                    }
                    auto all3 = [&](int op) {
                        return _mm256_and_ps(
                            _mm256_and_ps(_mm256_cmp_ps(e0, zero, op), _mm256_cmp_ps(e1, zero, op)),
                            _mm256_cmp_ps(e2, zero, op));
                    };
                    const V inside =
                        _mm256_andnot_ps(all3(_CMP_EQ_OQ), _mm256_or_ps(all3(_CMP_GE_OQ), all3(_CMP_LE_OQ)));
                    const V den = dot(d, fs.n), t = _mm256_div_ps(num, den);
                    const V keep = _mm256_and_ps(_mm256_and_ps(inside, _mm256_cmp_ps(den, zero, _CMP_NEQ_OQ)),
                                                 _mm256_cmp_ps(t, zero, _CMP_GT_OQ));
                    unsigned bits =
                        unsigned(_mm256_movemask_ps(keep)) & ((1u << std::min(8, xb - x + 1)) - 1u);
                    if (!bits) continue;
                    alignas(32) float tt[8], dd[8];
                    _mm256_store_ps(tt, t), _mm256_store_ps(dd, den);
                    for (; bits; bits &= bits - 1) {
                        const int j = std::countr_zero(bits);
                        frags.push_back({uint32_t(i + size_t(j)), tt[j], fs.tet, dd[j] > 0.0f ? 1u : 0u});
                    }
                }
            });
#else
            for (int y = 0; y < th; ++y)
                for (int x = 0; x < tw; ++x) {
                    sc.dir[size_t(y * tw + x)] = cam.ray_dir(tr.x0 + x, tr.y0 + y);
                    sc.origin[size_t(y * tw + x)] = cam.ray_origin(tr.x0 + x, tr.y0 + y) - e;
                }
            for_each_binned_pixel(bins, tile, tr, [&](uint32_t face, int, int, size_t local) {
                const FaceSetup& fs = faces[face];
                const glm::vec3 d = sc.dir[local];
                float e0, e1, e2, num = fs.num;
                if (ortho) {
                    const glm::vec3 o = sc.origin[local];
                    e0 = fs.k0 - glm::dot(o, fs.c0), e1 = fs.k1 - glm::dot(o, fs.c1),
                    e2 = fs.k2 - glm::dot(o, fs.c2);
                    num -= glm::dot(fs.n, o);
                } else {
                    e0 = glm::dot(d, fs.c0), e1 = glm::dot(d, fs.c1), e2 = glm::dot(d, fs.c2);
                }
                const bool inside = (e0 >= 0 && e1 >= 0 && e2 >= 0) || (e0 <= 0 && e1 <= 0 && e2 <= 0);
                if (!inside || (e0 == 0 && e1 == 0 && e2 == 0)) return;
                const float den = glm::dot(fs.n, d);
                if (den == 0.0f) return;
                const float t = num / den;
                if (!(t > 0.0f)) return;  // clipped at the eye (its plane)
                frags.push_back({uint32_t(local), t, fs.tet, den > 0.0f ? 1u : 0u});
            });
#endif
            tile_fragments[tile] = frags.size();
            // Counting sort by pixel, then each pixel's short list by depth (insertion sort).
            const size_t P = size_t(tw * th);
            sc.start.assign(P + 1, 0);
            for (const Fragment& f : frags) ++sc.start[f.pixel + 1];
            for (size_t q = 0; q < P; ++q) sc.start[q + 1] += sc.start[q];
            sc.sorted.resize(frags.size());
            sc.cursor.assign(sc.start.begin(), sc.start.end() - 1);
            for (const Fragment& f : frags) sc.sorted[sc.cursor[f.pixel]++] = f;
            for (size_t q = 0; q < P; ++q) {
                Fragment* list = sc.sorted.data() + sc.start[q];
                const size_t n = sc.start[q + 1] - sc.start[q];
                for (size_t j = 1; j < n; ++j)
                    for (size_t m = j; m > 0 && list[m] < list[m - 1]; --m) std::swap(list[m], list[m - 1]);
                // Exit of A followed, strictly deeper, by entry of B: B is behind A.
                for (size_t j = 0; j + 1 < n; ++j) {
                    const Fragment &fa = list[j], &fb = list[j + 1];
                    if (fa.exit && !fb.exit && fb.t > fa.t && fa.tet != fb.tet)
                        out.push_back((uint64_t(fa.tet) << 32) | fb.tet);
                }
            }
            std::sort(out.begin(), out.end());
            out.erase(std::unique(out.begin(), out.end()), out.end());
        });
        edges.clear();
        for (auto& te : tile_edges) edges.insert(edges.end(), te.begin(), te.end());
        std::sort(edges.begin(), edges.end());
        edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
        result.stats.abuffer_edges = edges.size();
        result.stats.abuffer_fragments = 0;
        for (size_t n : tile_fragments) result.stats.abuffer_fragments += n;
    }

    // CSR of MPVO bits plus the (sorted) A-buffer edges, and the in-degree of every tet.
    void build_graph(const Shell& s, bool with_abuffer) {
        const size_t T = s.tet_count();
        offsets.assign(T + 1, 0);
        size_t mpvo = 0;
        for (size_t t = 0; t < T; ++t) {
            offsets[t + 1] = uint32_t(std::popcount(mpvo_mask[t]));
            mpvo += offsets[t + 1];
        }
        if (with_abuffer)
            for (uint64_t e : edges) ++offsets[size_t(e >> 32) + 1];
        for (size_t t = 0; t < T; ++t) offsets[t + 1] += offsets[t];
        targets.resize(offsets[T]);
        std::vector<uint32_t>& cursor = indegree;  // reused as a cursor, then as the in-degree
        cursor.assign(offsets.begin(), offsets.end() - 1);
        for (size_t t = 0; t < T; ++t)
            for (int f = 0; f < 4; ++f)
                if (mpvo_mask[t] & (1u << f)) targets[cursor[t]++] = uint32_t(s.neighbours[t][f]);
        if (with_abuffer)
            for (uint64_t e : edges) targets[cursor[size_t(e >> 32)]++] = uint32_t(e & 0xffffffffu);
        indegree.assign(T, 0);
        for (uint32_t v : targets) ++indegree[v];
        result.stats.mpvo_edges = mpvo;
    }

    // Depths of the tets' centroids: squared distances from the eye, or (orthographic) along f.
    void centroid_depths(const Shell& s, const Camera& cam) {
        const glm::vec3 eye = cam.eye;
        const bool ortho = cam.is_orthographic();
        depth.resize(s.tet_count());
        parallel_for(
            s.tet_count(),
            [&](size_t t) {
                glm::vec3 c = 0.25f * (s.vertex(uint32_t(t), 0) + s.vertex(uint32_t(t), 1) +
                                       s.vertex(uint32_t(t), 2) + s.vertex(uint32_t(t), 3));
                depth[t] = ortho ? glm::dot(c - eye, cam.f) : glm::dot(c - eye, c - eye);
            },
            1024);
    }
    // Indices sorted farthest first (ties by index, so the result is deterministic).
    void farthest_first(std::vector<uint32_t>& ids) {
        std::sort(ids.begin(), ids.end(),
                  [&](uint32_t a, uint32_t b) { return depth[a] != depth[b] ? depth[a] > depth[b] : a < b; });
    }
};

VisibilitySorter::VisibilitySorter() : impl_(std::make_unique<Impl>()) {}
VisibilitySorter::~VisibilitySorter() = default;

const VisibilityOrder& VisibilitySorter::sort(const Shell& s, const Camera& cam, SortMethod method) {
    using clock = std::chrono::steady_clock;
    auto ms = [](clock::time_point a, clock::time_point b) {
        return std::chrono::duration<double, std::milli>(b - a).count();
    };
    Impl& m = *impl_;
    SortStats& st = m.result.stats;
    st = SortStats{};
    const size_t T = s.tet_count();
    auto t0 = clock::now();
    if (method == SortMethod::Centroid) {
        m.centroid_depths(s, cam);
        m.result.back_to_front.resize(T);
        for (size_t t = 0; t < T; ++t) m.result.back_to_front[t] = uint32_t(t);
        m.farthest_first(m.result.back_to_front);
        st.ms_total = st.ms_traverse = ms(t0, clock::now());
        return m.result;
    }
    if (cam.is_orthographic())
        m.compute_mpvo(s, -glm::dvec3(cam.f), 0.0);  // the eye at infinity, towards the viewer
    else
        m.compute_mpvo(s, glm::dvec3(cam.eye), 1.0);
    auto t1 = clock::now();
    st.ms_mpvo = ms(t0, t1);
    const bool sx = method == SortMethod::Sxmpvo;
    // A convex shell's rays leave it once and never re-enter: its A-buffer would find no exit->entry
    // relation, so SXMPVO is MPVO's order there, without it.
    st.convex = sx && m.is_convex(s);
    const bool abuffer = sx && !st.convex;
    if (abuffer) m.compute_abuffer(s, cam);
    auto t2 = clock::now();
    st.ms_abuffer = ms(t1, t2);
    m.build_graph(s, abuffer);
    m.roots.clear();
    for (size_t t = 0; t < T; ++t)
        if (m.indegree[t] == 0) m.roots.push_back(uint32_t(t));
    if (!sx) {
        m.centroid_depths(s, cam);
        m.farthest_first(m.roots);
    }
    traverse_into(T, m.offsets, m.targets, m.roots, m.traversal, m.traversal_scratch);
    m.result.back_to_front.swap(m.traversal.order);  // both buffers survive to the next frame
    st.cycles = m.traversal.cycles;
    st.cycle_tets = m.traversal.cycle_nodes;
    auto t3 = clock::now();
    st.ms_traverse = ms(t2, t3);
    st.ms_total = ms(t0, t3);
    return m.result;
}

}  // namespace meso
