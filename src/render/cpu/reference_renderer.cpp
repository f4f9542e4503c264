// The exact reference renderer (DESIGN section 10): no global sort; every pixel intersects its ray with
// every tet that may cover it, sorts the segments by entry depth, and samples each one at a spacing tied
// to the voxel size. Same shading, same level of detail, same compositing as the CPU renderer, so that
// what differs is only the order (exact here) and the sample count (dense here).
#include <algorithm>
#include <cmath>

#include "meso/error.h"
#include "render/cpu/tiled.h"

namespace meso {

namespace {

class ReferenceRenderer final : public cpu::TiledRenderer {
  public:
    explicit ReferenceRenderer(float samples_per_voxel) : samples_per_voxel_(samples_per_voxel) {
        own_sample_counts_ = true;
    }
    const char* name() const override { return "reference"; }
    bool needs_order(const RenderSettings&) const override { return false; }  // exact per pixel

  protected:
    const uint32_t* tet_sequence(const FrameInput&) override { return nullptr; }

    // Level-0 voxels crossed along the ray, times the samples wanted per voxel.
    int segment_samples(const FrameInput& in, const cpu::TileScratch& sc, uint32_t t, size_t i, float t_in,
                        float t_out) const override {
        const VolumeLevel& l0 = in.volume.base();
        const glm::vec3 res(float(l0.nx), float(l0.ny), float(l0.nz));
        const float voxels = (t_out - t_in) * glm::length(res * (tets_[t].A * sc.dir(i)));
        return int(std::clamp(std::ceil(samples_per_voxel_ * voxels), 1.0f, 4096.0f));
    }

    void march_tile(const FrameInput& in, size_t tile, const PixelRect& tr, cpu::TileScratch& sc,
                    cpu::TileCounters& counters) override {
        march_exact(in, tile, tr, sc, counters, nullptr, [&](uint32_t t, size_t i, float t_in, float t_out) {
            return segment_samples(in, sc, t, i, t_in, t_out);
        });
    }

  private:
    float samples_per_voxel_;
};

}  // namespace

std::unique_ptr<Renderer> make_reference_renderer(float samples_per_voxel) {
    if (!(samples_per_voxel > 0.0f && samples_per_voxel <= 64.0f))
        throw Error("samples_per_voxel", "must be in (0, 64]");
    return std::make_unique<ReferenceRenderer>(samples_per_voxel);
}

}  // namespace meso
