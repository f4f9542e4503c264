// What the subcommands share: the scene a command line describes (a scene file, then the options that
// override it), where each value came from, and the command's reports.
#include <glm/geometric.hpp>

#include <algorithm>
#include <cctype>
#include <cstdarg>
#include <cstdio>
#include <filesystem>
#include <memory>

#include <unistd.h>
#include <sstream>

#include "cli.h"
#include "meso/params.h"

namespace meso::app {

namespace {

std::string numbers_text(std::initializer_list<float> v) {
    std::ostringstream out;
    out.precision(9);
    bool first = true;
    for (float x : v) out << (first ? "" : ",") << x, first = false;
    return out.str();
}

// A library parser's error on an option's value, named by the option.
template <typename F>
auto from_flag(const std::string& flag, F f) {
    try {
        return f();
    } catch (const Error& e) {
        throw Error(flag, e.problem());
    }
}

glm::vec3 vec3_flag(const std::string& text, const std::string& flag) {
    const auto v = parse_numbers(text, 3, flag);
    return glm::vec3(float(v[0]), float(v[1]), float(v[2]));
}

// Scene-file keys (as the library names values in its errors) and the options that set them.
const std::pair<const char*, const char*> kKeyFlags[] = {
    {"mesh", "--mesh"},
    {"texture", "--texture"},
    {"uv", "--uv"},
    {"thickness", "--thickness"},
    {"unit_length", "--unit-length"},
    {"tiling", "--tiling"},
    {"tile_size", "--tile-size"},
    {"up_axis", "--up-axis"},
    {"animation/mesh_animation", "--mesh-animation"},
    {"animation/mesh_fps", "--mesh-fps"},
    {"mesh_fps", "--mesh-fps"},
    {"width", "--width"},
    {"height", "--height"},
    {"camera/eye", "--eye"},
    {"camera/target", "--target"},
    {"camera/up", "--up"},
    {"camera/fov", "--fov"},
    {"camera/ortho_height", "--ortho-height"},
    {"camera/orbit", "--orbit"},
    {"sort", "--sort"},
    {"samples", "--samples"},
    {"spp", "--spp"},
    {"min_samples_per_voxel", "--min-samples-per-voxel"},
    {"max_samples_per_voxel", "--max-samples-per-voxel"},
    {"fewer_samples_below", "--fewer-samples-below"},
    {"background", "--background"},
    {"base_color", "--base-color"},
    {"mip_level", "--mip-level"},
    {"lod_bias", "--lod-bias"},
    {"filter", "--filter"},
    {"lights", "--light"},
    {"shadows", "--shadows"},
    {"shadows/resolution", "--shadow-res"},
    {"base_texture", "--base-texture"},
    {"objects", "--object"},
    {"time", "--time"},
};

}  // namespace

SceneFlags default_scene_flags() {
    const SceneDescription d;
    SceneFlags f;
    f.mesh = d.mesh, f.texture = d.texture;
    f.tiling = numbers_text({kDefaultTiling.x, kDefaultTiling.y});
    f.up = numbers_text({d.view.up.x, d.view.up.y, d.view.up.z});
    f.fov = d.view.fov_degrees, f.width = d.view.width, f.height = d.view.height;
    f.sort = to_string(d.sort);
    f.filter = to_string(d.filter);
    f.spp = d.render.spp;
    f.samples = d.render.samples, f.min_samples_per_voxel = d.render.min_samples_per_voxel;
    f.max_samples_per_voxel = d.render.max_samples_per_voxel;
    f.fewer_samples_below = d.render.fewer_samples_below;
    const glm::vec4 bg = d.render.background;
    f.background = numbers_text({bg.x, bg.y, bg.z, bg.w});
    const glm::vec3 base = d.render.base_colour;
    f.base_color = numbers_text({base.x, base.y, base.z});
    return f;
}

Error Origins::rename(const Error& e) const {
    auto it = by_key_.find(e.input());
    if (it == by_key_.end()) return e;
    return Error(it->second, e.problem());
}

SceneDescription describe_scene(const SceneFlags& f, Origins& origins) {
    SceneDescription d;
    for (const auto& [key, flag] : kKeyFlags)
        if (f.has(flag))
            origins.set(key, flag);
        else if (!f.scene_file.empty())
            origins.set(key, f.scene_file + ": /" + key);
    const bool size_flag = f.has("--width") || f.has("--height");
    if (size_flag || !f.scene_file.empty())
        origins.set("width/height", size_flag ? "--width/--height" : f.scene_file + ": /width, /height");
    if (!f.scene_file.empty()) read_scene_file(f.scene_file, d);

    if (f.has("--mesh")) d.mesh = f.mesh;
    if (f.has("--texture")) d.texture = f.texture;
    if (f.has("--uv")) d.uv = from_flag("--uv", [&] { return parse_uv_mode(f.uv); });
    if (f.has("--thickness")) d.thickness = f.thickness;
    if (f.has("--unit-length")) d.unit_length = f.unit_length;
    if (f.has("--tiling")) {
        const auto t = parse_numbers(f.tiling, 2, "--tiling");
        d.tiling = glm::vec2(float(t[0]), float(t[1]));
    }
    if (f.has("--tile-size")) d.tile_size = f.tile_size;
    if (f.has("--mesh-animation")) d.animation.mesh_animation = f.mesh_animation;
    if (f.has("--mesh-fps")) d.animation.mesh_fps = f.mesh_fps;
    if (f.has("--up-axis")) d.up_axis = from_flag("--up-axis", [&] { return parse_up_axis(f.up_axis); });
    if (f.has("--max-memory")) {
        if (!(f.max_memory_mib >= 16.0f && f.max_memory_mib < 1e9f))
            throw Error("--max-memory",
                        "must be at least 16 (MiB), got " + strf("%g", double(f.max_memory_mib)));
        d.max_memory = size_t(double(f.max_memory_mib) * 1048576.0);
    }
    if (f.has("--fit-thickness")) d.fit_thickness = true;
    if (f.has("--width")) d.view.width = f.width;
    if (f.has("--height")) d.view.height = f.height;
    if (f.has("--eye")) {
        d.view.eye = vec3_flag(f.eye, "--eye");
        if (!f.has("--orbit")) d.view.orbit.reset();  // an eye replaces a scene file's orbit
    }
    if (f.has("--target")) d.view.target = vec3_flag(f.target, "--target");
    if (f.has("--up")) d.view.up = vec3_flag(f.up, "--up");
    if (f.has("--fov")) d.view.fov_degrees = f.fov;
    if (f.has("--orbit")) {
        const std::string& t = f.orbit;
        const size_t commas = size_t(std::count(t.begin(), t.end(), ','));
        const auto v = parse_numbers(t, commas == 2 ? 3 : 2, "--orbit");
        d.view.orbit = glm::vec3(float(v[0]), float(v[1]), v.size() == 3 ? float(v[2]) : 0.0f);
        if (!f.has("--eye")) d.view.eye.reset();  // an orbit replaces a scene file's eye
    }
    if (f.has("--ortho")) d.view.orthographic = true;
    if (f.has("--ortho-height")) d.view.orthographic = true, d.view.ortho_height = f.ortho_height;

    RenderSettings& r = d.render;
    if (f.has("--sort")) d.sort = from_flag("--sort", [&] { return parse_sort_method(f.sort); });
    if (f.has("--samples")) r.samples = f.samples;
    if (f.has("--spp")) r.spp = f.spp;
    if (f.has("--min-samples-per-voxel")) r.min_samples_per_voxel = f.min_samples_per_voxel;
    if (f.has("--max-samples-per-voxel")) r.max_samples_per_voxel = f.max_samples_per_voxel;
    if (f.has("--fewer-samples-below")) r.fewer_samples_below = f.fewer_samples_below;
    if (f.has("--opaque")) r.opaque = true;
    if (f.has("--unlit")) r.unlit = true;
    if (f.has("--no-base")) r.draw_base = false;
    if (f.has("--no-packets")) r.packets = false;
    if (f.has("--no-fog-runs")) r.fog_runs = false;
    if (f.has("--background")) {
        // R,G,B (opaque) or R,G,B,A.
        const size_t n = size_t(std::count(f.background.begin(), f.background.end(), ',')) + 1;
        if (n != 3 && n != 4)
            throw Error("--background", "expected R,G,B or R,G,B,A, got '" + f.background + "'");
        const auto b = parse_numbers(f.background, n, "--background");
        r.background = glm::vec4(float(b[0]), float(b[1]), float(b[2]), n == 4 ? float(b[3]) : 1.0f);
    }
    if (f.has("--base-color")) r.base_colour = vec3_flag(f.base_color, "--base-color");
    if (f.has("--light")) {
        r.lights.clear();
        for (const auto& l : f.lights)
            r.lights.push_back(from_flag("--light", [&] { return parse_light(l); }));
    }
    if (f.has("--mip-level")) r.mip_level = std::max(-1, f.mip_level);
    if (f.has("--lod-bias")) r.lod_bias = f.lod_bias;
    if (f.has("--filter")) d.filter = from_flag("--filter", [&] { return parse_mip_filter(f.filter); });
    if (f.has("--shadows"))
        r.shadows.mode = from_flag("--shadows", [&] { return parse_shadow_mode(f.shadows); });
    if (f.has("--shadow-res")) r.shadows.resolution = f.shadow_res;
    from_flag("--shadow-res", [&] { return check_shadow_settings(r.shadows), 0; });
    if (f.has("--base-texture")) d.base_texture = f.base_texture;
    if (f.has("--object"))
        for (const std::string& m : f.objects) {
            ObjectDescription o;
            o.mesh = m;
            d.objects.push_back(o);
        }
    if (f.has("--time")) d.time = f.time;
    return d;
}

void check_output(const std::string& path, const std::vector<std::string>& extensions) {
    namespace fs = std::filesystem;
    const fs::path folder = fs::path(path).parent_path();
    std::error_code ec;
    if (!folder.empty() && !fs::is_directory(folder, ec))
        throw Error(path, "no such folder: " + folder.string());
    std::string ext = fs::path(path).extension().string();
    for (auto& ch : ext) ch = char(std::tolower((unsigned char)ch));
    std::string list;
    for (const auto& e : extensions) {
        if (ext == e) return;
        list += (list.empty() ? "" : ", ") + e;
    }
    throw Error(path, "unknown format '" + ext + "' for this output (valid: " + list + ")");
}

namespace {
// The frame-number conversions of a pattern: calls out(literal) and number(zero_pad, width) in order.
template <typename Literal, typename Number>
void scan_pattern(const std::string& p, Literal literal, Number number) {
    for (size_t i = 0; i < p.size(); ++i) {
        if (p[i] != '%') {
            literal(p[i]);
            continue;
        }
        if (i + 1 < p.size() && p[i + 1] == '%') {
            literal('%'), ++i;
            continue;
        }
        size_t j = i + 1;
        const bool zero = j < p.size() && p[j] == '0';
        if (zero) ++j;
        int width = 0;
        while (j < p.size() && std::isdigit((unsigned char)p[j]) && width < 100)
            width = width * 10 + (p[j++] - '0');
        if (j >= p.size() || p[j] != 'd')
            throw Error(p, "a % in an output path must be a frame number (%d, %04d) or %%");
        number(zero, width);
        i = j;
    }
}
}  // namespace

bool has_frame_pattern(const std::string& path) {
    int numbers = 0;
    scan_pattern(
        path, [](char) {}, [&](bool, int) { ++numbers; });
    if (numbers > 1)
        throw Error(path, "an output path takes one frame number, not " + std::to_string(numbers));
    return numbers == 1;
}

std::string frame_path(const std::string& pattern, int frame) {
    std::string out;
    scan_pattern(
        pattern, [&](char c) { out += c; },
        [&](bool zero, int width) {
            std::string digits = std::to_string(frame);
            if (int(digits.size()) < width) digits.insert(0, size_t(width) - digits.size(), zero ? '0' : ' ');
            out += digits;
        });
    return out;
}

namespace {
bool g_progress_shown = false;
}

Progress terminal_progress() {
    if (!::isatty(2)) return {};
    auto last = std::make_shared<Clock::time_point>();
    auto last_stage = std::make_shared<std::string>();
    return [last, last_stage](const std::string& stage, float fraction, const std::string& detail) {
        const auto now = Clock::now();
        if (stage == *last_stage && now - *last < std::chrono::milliseconds(100)) return;
        *last = now, *last_stage = stage;
        std::string line = "meso: " + stage + "...";
        if (fraction >= 0.0f) line += strf(" %.0f%%", 100.0 * double(fraction));
        if (!detail.empty()) line += " " + detail;
        if (line.size() > 100) line.resize(100);
        std::fprintf(stderr, "\r%-100s", line.c_str());
        std::fflush(stderr);
        g_progress_shown = true;
    };
}

void end_progress() {
    if (!g_progress_shown) return;
    std::fprintf(stderr, "\r%-100s\r", "");
    std::fflush(stderr);
    g_progress_shown = false;
}

void warn(const std::string& text) {
    end_progress();
    std::fprintf(stderr, "meso: warning: %s\n", text.c_str());
}

void print_notes(const Scene& scene, bool quiet, bool verbose) {
    end_progress();
    if (verbose) {
        const Camera& c = scene.camera;
        // Nine digits: a float read back from them is the same float, so the line renders the same image.
        std::printf("meso: camera: --eye %.9g,%.9g,%.9g --target %.9g,%.9g,%.9g --up %.9g,%.9g,%.9g %s\n",
                    double(c.eye.x), double(c.eye.y), double(c.eye.z), double(c.target.x), double(c.target.y),
                    double(c.target.z), double(c.up.x), double(c.up.y), double(c.up.z),
                    c.is_orthographic() ? strf("--ortho-height %.9g", double(c.ortho_height)).c_str()
                                        : strf("--fov %.9g", double(c.fov_degrees)).c_str());
    }
    for (const SceneNote& n : scene.notes) {
        if (n.kind == SceneNote::Kind::Warning && !quiet)
            warn(n.text);
        else if ((n.kind == SceneNote::Kind::Summary && !quiet) ||
                 (n.kind == SceneNote::Kind::Detail && verbose))
            std::printf("meso: %s\n", n.text.c_str());
    }
}

std::unique_ptr<Renderer> make_backend(const std::string& backend) {
    if (backend == "cpu") return make_cpu_renderer();
    if (backend == "gl") return make_gl_renderer();
    throw Error("--backend", "expected cpu or gl, got '" + backend + "'");
}

double ms_since(Clock::time_point t) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

std::string strf(const char* format, ...) {
    char buffer[1024];
    va_list args;
    va_start(args, format);
    std::vsnprintf(buffer, sizeof buffer, format, args);
    va_end(args);
    return buffer;
}

std::string sort_summary(const SortStats& st, SortMethod m) {
    if (st.convex)
        return strf(
            "sort %s: %.1f ms (mpvo %.1f, traverse %.1f); %zu mpvo edges, a convex shell (no a-buffer), "
            "%zu cycles",
            to_string(m), st.ms_total, st.ms_mpvo, st.ms_traverse, st.mpvo_edges, st.cycles);
    return strf(
        "sort %s: %.1f ms (mpvo %.1f, a-buffer %.1f, traverse %.1f); %zu mpvo edges, %zu a-buffer edges "
        "from %zu fragments, %zu cycles",
        to_string(m), st.ms_total, st.ms_mpvo, st.ms_abuffer, st.ms_traverse, st.mpvo_edges, st.abuffer_edges,
        st.abuffer_fragments, st.cycles);
}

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

}  // namespace meso::app
