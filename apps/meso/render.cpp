// meso render: one frame of a scene to PNG, JPEG or EXR; a turntable of frames around it; frames of its
// animation, and their video.
#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <vector>

#include "cli.h"
#include "meso/image.h"

namespace meso::app {

namespace {

// The scene's camera turned by `degrees` about its up axis through the target (a turntable: camera
// and default key light go round together, as if the object turned in front of them).
void turn_view(Scene& sc, const Camera& start, float degrees) {
    sc.camera = turned_camera(start, degrees);
    if (sc.description.render.lights.empty()) sc.settings.lights = {default_key_light(sc.camera)};
}

struct FrameRange {
    int first = 0, last = 0, step = 1;
    int count() const { return (last - first) / step + 1; }
};
// "A:B" or "A:B:STEP": frames A to B inclusive.
FrameRange parse_frames(const std::string& text) {
    FrameRange r;
    int fields[3] = {0, 0, 1}, n = 0;
    size_t start = 0;
    while (n < 3) {
        const size_t end = std::min(text.find(':', start), text.size());
        const std::string field = text.substr(start, end - start);
        char* stop = nullptr;
        const long v = std::strtol(field.c_str(), &stop, 10);
        if (field.empty() || *stop != '\0' || v < 0 || v > 10000000)
            throw Error("--frames", "expected A:B[:STEP] with whole numbers A <= B, got '" + text + "'");
        fields[n++] = int(v);
        if (end == text.size()) break;
        start = end + 1;
    }
    if (n < 2 || fields[1] < fields[0] || fields[2] < 1)
        throw Error("--frames",
                    "expected A:B[:STEP] with whole numbers A <= B and STEP >= 1, got '" + text + "'");
    r.first = fields[0], r.last = fields[1], r.step = fields[2];
    if (r.count() > 1000000) throw Error("--frames", "more than a million frames");
    return r;
}

// The path of an executable on PATH, or "".
std::string find_program(const std::string& name) {
    const char* path = std::getenv("PATH");
    std::string dirs = path ? path : "/usr/bin:/bin";
    size_t start = 0;
    while (start <= dirs.size()) {
        const size_t end = std::min(dirs.find(':', start), dirs.size());
        const std::string candidate = dirs.substr(start, end - start) + "/" + name;
        if (end > start && ::access(candidate.c_str(), X_OK) == 0) return candidate;
        start = end + 1;
    }
    return "";
}

// Runs a program with arguments, its output to stderr; its exit status (-1: could not start it).
int run_program(const std::string& program, const std::vector<std::string>& args) {
    std::vector<char*> argv;
    argv.push_back(const_cast<char*>(program.c_str()));
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    const pid_t pid = ::fork();
    if (pid < 0) return -1;
    if (pid == 0) {
        ::execv(program.c_str(), argv.data());
        ::_exit(127);
    }
    int status = 0;
    while (::waitpid(pid, &status, 0) < 0)
        if (errno != EINTR) return -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// A progress bar of a sequence on a terminal (stderr): frames done, the last frame's time, the ETA.
void sequence_progress(int done, int total, double frame_ms, double elapsed_ms) {
    if (!::isatty(2)) return;
    constexpr int kWidth = 30;
    const int filled = total ? kWidth * done / total : kWidth;
    const double eta_s = done ? elapsed_ms / done * (total - done) * 1e-3 : 0.0;
    std::string bar(size_t(filled), '#');
    bar.resize(kWidth, '.');
    std::fprintf(
        stderr, "\rmeso: [%s] %d/%d frames, %.0f ms/frame, ETA %s   ", bar.c_str(), done, total, frame_ms,
        done ? (eta_s >= 120 ? strf("%.0f min", eta_s / 60.0) : strf("%.0f s", eta_s)).c_str() : "-");
    std::fflush(stderr);
}

}  // namespace

int run_render(const SceneDescription& description, const RenderFlags& flags) {
    namespace fs = std::filesystem;
    // Refuse a bad output (extension, folder, pattern) or flag before any work.
    check_output(flags.output, {".png", ".exr", ".jpg", ".jpeg"});
    const bool pattern = has_frame_pattern(flags.output);
    if (flags.turntable < 0 || flags.turntable > 100000)
        throw Error("--turntable",
                    "must be a frame count in [1, 100000], got " + std::to_string(flags.turntable));
    if (!(flags.fps > 0.0f && flags.fps <= 1000.0f))
        throw Error("--fps", strf("must be in (0, 1000], got %g", double(flags.fps)));
    const bool sequence = flags.turntable > 0 || !flags.frames.empty();
    if (flags.turntable > 0 && !flags.frames.empty())
        throw Error("--frames", "give --frames or --turntable, not both");
    const FrameRange range = flags.frames.empty() ? FrameRange{0, std::max(1, flags.turntable) - 1, 1}
                                                  : parse_frames(flags.frames);
    if (!flags.video.empty()) {
        check_output(flags.video, {".mp4"});
        if (!sequence) throw Error("--video", "needs a sequence: --frames A:B or --turntable N");
    }
    if (sequence && !pattern && flags.video.empty())
        throw Error(flags.turntable > 0 ? "--turntable" : "--frames",
                    "-o needs a frame number in its name, e.g. -o frame_%04d.png");
    if (!pattern && sequence && fs::path(flags.output).filename() != "meso.png")
        throw Error("-o", "a sequence needs a frame number in its name, e.g. -o frame_%04d.png");
    if (flags.quality < 1 || flags.quality > 100)
        throw Error("--quality", "must be in [1, 100], got " + std::to_string(flags.quality));
    const std::string ffmpeg = flags.video.empty() ? "" : find_program("ffmpeg");
    if (!flags.video.empty() && ffmpeg.empty())
        throw Error("--video", "ffmpeg is not installed (apt-get install ffmpeg; the set-up installs it)");
    if (flags.passes && fs::path(flags.output).extension() != ".exr")
        throw Error("--passes", "are channels of an EXR image: give -o NAME.exr");
    if (flags.reference && flags.backend != "cpu")
        throw Error("--reference", "is a CPU renderer of its own: give it without --backend");
    auto renderer =
        flags.reference ? make_reference_renderer(flags.samples_per_voxel) : make_backend(flags.backend);
    Scene sc = build_scene(description, terminal_progress());
    print_notes(sc, false, flags.verbose);
    if (!flags.frames.empty() && !sc.animated())
        warn("the scene has no animation: every frame of --frames is the same image");
    VisibilitySorter sorter;
    Framebuffer fb;
    const Camera start = sc.camera;
    ImageWriteOptions write;
    write.jpeg_quality = flags.quality;
    // The video's frames: the sequence's own files where they are PNG or JPEG, else PNG copies in a
    // folder of their own, numbered from 0.
    std::string video_dir;
    const std::string ext = fs::path(flags.output).extension().string();
    const bool video_reads_output = pattern && ext != ".exr";
    if (!flags.video.empty()) {
        std::string tmpl =
            (fs::path(flags.video).parent_path().empty() ? fs::path(".")
                                                         : fs::path(flags.video).parent_path()) /
            ".meso-video-XXXXXX";
        if (!::mkdtemp(tmpl.data())) throw Error(flags.video, "cannot make a folder for its frames");
        video_dir = tmpl;
    }
    struct Cleanup {
        std::string dir;
        ~Cleanup() {
            std::error_code ec;
            if (!dir.empty()) std::filesystem::remove_all(dir, ec);
        }
    } cleanup{video_dir};
    const int frames = range.count();
    const auto t_start = Clock::now();
    const bool bar = sequence && ::isatty(2) && !flags.verbose;
    const bool lines = !sequence || flags.verbose || !::isatty(1);
    std::vector<double> frame_ms;
    for (int n = 0; n < frames; ++n) {
        const int k = range.first + n * range.step;
        const auto t_frame = Clock::now();
        if (flags.turntable > 0) turn_view(sc, start, 360.0f * float(k) / float(frames));
        if (!flags.frames.empty()) pose_scene(sc, float(k) / flags.fps);
        const std::string path = pattern ? frame_path(flags.output, k) : flags.output;
        RenderPasses passes;
        const FrameResult frame = flags.passes
                                      ? render_frame_passes(sc, sc.settings, sorter, *renderer, fb, passes)
                                      : render_frame(sc, sorter, *renderer, fb);
        write.passes = flags.passes ? &passes : nullptr;
        if (frame.order && (n == 0 || flags.verbose)) {
            if (bar) end_progress(), std::fprintf(stderr, "\r%-100s\r", "");
            if (lines || n == 0)
                std::printf("meso: %s\n", sort_summary(frame.order->stats, sc.description.sort).c_str());
            if (frame.order->stats.cycles)
                warn(
                    strf("%zu visibility cycles among %zu tets; the pixels they cover are drawn in exact "
                         "per-pixel order",
                         frame.order->stats.cycles, frame.order->stats.cycle_tets.size()));
        }
        const RenderStats& rs = frame.stats;
        if (pattern || !sequence) write_image(fb, path, write);
        if (!video_dir.empty()) {
            const std::string v = video_dir + "/" + strf("v_%06d.png", n);
            if (video_reads_output) {
                std::error_code ec;
                fs::create_hard_link(path, v, ec);
                if (ec) fs::copy_file(path, v, ec);
                if (ec) throw Error(v, "cannot link the frame for the video: " + ec.message());
            } else {
                ImageWriteOptions plain = write;
                plain.passes = nullptr;
                write_image(fb, v, plain);
            }
        }
        frame_ms.push_back(ms_since(t_frame));
        if (flags.verbose)
            std::printf("meso: render: %llu pixel-tet tests, %llu covered pixels\n",
                        (unsigned long long)rs.pixel_tests, (unsigned long long)rs.covered_pixels);
        if (lines) {
            const std::string which = sequence ? strf(" frame %d (%d/%d)", k, n + 1, frames) : "";
            const std::string rays = sc.settings.spp > 1 ? strf(", %d rays/pixel", sc.settings.spp) : "";
            const std::string shadows = frame.shadow_maps
                                            ? strf(", %zu shadow map%s %.1f ms", frame.shadow_maps,
                                                   frame.shadow_maps > 1 ? "s" : "", frame.shadow_ms)
                                            : "";
            const std::string texture =
                rs.texture_voxels
                    ? strf(", texture %.1f MB (%.1f B/voxel)", double(rs.texture_bytes) / 1048576.0,
                           double(rs.texture_bytes) / double(rs.texture_voxels))
                    : "";
            // The density's floor and ceiling where set (a segment's N is then clamped by them).
            const RenderSettings& st = sc.settings;
            const std::string density =
                (st.min_samples_per_voxel > 0.0f
                     ? strf(" (at least %g a voxel)", double(st.min_samples_per_voxel))
                     : std::string()) +
                (st.max_samples_per_voxel > 0.0f && !st.opaque
                     ? strf(" (at most %g a voxel)", double(st.max_samples_per_voxel))
                     : std::string()) +
                (st.fewer_samples_below > 0.0f && !st.opaque && std::string(renderer->name()) == "cpu"
                     ? strf(" (fewer where T < %g)", double(st.fewer_samples_below))
                     : std::string());
            std::printf(
                "meso: render %s%s: %.1f ms, %dx%d%s, %d samples/segment%s, %.2f M segments, %.1f M samples "
                "(%.0f M samples/s)%s%s -> %s\n",
                renderer->name(), which.c_str(), rs.ms, fb.width, fb.height, rays.c_str(), st.samples,
                density.c_str(), double(rs.segments) * 1e-6, double(rs.samples) * 1e-6,
                double(rs.samples) / (rs.ms * 1e3), shadows.c_str(), texture.c_str(),
                pattern || !sequence ? path.c_str() : "(video)");
        }
        if (rs.ms_first_use > 0.0 && flags.verbose)
            std::printf("meso: render: %.1f ms more to build the texture's caches (once per texture)\n",
                        rs.ms_first_use);
        if (bar) sequence_progress(n + 1, frames, frame_ms.back(), ms_since(t_start));
    }
    if (bar) std::fprintf(stderr, "\r%-100s\r", "");
    if (sequence) {
        std::vector<double> sorted = frame_ms;
        std::sort(sorted.begin(), sorted.end());
        std::printf("meso: %d frames in %.1f s (median %.0f ms a frame)%s%s\n", frames,
                    ms_since(t_start) * 1e-3, sorted[sorted.size() / 2], pattern ? " -> " : "",
                    pattern ? flags.output.c_str() : "");
    }
    if (!flags.video.empty()) {
        const std::string tmp = video_dir + "/video.mp4";
        const int rc = run_program(
            ffmpeg, {"-nostdin", "-y", "-loglevel", "error", "-framerate", strf("%g", double(flags.fps)),
                     "-i", video_dir + "/v_%06d.png", "-c:v", "libx264", "-pix_fmt", "yuv420p", "-vf",
                     "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-f", "mp4", tmp});
        if (rc != 0) throw Error(flags.video, strf("ffmpeg failed (exit status %d); no video written", rc));
        std::error_code ec;
        fs::rename(tmp, flags.video, ec);
        if (ec) throw Error(flags.video, "cannot write: " + ec.message());
        std::printf("meso: video: %d frames at %g fps -> %s\n", frames, double(flags.fps),
                    flags.video.c_str());
    }
    return 0;
}

}  // namespace meso::app
