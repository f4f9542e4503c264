// The `meso` command: render, shell, sort. All errors end here as one line on stderr:
// "meso: <input>: <problem>", and a non-zero exit.
#include <tbb/global_control.h>
#include <unistd.h>
#include <CLI/CLI.hpp>
#include <glm/geometric.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>

#include "meso/atomic_file.h"
#include "meso/camera.h"
#include "meso/error.h"
#include "meso/image.h"
#include "meso/mesh.h"
#include "meso/render.h"
#include "meso/shell.h"
#include "meso/visibility.h"
#include "meso/volume.h"
#include "meso/vtu.h"
#include "options.h"

namespace {

using namespace meso;
using namespace meso::app;
using Clock = std::chrono::steady_clock;

std::string strf(const char* format, ...) {
    char buffer[1024];
    va_list args;
    va_start(args, format);
    std::vsnprintf(buffer, sizeof buffer, format, args);
    va_end(args);
    return buffer;
}
double ms_since(Clock::time_point t) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

glm::vec3 vec3_arg(const std::string& text, const std::string& what) {
    auto v = parse_numbers(text, 3, what);
    return glm::vec3(float(v[0]), float(v[1]), float(v[2]));
}

std::string scene_file_arg;  // the scene file, applied before parsing (see main)

void add_scene_options(CLI::App* app, SceneOptions& o) {
    app->add_option("scene", scene_file_arg,
                    "Scene file (.json, docs/scene-format.md); options given on the command "
                    "line override its values");
    std::string meshes;
    for (const auto& n : mesh_generator_names()) meshes += (meshes.empty() ? "" : ", ") + n;
    app->add_option("--mesh", o.mesh,
                    "Base mesh: a generator spec (" + meshes +
                        "; e.g. sphere:segments=64) or a mesh file (OBJ, PLY, STL, glTF/GLB, Collada, ...)")
        ->capture_default_str();
    std::string textures;
    for (const auto& n : texture_generator_names()) textures += (textures.empty() ? "" : ", ") + n;
    app->add_option("--texture", o.texture,
                    "3D texture generator spec NAME[:key=value...]; generators: " + textures +
                        " (meso textures lists their keys)")
        ->capture_default_str();
    app->add_option("--thickness", o.thickness,
                    "Shell height along the vertex normals, in mesh units "
                    "(default: 5% of the mesh's bounding radius, 12% for the default fur sphere, "
                    "fitted where the shell would fold as with --fit-thickness)");
    app->add_option("--unit-length", o.unit_length,
                    "L0: object length that level-0 texel alpha refers to "
                    "(default: thickness / texture depth)");
    app->add_option("--tiling", o.tiling, "Texture repeats across u,v")->capture_default_str();
    app->add_flag(
        "--fit-thickness", o.fit_thickness,
        "Where the shell would fold, thin it locally instead of failing (the thickness stays as asked "
        "elsewhere)");
    app->add_option("--uv", o.uv,
                    "Generate uv: spherical, cylindrical or planar (default: the file's uv; spherical "
                    "when it has none)");
    app->add_option("--width", o.width, "Image width in pixels")->capture_default_str();
    app->add_option("--height", o.height, "Image height in pixels")->capture_default_str();
    app->add_option("--eye", o.eye, "Camera position X,Y,Z (default: frames the mesh)");
    app->add_option("--target", o.target, "Point looked at X,Y,Z (default: the mesh's centre)");
    app->add_option("--up", o.up, "Up vector X,Y,Z")->capture_default_str();
    app->add_option("--fov", o.fov, "Vertical field of view, degrees")->capture_default_str();
    app->add_option("--threads", o.threads,
                    "Worker threads (default: all cores); the image does not depend on it");
    app->add_flag("-v,--verbose", o.verbose, "Say more");
}

void add_sort_option(CLI::App* app, RenderOptions& r) {
    app->add_option("--sort", r.sort,
                    "Visibility order: sxmpvo (exact at pixel centres), mpvonc or centroid "
                    "(baselines)")
        ->capture_default_str();
}

struct Scene {
    TriangleMesh mesh;
    ShellOptions shell_options;
    Shell shell;
    Volume volume;
    Camera camera;
    float unit_length = 0.0f;
    double ms_shell = 0.0;
};

void warn(const std::string& text) {
    std::fprintf(stderr, "meso: warning: %s\n", text.c_str());
}

Scene build_scene(const SceneOptions& o, bool report = true) {
    Scene sc;
    sc.mesh = make_mesh(o.mesh);
    if (!o.uv.empty())
        generate_uv(sc.mesh, parse_uv_mode(o.uv));
    else if (!sc.mesh.has_uv()) {
        generate_uv(sc.mesh, UvMode::Spherical);
        if (o.verbose) std::printf("meso: %s has no uv; generated spherical uv\n", o.mesh.c_str());
    }
    const Bounds bounds = compute_bounds(sc.mesh.positions);
    // The default scene (no --mesh) is a fur sphere with a shell deep enough for fur to show.
    const bool default_scene = o.mesh == SceneOptions{}.mesh;
    const float fraction = default_scene ? 0.12f : 0.05f;
    float h = o.thickness ? *o.thickness : fraction * bounds.radius;
    auto tiling = parse_numbers(o.tiling, 2, "--tiling");
    for (double t : tiling)
        if (!(std::abs(t) <= 1e6)) throw Error("--tiling", "out of range");
    sc.shell_options.thickness = h;
    sc.shell_options.tiling = glm::vec2(float(tiling[0]), float(tiling[1]));
    sc.shell_options.fit_thickness = o.fit_thickness;
    auto t0 = Clock::now();
    // A default thickness that folds the shell in a tight concavity is thinned there (fit_thickness),
    // and halved only if even that fails; a thickness the user asked for is never changed without
    // --fit-thickness: that fold is an error.
    std::string reduced;
    for (int attempt = 0;; ++attempt) {
        try {
            sc.shell = build_shell(sc.mesh, sc.shell_options);
            break;
        } catch (const Error& e) {
            const bool folded = e.input() == "shell" && e.problem().rfind("folded", 0) == 0;
            if (!folded || o.thickness || attempt == 6) {
                if (e.input() != "shell") throw;
                throw Error(o.mesh + ": shell", e.problem());  // name the mesh the shell was built from
            }
            if (!sc.shell_options.fit_thickness) {
                sc.shell_options.fit_thickness = true;
                reduced = strf(" (%g%% of the bounding radius, fitted where the shell would fold)",
                               double(fraction) * 100.0);
                continue;
            }
            reduced = strf(" (reduced from %g, where even the fitted shell folded)",
                           double(fraction * bounds.radius));  // only a default thickness gets here
            h *= 0.5f;
            sc.shell_options.thickness = h;
        }
    }
    sc.ms_shell = ms_since(t0);
    if (report)
        for (const auto& w : sc.shell.warnings) warn(o.mesh + ": " + w);
    if (report && sc.shell.stats.thinned_vertices)
        std::printf(
            "meso: shell thinned at %zu of %u vertices where it would fold or run into another sheet "
            "(down to %.0f%% of the thickness)\n",
            sc.shell.stats.thinned_vertices, sc.shell.base_vertex_count,
            100.0 * double(sc.shell.stats.min_thickness_scale));
    if (report && sc.shell.stats.intersecting_tet_pairs)
        warn(o.mesh + ": " + std::to_string(sc.shell.stats.intersecting_tet_pairs) +
             " pairs of tets still intersect at the thinnest shell: the mesh intersects itself there, and no "
             "visibility order is exact where they overlap");
    if (report)
        std::printf(
            "meso: mesh %s: %zu triangles -> shell: %zu tets, thickness %g%s, tiling %gx%g (%.1f ms)\n",
            o.mesh.c_str(), sc.shell.stats.triangles, sc.shell.tet_count(), double(h),
            o.thickness        ? ""
            : !reduced.empty() ? reduced.c_str()
            : default_scene    ? " (default scene: 12% of the radius)"
                               : " (5% of the bounding radius)",
            tiling[0], tiling[1], sc.ms_shell);

    TextureContext tc;
    tc.thickness = h;
    tc.unit_length = o.unit_length ? *o.unit_length : 0.0f;
    if (o.unit_length && !(*o.unit_length > 0.0f)) throw Error("--unit-length", "must be positive");
    sc.volume = make_texture(o.texture, tc);
    const VolumeLevel& l0 = sc.volume.base();
    sc.unit_length = o.unit_length ? *o.unit_length : h / float(l0.nz);
    if (o.verbose)
        std::printf("meso: texture %s: %dx%dx%d, %d mip levels, L0 %g\n", o.texture.c_str(), l0.nx, l0.ny,
                    l0.nz, sc.volume.level_count(), double(sc.unit_length));

    const Bounds sb = compute_bounds(sc.shell.vertices);
    if (o.eye.empty() && o.target.empty()) {
        sc.camera = frame_sphere(sb.centre, sb.radius, o.fov, o.width, o.height);
        if (o.up != "0,1,0")
            sc.camera = Camera::look_at(sc.camera.eye, sc.camera.target, vec3_arg(o.up, "--up"), o.fov,
                                        o.width, o.height);
    } else {
        glm::vec3 target = o.target.empty() ? sb.centre : vec3_arg(o.target, "--target");
        glm::vec3 eye = o.eye.empty() ? frame_sphere(sb.centre, sb.radius, o.fov, o.width, o.height).eye
                                      : vec3_arg(o.eye, "--eye");
        sc.camera = Camera::look_at(eye, target, vec3_arg(o.up, "--up"), o.fov, o.width, o.height);
    }
    return sc;
}

RenderSettings make_settings(const RenderOptions& r, const Scene& sc) {
    RenderSettings s;
    if (r.samples < 1 || r.samples > 4096) throw Error("--samples", "must be in [1, 4096]");
    s.samples = r.samples;
    if (!(r.min_samples_per_voxel >= 0.0f && r.min_samples_per_voxel <= 64.0f))
        throw Error("--min-samples-per-voxel", "must be in [0, 64]");
    s.min_samples_per_voxel = r.min_samples_per_voxel;
    s.opaque = r.opaque;
    s.unlit = r.unlit;
    s.draw_base = !r.no_base;
    s.packets = !r.no_packets;
    auto bg = parse_numbers(r.background, 4, "--background");
    s.background = glm::vec4(float(bg[0]), float(bg[1]), float(bg[2]), float(bg[3]));
    if (s.background.w < 0.0f || s.background.w > 1.0f)
        throw Error("--background", "alpha must be in [0, 1]");
    s.base_colour = vec3_arg(r.base_color, "--base-color");
    for (const auto& l : r.lights) s.lights.push_back(parse_light(l));
    if (s.lights.empty()) {
        // Key light over the viewer's right shoulder, whatever the mesh.
        Light key;
        key.vector = glm::normalize(0.55f * sc.camera.r + 0.75f * sc.camera.u - 0.45f * sc.camera.f);
        key.colour = glm::vec3(1.0f);
        s.lights.push_back(key);
    }
    s.unit_length = sc.unit_length;
    if (r.mip_level >= 0) s.mip_level = r.mip_level;
    return s;
}

// One frame: the visibility order (when the render needs one: not opaque, not the reference), then the
// render, with the tets on visibility cycles drawn in exact per-pixel order.
struct FrameResult {
    const VisibilityOrder* order = nullptr;
    double sort_ms = 0.0;
    RenderStats stats;
};
FrameResult sort_and_render(const Scene& sc, const RenderSettings& settings, SortMethod method,
                            bool need_order, VisibilitySorter& sorter, Renderer& renderer, Framebuffer& fb) {
    FrameResult f;
    std::span<const uint32_t> order, exact;
    if (need_order) {
        auto t0 = Clock::now();
        f.order = &sorter.sort(sc.shell, sc.camera, method);
        f.sort_ms = ms_since(t0);
        order = f.order->back_to_front, exact = f.order->stats.cycle_tets;
    }
    f.stats = renderer.render({sc.shell, sc.volume, sc.camera, order, settings, exact}, fb);
    return f;
}

std::string sort_summary(const SortStats& st, SortMethod m) {
    return strf(
        "sort %s: %.1f ms (mpvo %.1f, a-buffer %.1f, traverse %.1f); %zu mpvo edges, %zu a-buffer edges "
        "from %zu fragments, %zu cycles",
        to_string(m), st.ms_total, st.ms_mpvo, st.ms_abuffer, st.ms_traverse, st.mpvo_edges, st.abuffer_edges,
        st.abuffer_fragments, st.cycles);
}

int run_render(const SceneOptions& so, const RenderOptions& ro, const std::string& output) {
    image_format_for(output);  // refuse an unknown extension before any work
    Scene sc = build_scene(so);
    RenderSettings settings = make_settings(ro, sc);
    SortMethod method = parse_sort_method(ro.sort);
    if (ro.reference && !(ro.samples_per_voxel > 0.0f && ro.samples_per_voxel <= 64.0f))
        throw Error("--samples-per-voxel", "must be in (0, 64]");
    VisibilitySorter sorter;
    auto renderer = ro.reference ? make_reference_renderer(ro.samples_per_voxel) : make_cpu_renderer();
    Framebuffer fb;
    const FrameResult frame =
        sort_and_render(sc, settings, method, !settings.opaque && !ro.reference, sorter, *renderer, fb);
    if (frame.order) {
        std::printf("meso: %s\n", sort_summary(frame.order->stats, method).c_str());
        if (frame.order->stats.cycles)
            warn(
                strf("%zu visibility cycles among %zu tets; the pixels they cover are drawn in exact "
                     "per-pixel order",
                     frame.order->stats.cycles, frame.order->stats.cycle_tets.size()));
    }
    const RenderStats& rs = frame.stats;
    write_image(fb, output);
    if (so.verbose)
        std::printf("meso: render: %llu pixel-tet tests, %llu covered pixels\n",
                    (unsigned long long)rs.pixel_tests, (unsigned long long)rs.covered_pixels);
    std::printf(
        "meso: render %s: %.1f ms, %dx%d, %d samples/segment, %.2f M segments, %.1f M samples "
        "(%.0f M samples/s) -> %s\n",
        renderer->name(), rs.ms, fb.width, fb.height, settings.samples, double(rs.segments) * 1e-6,
        double(rs.samples) * 1e-6, double(rs.samples) / (rs.ms * 1e3), output.c_str());
    return 0;
}

// The scene files of the project: ./scenes when run from the source tree, else the one built from.
std::vector<std::string> project_scenes(const std::string& prefix) {
    namespace fs = std::filesystem;
    std::error_code ec;
    fs::path dir = fs::is_directory("scenes", ec) ? fs::path("scenes") : fs::path(MESO_SCENES_DIR);
    std::vector<std::string> out;
    for (const auto& e : fs::directory_iterator(dir, ec))
        if (e.path().extension() == ".json" && e.path().filename().string().rfind(prefix, 0) == 0)
            out.push_back(e.path().string());
    std::sort(out.begin(), out.end());
    if (out.empty()) throw Error(dir.string(), "no scene files (" + prefix + "*.json)");
    return out;
}

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0.0 : v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

struct BenchOptions {
    std::vector<std::string> scenes;
    int width = 512, height = 512, repeat = 5;
    std::string json;
    bool reference = true;
    float min_samples_per_voxel = -1.0f;  // < 0: each scene's own (the paper's fixed N by default)
};

int run_bench(const BenchOptions& bo) {
    if (bo.repeat < 1 || bo.repeat > 1000) throw Error("--repeat", "must be in [1, 1000]");
    if (!bo.json.empty() && std::filesystem::path(bo.json).extension() != ".json")
        throw Error(bo.json, "expected a .json file");
    const std::vector<std::string> files = bo.scenes.empty() ? project_scenes("table1-") : bo.scenes;
    nlohmann::json rows = nlohmann::json::array();
    std::printf("%-20s %9s %11s %4s %8s %8s %9s %7s %7s %7s %8s %12s\n", "scene", "triangles", "texture", "N",
                "shell ms", "sort ms", "render ms", "fps", "paper", "ratio", "PSNR dB", "order errors");
    for (size_t f = 0; f < files.size(); ++f) {
        SceneOptions so;
        RenderOptions ro;
        PaperRow paper;
        apply_scene_file(files[f], so, ro, paper);
        so.width = bo.width, so.height = bo.height;
        if (bo.min_samples_per_voxel >= 0.0f) ro.min_samples_per_voxel = bo.min_samples_per_voxel;
        if (paper.name.empty()) paper.name = std::filesystem::path(files[f]).stem().string();
        const bool tty = ::isatty(::fileno(stderr));
        if (tty)
            std::fprintf(stderr, "meso: bench [%zu/%zu] %s...\r", f + 1, files.size(), paper.name.c_str());
        Scene sc = build_scene(so, false);
        RenderSettings settings = make_settings(ro, sc);
        VisibilitySorter sorter;
        auto renderer = make_cpu_renderer();
        Framebuffer fb;
        std::vector<double> shell_ms, sort_ms, render_ms;
        uint64_t samples_taken = 0;
        for (int k = 0; k <= bo.repeat; ++k) {  // frame 0 warms up
            auto t0 = Clock::now();
            update_shell_geometry(sc.shell, sc.mesh.positions, sc.shell_options);  // nothing precomputed
            double ms_shell = ms_since(t0);
            const FrameResult frame = sort_and_render(sc, settings, parse_sort_method(ro.sort),
                                                      !settings.opaque, sorter, *renderer, fb);
            if (k == 0) continue;
            shell_ms.push_back(ms_shell), sort_ms.push_back(frame.sort_ms),
                render_ms.push_back(frame.stats.ms);
            samples_taken = frame.stats.samples;
        }
        double psnr = NAN;
        if (bo.reference) {
            Framebuffer ref;
            make_reference_renderer(ro.samples_per_voxel)
                ->render({sc.shell, sc.volume, sc.camera, {}, settings}, ref);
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
        // "15+": at least N per segment, more where a floor on the density asks for them.
        const std::string n_text =
            std::to_string(settings.samples) + (settings.min_samples_per_voxel > 0.0f ? "+" : "");
        std::printf("%-20s %9zu %11s %4s %8.1f %8.1f %9.1f %7.2f %7.1f %7.2f %8.1f %12s\n",
                    paper.name.c_str(), triangles, tex.c_str(), n_text.c_str(), sh, so_, re, fps, paper.fps,
                    paper.fps > 0 ? fps / paper.fps : NAN, psnr, order_errors.c_str());
        std::fflush(stdout);
        rows.push_back({{"scene", paper.name},
                        {"file", files[f]},
                        {"triangles", triangles},
                        {"paper_triangles", paper.triangles},
                        {"texture", tex},
                        {"samples", settings.samples},
                        {"min_samples_per_voxel", settings.min_samples_per_voxel},
                        {"samples_taken", samples_taken},
                        {"shell_ms", sh},
                        {"sort_ms", so_},
                        {"render_ms", re},
                        {"fps", fps},
                        {"paper_fps", paper.fps},
                        {"psnr_db", std::isfinite(psnr) ? nlohmann::json(psnr) : nlohmann::json()},
                        {"order_violating_pixels", oc.violating_pixels},
                        {"order_overlap_pixels", oc.overlap_pixels},
                        {"width", bo.width},
                        {"height", bo.height},
                        {"repeat", bo.repeat}});
    }
    if (!bo.json.empty()) write_text_atomically(bo.json, rows.dump(1) + "\n");
    return 0;
}

// Renders every scene of scenes/ and a contact sheet of them all.
int run_gallery(const std::string& dir, int width, int height, int columns) {
    namespace fs = std::filesystem;
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (!fs::is_directory(dir, ec)) throw Error(dir, "cannot create the directory");
    if (columns < 1 || columns > 64) throw Error("--columns", "must be in [1, 64]");
    const std::vector<std::string> files = project_scenes("");
    std::vector<Framebuffer> images;
    for (size_t f = 0; f < files.size(); ++f) {
        SceneOptions so;
        RenderOptions ro;
        PaperRow paper;
        apply_scene_file(files[f], so, ro, paper);
        so.width = width, so.height = height;
        const std::string name = fs::path(files[f]).stem().string();
        auto t0 = Clock::now();
        Scene sc = build_scene(so, false);
        RenderSettings settings = make_settings(ro, sc);
        VisibilitySorter sorter;
        Framebuffer fb;
        sort_and_render(sc, settings, parse_sort_method(ro.sort), !settings.opaque, sorter,
                        *make_cpu_renderer(), fb);
        write_image(fb, (fs::path(dir) / (name + ".png")).string());
        std::printf("meso: gallery [%zu/%zu] %s (%.0f ms)\n", f + 1, files.size(), name.c_str(),
                    ms_since(t0));
        std::fflush(stdout);
        images.push_back(std::move(fb));
    }
    const int cols = std::min(columns, int(images.size())), rows = (int(images.size()) + cols - 1) / cols;
    Framebuffer sheet;
    sheet.resize(cols * width, rows * height);
    std::fill(sheet.pixels.begin(), sheet.pixels.end(), glm::vec4(0.03f, 0.03f, 0.04f, 1.0f));  // empty cells
    for (size_t i = 0; i < images.size(); ++i)
        for (int y = 0; y < height; ++y)
            for (int x = 0; x < width; ++x)
                sheet.at(int(i) % cols * width + x, int(i) / cols * height + y) = images[i].at(x, y);
    const std::string sheet_path = (fs::path(dir) / "contact-sheet.png").string();
    write_image(sheet, sheet_path);
    std::printf("meso: gallery: %zu scenes -> %s\n", images.size(), sheet_path.c_str());
    return 0;
}

int run_compare(const std::string& a_path, const std::string& b_path, const std::string& diff_path,
                float scale) {
    if (!diff_path.empty()) image_format_for(diff_path);
    Framebuffer a = read_image(a_path), b = read_image(b_path);
    ImageDifference d = compare_images(a, b);
    if (d.identical)
        std::printf("meso: compare: identical (%dx%d)\n", a.width, a.height);
    else
        std::printf(
            "meso: compare: PSNR %.2f dB, RMSE %.5f, max error %.4f, %zu of %zu pixels differ by more than "
            "1/255\n",
            d.psnr, d.rmse, d.max_error, d.pixels_over_1_255, a.pixels.size());
    if (!diff_path.empty()) write_image(difference_image(a, b, scale), diff_path);
    return 0;
}

int run_shell(const SceneOptions& so, const std::string& output) {
    Scene sc = build_scene(so);
    ShellCheck c = check_shell(sc.shell);
    write_vtu(sc.shell, output);
    std::printf(
        "meso: shell: %zu interior faces, %zu boundary faces, %zu non-manifold, %zu degenerate triangles "
        "dropped, max map error %.2g -> %s\n",
        c.interior_faces, c.boundary_faces, sc.shell.stats.nonmanifold_faces,
        sc.shell.stats.degenerate_dropped, c.max_map_error, output.c_str());
    return 0;
}

int run_sort(const SceneOptions& so, const RenderOptions& ro, bool check, const std::string& output) {
    Scene sc = build_scene(so);
    SortMethod method = parse_sort_method(ro.sort);
    VisibilitySorter sorter;
    const VisibilityOrder& vo = sorter.sort(sc.shell, sc.camera, method);
    std::printf("meso: %s\n", sort_summary(vo.stats, method).c_str());
    nlohmann::json j;
    const Camera& cam = sc.camera;
    j["camera"] = {{"eye", {cam.eye.x, cam.eye.y, cam.eye.z}},
                   {"target", {cam.target.x, cam.target.y, cam.target.z}},
                   {"up", {cam.up.x, cam.up.y, cam.up.z}},
                   {"fov", cam.fov_degrees}};
    j["width"] = cam.width;
    j["height"] = cam.height;
    j["method"] = to_string(method);
    j["tets"] = sc.shell.tet_count();
    j["order"] = vo.back_to_front;
    j["order_direction"] = "back_to_front";
    j["stats"] = {
        {"mpvo_edges", vo.stats.mpvo_edges},       {"abuffer_fragments", vo.stats.abuffer_fragments},
        {"abuffer_edges", vo.stats.abuffer_edges}, {"cycles", vo.stats.cycles},
        {"cycle_tets", vo.stats.cycle_tets},       {"ms", vo.stats.ms_total}};
    if (check) {
        auto t0 = Clock::now();
        OrderCheck oc = check_order(sc.shell, sc.camera, vo.back_to_front);
        std::printf("meso: check: %zu covered pixels, %zu violating, %zu with overlapping tets (%.0f ms)\n",
                    oc.covered_pixels, oc.violating_pixels, oc.overlap_pixels, ms_since(t0));
        nlohmann::json first = nlohmann::json::array();
        for (auto& p : oc.first_violations) first.push_back({p.x, p.y});
        nlohmann::json overlaps = nlohmann::json::array();
        for (auto& p : oc.first_overlaps)
            overlaps.push_back({{"pixel", {p.x, p.y}},
                                {"tets", {p.tets[0], p.tets[1]}},
                                {"triangles", {sc.shell.prism[p.tets[0]], sc.shell.prism[p.tets[1]]}}});
        j["check"] = {{"covered_pixels", oc.covered_pixels},
                      {"violating_pixels", oc.violating_pixels},
                      {"overlap_pixels", oc.overlap_pixels},
                      {"first_violations", first},
                      {"first_overlaps", overlaps}};
    }
    write_text_atomically(output, j.dump(1) + "\n");
    std::printf("meso: order of %zu tets -> %s\n", vo.back_to_front.size(), output.c_str());
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    std::setvbuf(stdout, nullptr, _IOLBF, 0);  // keep reports and warnings in order on a terminal
    CLI::App app{
        "meso: renders volumetric 3D textures tiled in a tetrahedral shell over a triangle mesh "
        "(Dufort, Leblanc & Poulin, VMV 2005)."};
    app.require_subcommand(1, 1);
    app.set_help_all_flag("--help-all", "Help for every subcommand");

    SceneOptions scene;
    RenderOptions ro;
    std::string output;
    bool check = false;

    CLI::App* render = app.add_subcommand("render",
                                          "Render an image (PNG or EXR, by extension); with no options, "
                                          "a fur sphere at 512x512");
    add_scene_options(render, scene);
    add_sort_option(render, ro);
    render->add_option("--samples", ro.samples, "Samples per tet segment (N)")->capture_default_str();
    render
        ->add_option("--min-samples-per-voxel", ro.min_samples_per_voxel,
                     "At least this many samples per voxel crossed, where a tet spans more voxels than N "
                     "covers (0: N everywhere, as in the paper)")
        ->capture_default_str();
    render->add_flag("--opaque", ro.opaque, "Opaque texture: z-buffer over the samples, no sort");
    render->add_flag("--unlit", ro.unlit, "Emission-absorption only: colour = albedo, no lighting");
    render->add_option("--background", ro.background, "Background R,G,B,A (A = 0: transparent)")
        ->capture_default_str();
    render->add_option("--base-color", ro.base_color, "Colour of the opaque base surface R,G,B")
        ->capture_default_str();
    render->add_flag("--no-base", ro.no_base, "Do not draw the base surface");
    render->add_flag("--no-packets", ro.no_packets,
                     "March one pixel at a time instead of 8 in SIMD lanes (the same image within rounding)");
    render->add_option("--light", ro.lights,
                       "Light dir:X,Y,Z[:R,G,B] (towards the light) or point:X,Y,Z[:R,G,B]; "
                       "repeatable (default: a key light over the viewer's shoulder)");
    render->add_option("--mip-level", ro.mip_level,
                       "Force one mip level (default: chosen from the screen footprint)");
    render->add_flag("--reference", ro.reference,
                     "Exact reference renderer: per-pixel exact depth order, "
                     "--samples-per-voxel samples per voxel (slow)");
    render->add_option("--samples-per-voxel", ro.samples_per_voxel, "Sample density of --reference")
        ->capture_default_str();
    render->add_option("-o,--output", output, "Output image (.png: 8-bit sRGB; .exr: linear float RGBA)")
        ->default_str("meso.png");

    std::string compare_a, compare_b, diff_path;
    float diff_scale = 10.0f;
    CLI::App* compare =
        app.add_subcommand("compare", "Compare two images (PNG or EXR): PSNR, RMSE, max error");
    compare->add_option("A", compare_a, "First image")->required();
    compare->add_option("B", compare_b, "Second image")->required();
    compare->add_option("--diff", diff_path, "Write |A - B| times --diff-scale to this image");
    compare->add_option("--diff-scale", diff_scale, "Scale of the difference image")->capture_default_str();

    BenchOptions bench_options;
    CLI::App* bench = app.add_subcommand("bench",
                                         "Render each Table 1 scene (scenes/table1-*.json) K times after a "
                                         "warm-up; median stage times, fps against the paper's, PSNR against "
                                         "the reference");
    bench->add_option("--scenes", bench_options.scenes, "Scene files (default: scenes/table1-*.json)");
    bench->add_option("--width", bench_options.width, "Image width")->capture_default_str();
    bench->add_option("--height", bench_options.height, "Image height")->capture_default_str();
    bench->add_option("--repeat", bench_options.repeat, "Timed frames per scene")->capture_default_str();
    bench->add_option("--json", bench_options.json, "Also write the table as JSON");
    bench->add_flag("!--no-reference", bench_options.reference, "Skip the reference render and the PSNR");
    bench->add_option("--threads", scene.threads, "Worker threads (default: all cores)");
    bench->add_option("--min-samples-per-voxel", bench_options.min_samples_per_voxel,
                      "Override every scene's floor on the sample density (0: the paper's fixed N)");

    std::string gallery_dir;
    int gallery_width = 256, gallery_height = 256, gallery_columns = 4;
    CLI::App* gallery = app.add_subcommand("gallery", "Render every scene of scenes/ and a contact sheet");
    gallery->add_option("-o,--output", gallery_dir, "Output directory")->required();
    gallery->add_option("--width", gallery_width, "Width of each image")->capture_default_str();
    gallery->add_option("--height", gallery_height, "Height of each image")->capture_default_str();
    gallery->add_option("--columns", gallery_columns, "Images per row of the contact sheet")
        ->capture_default_str();

    CLI::App* shell =
        app.add_subcommand("shell", "Build the shell and write its tets as a VTK UnstructuredGrid (.vtu)");
    add_scene_options(shell, scene);
    shell->add_option("-o,--output", output, "Output .vtu")->default_str("shell.vtu");

    CLI::App* sort = app.add_subcommand("sort", "Compute the visibility order and write it as JSON");
    add_scene_options(sort, scene);
    add_sort_option(sort, ro);
    sort->add_flag("--check", check, "Check the order with the per-ray oracle");
    sort->add_option("-o,--output", output, "Output .json")->default_str("order.json");

    // A scene file sets the options' starting values; the command line, parsed next, overrides them.
    PaperRow paper;
    try {
        const std::string sub = argc > 1 ? argv[1] : "";
        const bool takes_scene = sub == "render" || sub == "shell" || sub == "sort";
        for (int i = 2; takes_scene && i < argc; ++i) {
            std::string a = argv[i], prev = argv[i - 1];
            if (prev == "-o" || prev == "--output" || prev == "--diff" || a.size() < 5 ||
                a.rfind(".json") != a.size() - 5)
                continue;
            if (!a.empty() && a[0] == '-') continue;
            apply_scene_file(a, scene, ro, paper);
            break;
        }
    } catch (const Error& e) {
        std::fprintf(stderr, "meso: %s\n", e.what());
        return 1;
    }
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        if (e.get_exit_code() == 0) return app.exit(e);
        std::fprintf(stderr, "meso: %s\n", e.what());
        if (argc <= 1) std::fprintf(stderr, "meso: try 'meso render' or 'meso --help'\n");
        return 2;
    }
    try {
        std::unique_ptr<tbb::global_control> threads;
        if (scene.threads < 0 || scene.threads > 1024) throw Error("--threads", "must be in [1, 1024]");
        if (scene.threads > 0)
            threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                            size_t(scene.threads));
        if (render->parsed()) return run_render(scene, ro, output.empty() ? "meso.png" : output);
        if (shell->parsed()) return run_shell(scene, output.empty() ? "shell.vtu" : output);
        if (sort->parsed()) return run_sort(scene, ro, check, output.empty() ? "order.json" : output);
        if (compare->parsed()) return run_compare(compare_a, compare_b, diff_path, diff_scale);
        if (bench->parsed()) return run_bench(bench_options);
        if (gallery->parsed())
            return run_gallery(gallery_dir, gallery_width, gallery_height, gallery_columns);
    } catch (const Error& e) {
        std::fprintf(stderr, "meso: %s\n", e.what());
        return 1;
    } catch (const std::bad_alloc&) {
        std::fprintf(stderr, "meso: out of memory\n");
        return 1;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "meso: %s\n", e.what());
        return 1;
    }
    return 0;
}
