// The ray-order oracle (DESIGN section 4): independent of any sort, it intersects each pixel's ray with
// every tet that may cover the pixel and checks the drawing positions along the ray.
#include <tbb/enumerable_thread_specific.h>
#include <glm/geometric.hpp>

#include <algorithm>
#include <atomic>
#include <mutex>

#include "core/parallel.h"
#include "meso/error.h"
#include "meso/visibility.h"
#include "view/binning.h"

namespace meso {

void exact_tet_segment(const std::array<Plane, 4>& planes, const glm::dvec3& eye, const glm::dvec3& dir,
                       double& t_in, double& t_out) {
    t_in = 0.0, t_out = INFINITY;
    for (int f = 0; f < 4 && t_in < t_out; ++f) {
        const glm::dvec3 n(planes[size_t(f)].n);
        const double den = glm::dot(n, dir), num = double(planes[size_t(f)].d) - glm::dot(n, eye);
        if (den > 0)
            t_out = std::min(t_out, num / den);
        else if (den < 0)
            t_in = std::max(t_in, num / den);
        else if (num < 0)
            t_out = -INFINITY;
    }
}

OrderCheck check_order(const Shell& s, const Camera& cam, std::span<const uint32_t> order) {
    const size_t T = s.tet_count();
    if (order.size() != T)
        throw Error("order",
                    "has " + std::to_string(order.size()) + " entries for " + std::to_string(T) + " tets");
    std::vector<uint32_t> position(T, UINT32_MAX);
    for (size_t i = 0; i < T; ++i) {
        if (order[i] >= T || position[order[i]] != UINT32_MAX)
            throw Error("order", "is not a permutation of the tets");
        position[order[i]] = uint32_t(i);
    }
    TileBins bins;
    bin_items(bins, cam, T, nullptr, [&](size_t t, PixelRect& r) {
        glm::vec3 p[4];
        for (int c = 0; c < 4; ++c) p[c] = s.vertex(uint32_t(t), c);
        return pixel_rect(cam, p, 4, r);
    });
    struct Hit {
        double t_in, t_out;
        uint32_t pos, tet;
    };
    struct Local {
        std::vector<std::vector<Hit>> hits;  // per pixel of the tile
        size_t covered = 0, violating = 0, overlap = 0, segments = 0;
        std::vector<OrderCheck::Pixel> first;
        std::vector<OrderCheck::Overlap> first_overlaps;
    };
    tbb::enumerable_thread_specific<Local> locals;
    parallel_for(size_t(bins.tile_count()), [&](size_t tile) {
        Local& L = locals.local();
        L.hits.resize(size_t(kTileSize) * kTileSize);
        for (auto& h : L.hits) h.clear();
        const PixelRect tr = bins.tile_rect(int(tile), cam.width, cam.height);
        for_each_binned_pixel(bins, tile, tr, [&](uint32_t t, int x, int y, size_t i) {
            double t_in, t_out;
            exact_tet_segment(s.planes[t], glm::dvec3(cam.ray_origin(x, y)), glm::dvec3(cam.ray_dir(x, y)),
                              t_in, t_out);
            // Segments of no length (a ray along an edge) draw nothing and have no order.
            if (t_out - t_in > 1e-6 * std::max(1.0, t_out))
                L.hits[i].push_back({t_in, t_out, position[t], t});
        });
        const int tw = tr.x1 - tr.x0 + 1;
        for (int y = tr.y0; y <= tr.y1; ++y)
            for (int x = tr.x0; x <= tr.x1; ++x) {
                auto& h = L.hits[size_t(y - tr.y0) * size_t(tw) + size_t(x - tr.x0)];
                if (h.empty()) continue;
                ++L.covered;
                L.segments += h.size();
                std::sort(h.begin(), h.end(), [](const Hit& a, const Hit& b) { return a.t_in < b.t_in; });
                bool overlap = false, wrong = false;
                for (size_t i = 0; i + 1 < h.size(); ++i) {
                    if (!overlap && h[i + 1].t_in < h[i].t_out - 1e-5 * std::max(1.0, h[i].t_out)) {
                        overlap = true;
                        if (L.first_overlaps.size() < 16)
                            L.first_overlaps.push_back({x, y, {h[i].tet, h[i + 1].tet}});
                    }
                    if (h[i + 1].pos >= h[i].pos) wrong = true;  // the one in front must be drawn later
                }
                if (overlap)
                    ++L.overlap;
                else if (wrong) {
                    ++L.violating;
                    if (L.first.size() < 16) L.first.push_back({x, y});
                }
            }
    });
    OrderCheck c;
    for (auto& L : locals) {
        c.covered_pixels += L.covered, c.violating_pixels += L.violating, c.overlap_pixels += L.overlap;
        c.segments += L.segments;
        c.first_violations.insert(c.first_violations.end(), L.first.begin(), L.first.end());
        c.first_overlaps.insert(c.first_overlaps.end(), L.first_overlaps.begin(), L.first_overlaps.end());
    }
    const auto scan_order = [](auto& a, auto& b) { return a.y != b.y ? a.y < b.y : a.x < b.x; };
    std::sort(c.first_violations.begin(), c.first_violations.end(), scan_order);
    if (c.first_violations.size() > 16) c.first_violations.resize(16);
    std::sort(c.first_overlaps.begin(), c.first_overlaps.end(), scan_order);
    if (c.first_overlaps.size() > 16) c.first_overlaps.resize(16);
    return c;
}

}  // namespace meso
