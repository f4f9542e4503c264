// The CPU renderer (the paper's pipeline): tets binned to tiles in visibility order, each pixel visiting
// them front to back with N samples per segment and early termination.
#include "meso/error.h"
#include "render/cpu/tiled.h"

namespace meso {

namespace {

class CpuRenderer final : public cpu::TiledRenderer {
  public:
    const char* name() const override { return "cpu"; }

  protected:
    const uint32_t* tet_sequence(const FrameInput& in) override {
        if (in.settings.opaque) return nullptr;  // a z-buffer needs no order
        if (in.back_to_front.size() != in.shell.tet_count())
            throw Error("order", "has " + std::to_string(in.back_to_front.size()) + " entries for " +
                                     std::to_string(in.shell.tet_count()) + " tets");
        front_to_back_.assign(in.back_to_front.rbegin(), in.back_to_front.rend());
        return front_to_back_.data();
    }

    void march_tile(const FrameInput& in, size_t tile, const PixelRect& tr, cpu::TileScratch& sc,
                    cpu::TileCounters& counters) override {
        const RenderSettings& s = in.settings;
        for_each_tet_pixel(tile, tr, [&](uint32_t t, size_t i) {
            if (!s.opaque && sc.alpha[i] > s.termination) return;
            ++counters.tests;
            float t_in, t_out;
            if (cpu::tet_segment(tets_[t], sc.dir[i], sc.t_limit[i], t_in, t_out))
                march_segment(in, t, i, t_in, t_out, s.samples, sc, counters);
        });
    }

  private:
    std::vector<uint32_t> front_to_back_;
};

}  // namespace

std::unique_ptr<Renderer> make_cpu_renderer() {
    return std::make_unique<CpuRenderer>();
}

}  // namespace meso
