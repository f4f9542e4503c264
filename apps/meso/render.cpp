// meso render: one frame of a scene to PNG, JPEG or EXR; or a turntable of frames around it.
#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>

#include <cmath>
#include <cstdio>

#include "cli.h"
#include "meso/image.h"

namespace meso::app {

namespace {

// The scene's camera turned by `degrees` about its up axis through the target (a turntable: camera
// and default key light go round together, as if the object turned in front of them).
void turn_view(Scene& sc, const Camera& start, float degrees) {
    const glm::vec3 axis = glm::normalize(start.up);
    const glm::vec3 d = start.eye - start.target;
    const float a = glm::radians(degrees), ca = std::cos(a), sa = std::sin(a);
    // Rodrigues' rotation of the offset from the target.
    const glm::vec3 rotated = d * ca + glm::cross(axis, d) * sa + axis * glm::dot(axis, d) * (1.0f - ca);
    const glm::vec3 eye = start.target + rotated;
    sc.camera =
        start.is_orthographic()
            ? Camera::orthographic(eye, start.target, start.up, start.ortho_height, start.width, start.height)
            : Camera::look_at(eye, start.target, start.up, start.fov_degrees, start.width, start.height);
    if (sc.description.render.lights.empty()) sc.settings.lights = {default_key_light(sc.camera)};
}

}  // namespace

int run_render(const SceneDescription& description, const RenderFlags& flags) {
    // Refuse a bad output (extension, folder, pattern) or flag before any work.
    check_output(flags.output, {".png", ".exr", ".jpg", ".jpeg"});
    const bool pattern = has_frame_pattern(flags.output);
    if (flags.turntable < 0 || flags.turntable > 100000)
        throw Error("--turntable",
                    "must be a frame count in [1, 100000], got " + std::to_string(flags.turntable));
    if (flags.turntable > 0 && !pattern)
        throw Error("--turntable", "-o needs a frame number in its name, e.g. -o frame_%04d.png");
    if (flags.quality < 1 || flags.quality > 100)
        throw Error("--quality", "must be in [1, 100], got " + std::to_string(flags.quality));
    auto renderer = flags.reference ? make_reference_renderer(flags.samples_per_voxel) : make_cpu_renderer();
    Scene sc = build_scene(description, terminal_progress());
    print_notes(sc, false, flags.verbose);
    VisibilitySorter sorter;
    Framebuffer fb;
    const Camera start = sc.camera;
    const int frames = std::max(1, flags.turntable);
    ImageWriteOptions write;
    write.jpeg_quality = flags.quality;
    for (int k = 0; k < frames; ++k) {
        if (flags.turntable > 0) turn_view(sc, start, 360.0f * float(k) / float(frames));
        const std::string path = pattern ? frame_path(flags.output, k) : flags.output;
        const FrameResult frame = render_frame(sc, sorter, *renderer, fb);
        if (frame.order && (k == 0 || flags.verbose)) {
            std::printf("meso: %s\n", sort_summary(frame.order->stats, sc.description.sort).c_str());
            if (frame.order->stats.cycles)
                warn(
                    strf("%zu visibility cycles among %zu tets; the pixels they cover are drawn in exact "
                         "per-pixel order",
                         frame.order->stats.cycles, frame.order->stats.cycle_tets.size()));
        }
        const RenderStats& rs = frame.stats;
        write_image(fb, path, write);
        if (flags.verbose)
            std::printf("meso: render: %llu pixel-tet tests, %llu covered pixels\n",
                        (unsigned long long)rs.pixel_tests, (unsigned long long)rs.covered_pixels);
        const std::string which = frames > 1 ? strf(" frame %d/%d", k + 1, frames) : "";
        const std::string rays = sc.settings.spp > 1 ? strf(", %d rays/pixel", sc.settings.spp) : "";
        std::printf(
            "meso: render %s%s: %.1f ms, %dx%d%s, %d samples/segment, %.2f M segments, %.1f M samples "
            "(%.0f M samples/s) -> %s\n",
            renderer->name(), which.c_str(), rs.ms, fb.width, fb.height, rays.c_str(), sc.settings.samples,
            double(rs.segments) * 1e-6, double(rs.samples) * 1e-6, double(rs.samples) / (rs.ms * 1e3),
            path.c_str());
        if (rs.ms_first_use > 0.0 && flags.verbose)
            std::printf("meso: render: %.1f ms more to build the texture's caches (once per texture)\n",
                        rs.ms_first_use);
    }
    return 0;
}

}  // namespace meso::app
