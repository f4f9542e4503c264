// meso bench: the paper's Table 1 on this machine: each scene rendered K times after a warm-up, median
// stage times, fps against the paper's, PSNR against the exact reference, the oracle's order errors.
#include <unistd.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>

#include "cli.h"
#include "meso/atomic_file.h"
#include "meso/image.h"

namespace meso::app {

namespace {

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0.0 : v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

}  // namespace

int run_bench(const BenchFlags& bo) {
    if (bo.repeat < 1 || bo.repeat > 1000) throw Error("--repeat", "must be in [1, 1000]");
    if (!bo.json.empty() && std::filesystem::path(bo.json).extension() != ".json")
        throw Error(bo.json, "expected a .json file");
    ShadowMode shadow_mode;
    try {
        shadow_mode = parse_shadow_mode(bo.shadows);
    } catch (const Error& e) {
        throw Error("--shadows", e.problem());
    }
    const bool shadows = shadow_mode != ShadowMode::None;
    std::optional<MipFilter> filter;
    if (!bo.filter.empty()) try {
            filter = parse_mip_filter(bo.filter);
        } catch (const Error& e) {
            throw Error("--filter", e.problem());
        }
    const std::vector<std::string> files = bo.scenes.empty() ? project_scenes("table1-") : bo.scenes;
    if (bo.backend != "cpu")
        std::printf("meso: bench on %s\n", make_backend(bo.backend)->description().c_str());
    nlohmann::json rows = nlohmann::json::array();
    std::printf("%-20s %9s %11s %4s %8s %8s %9s %7s %7s %7s %8s %12s", "scene", "triangles", "texture", "N",
                "shell ms", "sort ms", "render ms", "fps", "paper", "ratio", "PSNR dB", "order errors");
    // With --shadows: the same frame with the lights' maps, alternated with the plain one (this machine
    // is noisy): the maps' time, the shadowed render's, and what both add to the plain frame.
    if (shadows) std::printf(" %7s %8s %9s %6s %7s", "modes", "map ms", "lit ms", "+%", "fps");
    std::printf("\n");
    for (size_t f = 0; f < files.size(); ++f) {
        SceneDescription d;
        read_scene_file(files[f], d);
        d.view.width = bo.width, d.view.height = bo.height;
        if (bo.min_samples_per_voxel >= 0.0f) d.render.min_samples_per_voxel = bo.min_samples_per_voxel;
        if (bo.max_samples_per_voxel >= 0.0f) d.render.max_samples_per_voxel = bo.max_samples_per_voxel;
        if (bo.fewer_samples_below >= 0.0f) d.render.fewer_samples_below = bo.fewer_samples_below;
        if (filter) d.filter = *filter;
        const std::string name = d.name.empty() ? std::filesystem::path(files[f]).stem().string() : d.name;
        const bool tty = ::isatty(::fileno(stderr));
        if (tty) std::fprintf(stderr, "meso: bench [%zu/%zu] %s...\r", f + 1, files.size(), name.c_str());
        Scene sc = build_scene(d);
        RenderSettings settings = sc.settings, lit = sc.settings;
        settings.shadows.mode = ShadowMode::None;
        lit.shadows.mode = shadow_mode;
        const bool animated = sc.animated();
        VisibilitySorter sorter;
        auto renderer = make_backend(bo.backend);
        Framebuffer fb;
        std::vector<double> shell_ms, sort_ms, render_ms, map_ms, lit_ms;
        uint64_t samples_taken = 0;
        std::string modes;  // each light's, as the maps resolve Auto
        for (size_t l = 0; shadows && l < lit.lights.size(); ++l)
            modes += std::string(modes.empty() ? "" : ",") + to_string(meso::shadow_mode(lit, l));
        for (int k = 0; k <= bo.repeat; ++k) {  // frame 0 warms up
            // Nothing precomputed: an animated scene posed at its frame's time (24 fps), else the
            // shell recomputed from the mesh as it stands.
            const double ms_shell = animated ? pose_scene(sc, float(k) / 24.0f) : update_scene_geometry(sc);
            const FrameResult frame = render_frame(sc, settings, sorter, *renderer, fb);
            if (shadows) {
                Framebuffer shadowed;
                const FrameResult f2 = render_frame(sc, lit, sorter, *renderer, shadowed);
                if (k > 0) map_ms.push_back(f2.shadow_ms), lit_ms.push_back(f2.stats.ms);
            }
            if (k == 0) continue;
            shell_ms.push_back(ms_shell), sort_ms.push_back(frame.sort_ms),
                render_ms.push_back(frame.stats.ms);
            samples_taken = frame.stats.samples;
        }
        double psnr = NAN;
        if (bo.reference) {
            Framebuffer ref;
            make_reference_renderer()->render({sc.shell, sc.volume, sc.camera, {}, settings}, ref);
            psnr = compare_images(fb, ref).psnr;
        }
        // The oracle on SXMPVO's order at this view (opaque scenes render without one, but the bar is the
        // same): violating pixels, and pixels where tets overlap (a self-intersecting mesh).
        const OrderCheck oc = check_order(sc.shell, sc.camera,
                                          sorter.sort(sc.shell, sc.camera, SortMethod::Sxmpvo).back_to_front);
        const double sh = median(shell_ms), so_ = median(sort_ms), re = median(render_ms);
        const double fps = 1000.0 / (sh + so_ + re);
        const VolumeLevel& l0 = sc.volume.base();
        const std::string tex =
            std::to_string(l0.nx) + "x" + std::to_string(l0.ny) + "x" + std::to_string(l0.nz);
        const size_t triangles = 4 * sc.shell.tet_count();  // as the paper counts: tets x 4 faces
        if (tty) std::fprintf(stderr, "\33[2K\r");
        const std::string order_errors =
            std::to_string(oc.violating_pixels) +
            (oc.overlap_pixels ? " (+" + std::to_string(oc.overlap_pixels) + " ov)" : std::string());
        // "15+": at least N per segment, more where a floor on the density asks for them; "15-": at most,
        // fewer where a ceiling does ("15+-": both).
        const std::string n_text = std::to_string(settings.samples) +
                                   (settings.min_samples_per_voxel > 0.0f ? "+" : "") +
                                   (settings.max_samples_per_voxel > 0.0f ? "-" : "");
        const PaperFigures& paper = d.paper;
        // A scene without the paper's figures (not of Table 1), or run without the reference: "-".
        auto figure = [](double v, const char* format) { return std::isfinite(v) ? strf(format, v) : "-"; };
        std::printf("%-20s %9zu %11s %4s %8.1f %8.1f %9.1f %7.2f %7s %7s %8s %12s", name.c_str(), triangles,
                    tex.c_str(), n_text.c_str(), sh, so_, re, fps,
                    figure(paper.fps > 0 ? paper.fps : NAN, "%.1f").c_str(),
                    figure(paper.fps > 0 ? fps / paper.fps : NAN, "%.2f").c_str(),
                    figure(psnr, "%.1f").c_str(), order_errors.c_str());
        const double mp = median(map_ms), li = median(lit_ms);
        const double added = 100.0 * (mp + li - re) / (sh + so_ + re),
                     fps_lit = 1000.0 / (sh + so_ + mp + li);
        if (shadows) std::printf(" %7s %8.1f %9.1f %5.0f%% %7.2f", modes.c_str(), mp, li, added, fps_lit);
        std::printf("\n");
        std::fflush(stdout);
        rows.push_back({{"scene", name},
                        {"file", files[f]},
                        {"triangles", triangles},
                        {"paper_triangles", paper.triangles},
                        {"texture", tex},
                        {"samples", settings.samples},
                        {"min_samples_per_voxel", settings.min_samples_per_voxel},
                        {"max_samples_per_voxel", settings.max_samples_per_voxel},
                        {"fewer_samples_below", settings.fewer_samples_below},
                        {"samples_taken", samples_taken},
                        {"shell_ms", sh},
                        {"sort_ms", so_},
                        {"render_ms", re},
                        {"fps", fps},
                        {"paper_fps", paper.fps},
                        {"psnr_db", std::isfinite(psnr) ? nlohmann::json(psnr) : nlohmann::json()},
                        {"order_violating_pixels", oc.violating_pixels},
                        {"order_overlap_pixels", oc.overlap_pixels},
                        {"shadows", shadows ? nlohmann::json({{"modes", modes},
                                                              {"map_ms", mp},
                                                              {"render_ms", li},
                                                              {"added_percent", added},
                                                              {"fps", fps_lit}})
                                            : nlohmann::json()},
                        {"backend", bo.backend},
                        {"width", bo.width},
                        {"height", bo.height},
                        {"repeat", bo.repeat}});
    }
    if (!bo.json.empty()) write_text_atomically(bo.json, rows.dump(1) + "\n");
    return 0;
}

}  // namespace meso::app
