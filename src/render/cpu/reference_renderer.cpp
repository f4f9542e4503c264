// The exact reference renderer (DESIGN section 10): no global sort; every pixel intersects its ray with
// every tet that may cover it, sorts the segments by entry depth, and samples each one at a spacing tied
// to the voxel size. Same shading, same level of detail, same compositing as the CPU renderer, so that
// what differs is only the order (exact here) and the sample count (dense here).
#include <algorithm>
#include <cmath>

#include "render/cpu/tiled.h"

namespace meso {

namespace {

class ReferenceRenderer final : public cpu::TiledRenderer {
  public:
    explicit ReferenceRenderer(float samples_per_voxel) : samples_per_voxel_(samples_per_voxel) {}
    const char* name() const override { return "reference"; }

  protected:
    const uint32_t* tet_sequence(const FrameInput&) override { return nullptr; }

    void march_tile(const FrameInput& in, size_t tile, const PixelRect& tr, cpu::TileScratch& sc,
                    cpu::TileCounters& counters) override {
        const VolumeLevel& l0 = in.volume.base();
        const glm::vec3 res(float(l0.nx), float(l0.ny), float(l0.nz));
        auto& hits = hits_.local();
        hits.resize(size_t(cpu::kTilePixels));
        for (auto& h : hits) h.clear();
        for_each_tet_pixel(tile, tr, [&](uint32_t t, size_t i) {
            ++counters.tests;
            float t_in, t_out;
            if (cpu::tet_segment(tets_[t], sc.dir[i], sc.t_limit[i], t_in, t_out))
                hits[i].push_back({t_in, t_out, t});
        });
        for (size_t i = 0; i < hits.size(); ++i) {
            auto& h = hits[i];
            std::sort(h.begin(), h.end(), [](const Hit& a, const Hit& b) {
                return a.t_in != b.t_in ? a.t_in < b.t_in : a.tet < b.tet;
            });
            for (const Hit& hit : h) {
                if (in.settings.opaque ? hit.t_in >= sc.t_limit[i] : sc.alpha[i] > in.settings.termination)
                    break;
                const float t_out = std::min(hit.t_out, sc.t_limit[i]);
                // Level-0 voxels crossed along the ray, times the samples wanted per voxel.
                const float voxels = (t_out - hit.t_in) * glm::length(res * (tets_[hit.tet].A * sc.dir[i]));
                const int n = int(std::clamp(std::ceil(samples_per_voxel_ * voxels), 1.0f, 4096.0f));
                march_segment(in, hit.tet, i, hit.t_in, t_out, n, sc, counters);
            }
        }
    }

  private:
    struct Hit {
        float t_in, t_out;
        uint32_t tet;
    };
    float samples_per_voxel_;
    tbb::enumerable_thread_specific<std::vector<std::vector<Hit>>> hits_;
};

}  // namespace

std::unique_ptr<Renderer> make_reference_renderer(float samples_per_voxel) {
    return std::make_unique<ReferenceRenderer>(samples_per_voxel);
}

}  // namespace meso
