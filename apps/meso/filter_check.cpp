// meso filter-check: how far the mip filter's image is from the truth it stands for. A scene seen
// minified (from (7, 5, 8) times --distance, looking at the origin, 256x256 by default) rendered with
// each filter and with level 0 only, against a supersampled reference: level 0, 8x8 rays a pixel,
// two samples a voxel along each ray, box-filtered. PSNR over the covered rectangle; "low-frequency"
// the PSNR after a further 4x4 box filter of both (it sees bias, not noise); the means. With --motion,
// a sequence of frames (the camera turning about the target, or receding from it) and each filter's
// flicker against the reference's: the RMS over pixels and frames of (I_k - I_k-1) - (R_k - R_k-1).
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "cli.h"
#include "meso/atomic_file.h"
#include "meso/image.h"
#include "meso/mesh.h"

namespace meso::app {

namespace {

struct Variant {
    std::string name;
    MipFilter filter;
    int mip_level;  // -1: the footprint's
};

// One variant's frames of the sequence (one frame without motion).
struct Run {
    std::vector<Framebuffer> frames;
    double ms = 0.0;  // the first frame's render time (sort and maps apart)
};

}  // namespace

int run_filter_check(const SceneDescription& described, const FilterCheckFlags& f) {
    if (!(f.distance > 0.0f) || f.distance > 1000.0f) throw Error("--distance", "must be in (0, 1000]");
    if (f.supersample < 1 || f.supersample > 16) throw Error("--supersample", "must be in [1, 16]");
    if (f.motion != "none" && f.motion != "turn" && f.motion != "recede")
        throw Error("--motion", "expected none, turn or recede, got '" + f.motion + "'");
    if (f.frames < 2 || f.frames > 1000) throw Error("--frames", "must be in [2, 1000]");
    if (f.levels < 0 || f.levels > 32) throw Error("--levels", "must be in [0, 32]");
    if (!f.json.empty()) check_output(f.json, {".json"});
    if (!f.images.empty()) {  // before any work
        std::error_code ec;
        std::filesystem::create_directories(f.images, ec);
        if (ec || !std::filesystem::is_directory(f.images))
            throw Error(f.images,
                        "cannot make the folder for --images" + (ec ? ": " + ec.message() : std::string()));
    }
    const SceneDescription& d = described;
    const Progress progress = terminal_progress();
    Scene sc = build_scene(d, progress);
    end_progress();
    // The check's own view, (7, 5, 8) looking at the origin, is made for scenes about unit size (the
    // generators' meshes span about [-1, 1] on their axes). A scene far from that (a mesh in
    // centimetres, one away from the origin) is seen the same way relative to its size: from its
    // centre plus (7, 5, 8) times its scale, the base mesh's bounding box over [-1, 1]^3's (half
    // diagonals). (From (7, 5, 8) a shell a hundred units across fills the view from inside.)
    if (f.default_view && sc.shell.base_vertex_count > 0) {
        const Bounds b = compute_bounds(std::vector<glm::vec3>(
            sc.shell.vertices.begin(), sc.shell.vertices.begin() + sc.shell.base_vertex_count));
        const float scale = 0.5f * glm::length(b.hi - b.lo) / std::sqrt(3.0f);
        if (scale > 4.0f || scale < 0.25f || glm::length(b.centre) > std::sqrt(3.0f) * scale) {
            const Camera& c = sc.camera;
            sc.camera = Camera::look_at(b.centre + scale * glm::vec3(7.0f, 5.0f, 8.0f), b.centre, c.up,
                                        c.fov_degrees, c.width, c.height);
        }
    }
    // The eye at `distance` times its distance from the target. (The default key light, which depends
    // on the view's direction only, is the same from there.)
    const Camera camera0 = turned_camera(sc.camera, 0.0f, f.distance);
    const bool moving = f.motion != "none";
    const int frames = moving ? f.frames : 1;
    // The camera of frame k: turning 0.5 degrees a frame about the up axis, or receding to twice the
    // distance over the sequence.
    auto camera_at = [&](int k) {
        return f.motion == "turn"     ? turned_camera(camera0, 0.5f * float(k))
               : f.motion == "recede" ? turned_camera(camera0, 0.0f, 1.0f + float(k) / float(frames - 1))
                                      : camera0;
    };
    RenderSettings base = sc.settings;
    // Every render gets the maps the test frame gets, so that only the filter differs.
    base.shadows.resolution = shadow_map_resolution(base.shadows, std::max(camera0.width, camera0.height));
    // Printed in this order; rendered matched filter first, so that the pyramid is rebuilt once.
    // (With --levels K, levels 1..K of the matched filter forced after them: which level is biased.)
    std::vector<Variant> variants = {{"paper", MipFilter::Paper, -1},
                                     {"matched", MipFilter::Matched, -1},
                                     {"level 0", MipFilter::Matched, 0}};
    for (int k = 1; k <= std::min(f.levels, sc.volume.level_count() - 1); ++k)
        variants.push_back({"level " + std::to_string(k), MipFilter::Matched, k});
    const int S = f.supersample;
    VisibilitySorter sorter;
    auto renderer = make_cpu_renderer();
    const size_t total = size_t(frames) * (variants.size() + 1);
    size_t done = 0;
    auto render_run = [&](const RenderSettings& settings, MipFilter filter) {
        if (sc.volume.filter != filter) {
            sc.volume.filter = filter;
            build_mip_pyramid(sc.volume);
        }
        Run run;
        for (int k = 0; k < frames; ++k) {
            sc.camera = camera_at(k);
            Framebuffer fb;
            const FrameResult r = render_frame(sc, settings, sorter, *renderer, fb);
            if (k == 0) run.ms = r.stats.ms;
            run.frames.push_back(std::move(fb));
            if (progress) progress("rendering", float(++done) / float(total), "");
        }
        return run;
    };
    RenderSettings reference = base;
    reference.mip_level = 0, reference.spp = S * S, reference.min_samples_per_voxel = 2.0f;
    // (The truth takes every sample N and the floor ask, wherever the pixel stands.)
    reference.max_samples_per_voxel = 0.0f, reference.fewer_samples_below = 0.0f;
    const Run ref = render_run(reference, MipFilter::Matched);
    std::vector<Run> runs(variants.size());
    std::vector<size_t> order = {1, 2};  // (the matched filter's levels together, the paper's last)
    for (size_t v = 3; v < variants.size(); ++v) order.push_back(v);
    order.push_back(0);
    for (const size_t v : order) {
        RenderSettings s = base;
        s.mip_level = variants[v].mip_level;
        runs[v] = render_run(s, variants[v].filter);
    }
    end_progress();
    // The object's rectangle: where the shell's and the objects' vertices project, in any frame.
    std::vector<glm::vec3> points = sc.shell.vertices;
    for (const OpaqueObject& o : sc.objects)
        points.insert(points.end(), o.positions.begin(), o.positions.end());
    // (Points in front of the eye; a shell reaching behind it covers the whole image.)
    float x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
    for (int k = 0; k < frames; ++k) {
        const Camera cam = camera_at(k);
        for (const glm::vec3& p : points) {
            const ScreenPoint q = project(cam, p);
            if (!(q.z > 0.0f)) x0 = y0 = -INFINITY, x1 = y1 = INFINITY;
            x0 = std::min(x0, q.x), y0 = std::min(y0, q.y), x1 = std::max(x1, q.x), y1 = std::max(y1, q.y);
        }
    }
    auto clamped = [](float v, int n) { return int(std::clamp(v, 0.0f, float(n))); };
    const ImageRect rect{clamped(std::floor(x0), camera0.width), clamped(std::floor(y0), camera0.height),
                         clamped(std::ceil(x1) + 1.0f, camera0.width),
                         clamped(std::ceil(y1) + 1.0f, camera0.height)};
    if (rect.empty()) throw Error(d.name.empty() ? "scene" : d.name, "covers no pixel from this view");
    const ImageRect low_rect{rect.x0 / 4, rect.y0 / 4, (rect.x1 + 3) / 4, (rect.y1 + 3) / 4};
    const std::string name = d.name.empty() ? described.mesh : d.name;
    std::printf(
        "meso: filter-check: %s, eye (%g, %g, %g), %dx%d, reference %dx%d rays at level 0, pixels "
        "[%d, %d) x [%d, %d)%s\n",
        name.c_str(), double(camera0.eye.x), double(camera0.eye.y), double(camera0.eye.z), camera0.width,
        camera0.height, S, S, rect.x0, rect.x1, rect.y0, rect.y1,
        moving ? strf(", %d frames (%s)", frames, f.motion.c_str()).c_str() : "");
    std::printf("%-12s %8s %15s %8s %9s%s\n", "filter", "PSNR dB", "low-freq PSNR", "mean", "render ms",
                moving ? "   flicker" : "");
    nlohmann::json rows = nlohmann::json::array();
    const Framebuffer ref_low = box_downsample(ref.frames[0], 4);
    const double ref_mean = mean_rgb_in(ref.frames[0], rect);
    for (size_t v = 0; v < variants.size(); ++v) {
        const Framebuffer& img = runs[v].frames[0];
        const double psnr = psnr_in(img, ref.frames[0], rect);
        const double low = psnr_in(box_downsample(img, 4), ref_low, low_rect);
        const double mean = mean_rgb_in(img, rect);
        double flicker = 0.0;
        if (moving) {  // RMS of the temporal differences' error, over the rectangle and the frames
            double sum = 0.0;
            size_t n = 0;
            for (int k = 1; k < frames; ++k)
                for (int y = rect.y0; y < rect.y1; ++y)
                    for (int x = rect.x0; x < rect.x1; ++x)
                        for (int c = 0; c < 3; ++c) {
                            const double e = double(runs[v].frames[size_t(k)].at(x, y)[c]) -
                                             runs[v].frames[size_t(k) - 1].at(x, y)[c] -
                                             (double(ref.frames[size_t(k)].at(x, y)[c]) -
                                              ref.frames[size_t(k) - 1].at(x, y)[c]);
                            sum += e * e, ++n;
                        }
            flicker = std::sqrt(sum / double(n));
        }
        std::printf("%-12s %8.2f %15.2f %8.4f %9.1f%s\n", variants[v].name.c_str(), psnr, low, mean,
                    runs[v].ms, moving ? strf(" %9.5f", flicker).c_str() : "");
        nlohmann::json row = {{"filter", variants[v].name},
                              {"psnr_db", psnr},
                              {"low_frequency_db", low},
                              {"mean", mean},
                              {"render_ms", runs[v].ms}};
        if (moving) row["flicker"] = flicker;
        rows.push_back(row);
    }
    std::printf("%-12s %8s %15s %8.4f %9.1f\n", "reference", "", "", ref_mean, ref.ms);
    if (!f.images.empty()) {
        auto file = [&](const std::string& what) {
            std::string n = what;
            std::replace(n.begin(), n.end(), ' ', '-');
            return (std::filesystem::path(f.images) / (n + ".png")).string();
        };
        for (size_t v = 0; v < variants.size(); ++v) write_image(runs[v].frames[0], file(variants[v].name));
        write_image(ref.frames[0], file("reference"));
    }
    if (!f.json.empty()) {
        nlohmann::json j = {{"scene", name},
                            {"distance", f.distance},
                            {"width", camera0.width},
                            {"height", camera0.height},
                            {"supersample", S},
                            {"motion", f.motion},
                            {"frames", frames},
                            {"reference_mean", ref_mean},
                            {"rows", rows}};
        write_text_atomically(f.json, j.dump(2) + "\n");
    }
    return 0;
}

}  // namespace meso::app
