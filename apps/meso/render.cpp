// meso render: one frame of a scene to PNG or EXR.
#include <cstdio>

#include "cli.h"
#include "meso/image.h"

namespace meso::app {

int run_render(const SceneDescription& description, const RenderFlags& flags) {
    image_format_for(flags.output);  // refuse an unknown extension or folder before any work
    check_output_folder(flags.output);
    auto renderer = flags.reference ? make_reference_renderer(flags.samples_per_voxel) : make_cpu_renderer();
    const Scene sc = build_scene(description);
    print_notes(sc, false, flags.verbose);
    VisibilitySorter sorter;
    Framebuffer fb;
    const FrameResult frame = render_frame(sc, sorter, *renderer, fb);
    if (frame.order) {
        std::printf("meso: %s\n", sort_summary(frame.order->stats, sc.description.sort).c_str());
        if (frame.order->stats.cycles)
            warn(
                strf("%zu visibility cycles among %zu tets; the pixels they cover are drawn in exact "
                     "per-pixel order",
                     frame.order->stats.cycles, frame.order->stats.cycle_tets.size()));
    }
    const RenderStats& rs = frame.stats;
    write_image(fb, flags.output);
    if (flags.verbose)
        std::printf("meso: render: %llu pixel-tet tests, %llu covered pixels\n",
                    (unsigned long long)rs.pixel_tests, (unsigned long long)rs.covered_pixels);
    std::printf(
        "meso: render %s: %.1f ms, %dx%d, %d samples/segment, %.2f M segments, %.1f M samples "
        "(%.0f M samples/s) -> %s\n",
        renderer->name(), rs.ms, fb.width, fb.height, sc.settings.samples, double(rs.segments) * 1e-6,
        double(rs.samples) * 1e-6, double(rs.samples) / (rs.ms * 1e3), flags.output.c_str());
    if (rs.ms_first_use > 0.0 && flags.verbose)
        std::printf("meso: render: %.1f ms more to build the texture's caches (once per texture)\n",
                    rs.ms_first_use);
    return 0;
}

}  // namespace meso::app
