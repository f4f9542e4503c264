// The CPU renderer (the paper's pipeline): tets binned to tiles in visibility order (opaque mode: nearest
// first), each pixel visiting them front to back with N samples per segment and early termination, runs
// of 8 pixels of a row at once in SIMD lanes where it can.
#include <algorithm>
#include <utility>

#include "core/parallel.h"
#include "meso/error.h"
#include "meso/visibility.h"
#include "render/cpu/tiled.h"

namespace meso {

namespace {

class CpuRenderer final : public cpu::TiledRenderer {
  public:
    const char* name() const override { return "cpu"; }

  protected:
    const uint32_t* tet_sequence(const FrameInput& in) override {
        if (in.settings.opaque) {
            // A z-buffer needs no order, but nearer tets first let the first hit clip the segments
            // behind it: MPVONC's order (the tets across each shared face in order; cheap, and where
            // it is wrong only slower, never a different image).
            const VisibilityOrder& o = sorter_.sort(in.shell, in.camera, SortMethod::Mpvonc);
            front_to_back_.assign(o.back_to_front.rbegin(), o.back_to_front.rend());
            return front_to_back_.data();
        }
        if (in.back_to_front.size() != in.shell.tet_count())
            throw Error("order", "has " + std::to_string(in.back_to_front.size()) + " entries for " +
                                     std::to_string(in.shell.tet_count()) + " tets");
        front_to_back_.assign(in.back_to_front.rbegin(), in.back_to_front.rend());
        return front_to_back_.data();
    }

    void march_tile(const FrameInput& in, size_t tile, const PixelRect& tr, cpu::TileScratch& sc,
                    cpu::TileCounters& counters) override {
        const RenderSettings& s = in.settings;
        // Pixels that tets on a visibility cycle may cover get the exact per-pixel order (DESIGN
        // section 4, beyond the paper), so a cycle never shows as an artefact.
        auto& mask = masks_.local();
        bool any_exact = false;
        if (!s.opaque && !in.exact_tets.empty()) {
            mask.fill(0);
            const int tw = tr.x1 - tr.x0 + 1;
            for (uint32_t t : in.exact_tets) {
                if (t >= tet_bins_.rects.size() || !tet_bins_.visible[t]) continue;
                const PixelRect& r = tet_bins_.rects[t];
                for (int y = std::max(r.y0, tr.y0); y <= std::min(r.y1, tr.y1); ++y)
                    for (int x = std::max(r.x0, tr.x0); x <= std::min(r.x1, tr.x1); ++x) {
                        mask[size_t(y - tr.y0) * size_t(tw) + size_t(x - tr.x0)] = 1;
                        any_exact = true;
                    }
            }
        }
        auto one_pixel = [&](uint32_t t, size_t i) {
            float t_in, t_out;
            if (cpu::pixel_segment(tets_[t], sc, i, t_in, t_out))
                march_segment(in, t, i, t_in, t_out, s.samples, sc, counters);
        };
        // Runs of up to 8 pixels of a row through each tet in 8 lanes where the packets can take them,
        // else pixel by pixel; rows narrowed to the tet's projected span.
        const bool packets = s.packets && cpu::kPackets && (s.opaque || !in.volume.emissive());
        // A semi-transparent packet costs about what a few pixels one by one cost: small tets (a dense
        // mesh, a small image) leave most lanes empty, and those go one by one. (An opaque one with
        // two lanes is still cheaper than their two one-pixel marches.)
        constexpr int kFewLanes = 2;
        // Pixels whose ray ends (at the base, or opaque mode's hit) surely before the tet need nothing.
        auto wanted = [&](size_t i, float z_near) {
            return !(any_exact && mask[i]) && (s.opaque || sc.alpha[i] <= s.termination) &&
                   !cpu::surely_behind(sc.limit_depth(i), z_near);
        };
        // wanted() of the n <= 8 pixels from i0, as bits.
        auto wanted8 = [&](size_t i0, int n, float z_near) {
            unsigned lanes = 0;
#if defined(MESO_SIMD8)
            if (n == 8 && !any_exact) {  // (the same tests in 8 lanes)
                const __m256 limit =
                    _mm256_mul_ps(_mm256_loadu_ps(&sc.t_limit[i0]), _mm256_loadu_ps(&sc.depth_per_t[i0]));
                __m256 on = _mm256_cmp_ps(limit, _mm256_set1_ps(z_near), _CMP_NLT_UQ);  // !surely_behind
                if (!s.opaque)
                    on = _mm256_and_ps(on, _mm256_cmp_ps(_mm256_loadu_ps(&sc.alpha[i0]),
                                                         _mm256_set1_ps(s.termination), _CMP_LE_OQ));
                return unsigned(_mm256_movemask_ps(on));
            }
#endif
            for (int l = 0; l < n; ++l)
                if (wanted(i0 + size_t(l), z_near)) lanes |= 1u << l;
            return lanes;
        };
        // Opaque tets whose texture box holds no dense cell on the levels they are seen at find nothing.
        const bool skip_clear = s.opaque && !(s.min_samples_per_voxel > 0.0f);
        for_each_tet_row(
            tile, tr,
            [&](uint32_t t, size_t row, int x0, int x1) {
                const float z_near = tets_[t].z_near;
                for (int x = x0; x <= x1; x += packets ? 8 : 1) {
                    const size_t i0 = row + size_t(x - x0);
                    if (!packets) {
                        if (wanted(i0, z_near)) ++counters.tests, one_pixel(t, i0);
                        continue;
                    }
                    const unsigned lanes = wanted8(i0, std::min(8, x1 - x + 1), z_near);
                    if (!lanes) continue;
                    if (!s.opaque && __builtin_popcount(lanes) <= kFewLanes) {  // cheaper one by one
                        for (unsigned rest = lanes; rest; rest &= rest - 1)
                            ++counters.tests, one_pixel(t, i0 + size_t(__builtin_ctz(rest)));
                        continue;
                    }
                    counters.tests += uint64_t(__builtin_popcount(lanes));
                    const unsigned left = s.opaque ? opaque_packet(in, t, i0, lanes, sc, counters)
                                                   : march_packet(in, t, i0, lanes, sc, counters);
                    for (unsigned rest = left; rest; rest &= rest - 1) {
                        const int l = __builtin_ctz(rest);
                        one_pixel(t, i0 + size_t(l));
                    }
                }
            },
            sc.far_depth, skip_clear ? &in : nullptr);
        if (any_exact)
            march_exact(in, tile, tr, sc, counters, mask.data(),
                        [&](uint32_t, size_t, float, float) { return s.samples; });
    }

  private:
    std::vector<uint32_t> front_to_back_;
    VisibilitySorter sorter_;
    tbb::enumerable_thread_specific<std::array<uint8_t, cpu::kTilePixels>> masks_;
};

}  // namespace

std::unique_ptr<Renderer> make_cpu_renderer() {
    return std::make_unique<CpuRenderer>();
}

}  // namespace meso
