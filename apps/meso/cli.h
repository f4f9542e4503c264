// The `meso` command: its options, one run_* per subcommand (one file each), and what they share. The
// options are declared in main.cpp (CLI11, slow to compile, stays in one file); scenes are built by
// the library (meso/scene.h) from a description that scene_options.cpp makes of a scene file and the
// options that override it.
#pragma once
#include <chrono>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "meso/error.h"
#include "meso/scene.h"

namespace meso::app {

// The options that describe a scene (render, shell, sort). `given` holds the names of those given on
// the command line: they override the scene file, whose values override the defaults.
struct SceneFlags {
    std::string scene_file;
    std::string mesh, texture, uv, tiling, eye, target, up, orbit, up_axis, mesh_animation;
    float mesh_fps = 24.0f;
    float thickness = 0.0f, tile_size = 0.0f, max_memory_mib = 0.0f, unit_length = 0.0f, fov = 0.0f,
          ortho_height = 0.0f;
    bool ortho = false;
    int width = 0, height = 0;
    bool fit_thickness = false;
    std::string sort;
    int samples = 0, spp = 1;
    float min_samples_per_voxel = 0.0f, max_samples_per_voxel = 0.0f, fewer_samples_below = 0.0f;
    bool opaque = false, unlit = false, no_base = false, no_packets = false, no_fog_runs = false;
    std::string background, base_color;
    std::vector<std::string> lights;
    int mip_level = -1;
    float lod_bias = 0.0f;
    std::string filter;
    std::string shadows, base_texture;
    int shadow_res = 0;
    std::vector<std::string> objects;
    float time = 0.0f;
    std::set<std::string> given;
    bool has(const std::string& flag) const { return given.count(flag) != 0; }
};
// The flags' starting values, which --help shows: the library's defaults.
SceneFlags default_scene_flags();

// Where each value of a scene came from, so that an error about it (named by its scene-file key, as
// the library names it) names the option or the file's key that carried it.
class Origins {
  public:
    void set(const std::string& key, const std::string& origin) { by_key_[key] = origin; }
    // The error with its input renamed when it is a key we know the origin of.
    Error rename(const Error& e) const;

  private:
    std::map<std::string, std::string> by_key_;
};

// The scene file (if any) with the given options applied over it. Errors in an option's value name
// the option; `origins` learns which key came from where.
SceneDescription describe_scene(const SceneFlags& flags, Origins& origins);

// Prints what building the scene found (warnings always; the summary unless quiet; details when
// verbose, with the camera as a ready --eye --target --up --fov line).
void print_notes(const Scene& scene, bool quiet, bool verbose);
// Progress on a terminal (stderr, one line overwritten in place, at most ten times a second; nothing
// when stderr is not a terminal). end_progress() clears the line before the next report.
Progress terminal_progress();
void end_progress();
void warn(const std::string& text);
// An output path whose folder exists and whose extension is one of `extensions` (checked before any
// work; the file is written at the end).
void check_output(const std::string& path, const std::vector<std::string>& extensions);
// An -o path with a printf frame number ("frame_%04d.png": %d with an optional 0 flag and width, %%
// for a percent sign): whether it has one, and the path of frame k. Throws Error on any other %.
bool has_frame_pattern(const std::string& path);
std::string frame_path(const std::string& pattern, int frame);

struct RenderFlags {
    std::string backend = "cpu";  // cpu or gl
    bool reference = false;
    float samples_per_voxel = 8.0f;
    std::string output = "meso.png";
    int quality = 90;    // JPEG
    int turntable = 0;   // frames around the target; 0: one image
    std::string frames;  // "A:B[:STEP]": frames of the scene's animation
    float fps = 24.0f;
    std::string video;    // an mp4 of the sequence, by ffmpeg
    bool passes = false;  // depth, normal, opacity and shell-alone channels in the EXR
    bool verbose = false;
};
struct BenchFlags {
    std::string backend = "cpu";
    std::vector<std::string> scenes;
    int width = 512, height = 512, repeat = 5;
    std::string json;
    bool reference = true;
    float min_samples_per_voxel = -1.0f;  // < 0: each scene's own (the paper's fixed N by default)
    float max_samples_per_voxel = -1.0f;  // the same
    float fewer_samples_below = -1.0f;    // the same
    std::string shadows = "none";         // the main table without; a mode: its cost per frame beside it
    std::string filter;                   // every scene's mip filter; "": each scene's own
};
struct GalleryFlags {
    std::vector<std::string> scenes, meshes, textures;
    std::string dir;
    int width = 256, height = 256, columns = 4;
};
struct FilterCheckFlags {
    float distance = 1.0f;  // the eye at target + distance (eye - target)
    int supersample = 8;    // the reference's rays per pixel side
    std::string motion = "none";
    int frames = 12;
    int levels = 0;  // > 0: also levels 1..levels of the matched filter, forced
    std::string json;
    std::string images;  // a folder: each variant's first frame and the reference's, as PNG
    // The eye and target are the check's own (7, 5, 8) and the origin, not the user's: a scene far
    // from unit size is then seen from its centre plus (7, 5, 8) times its scale (run_filter_check).
    bool default_view = false;
};
struct ViewFlags {
    std::string backend = "auto";  // gl, cpu (the CPU renderer's image shown), auto (gl on a GPU)
    std::string screenshot;        // written at S, and after --frames
    int frames = 0;                // > 0: render this many frames, write the screenshot, exit
    float spin = 0.0f;             // degrees a frame about the up axis (a scripted orbit)
    bool window = false;           // the screenshot of --frames is the whole window, panel and all
    int move_scale = 2;            // the image's size divided by this while the view moves (1: never)
};
struct CompareFlags {
    std::string a, b, diff;
    float diff_scale = 10.0f;
};

int run_render(const SceneDescription& scene, const RenderFlags& flags);
int run_shell(const SceneDescription& scene, const std::string& output, bool verbose);
int run_sort(const SceneDescription& scene, bool check, const std::string& output, bool verbose);
int run_compare(const CompareFlags& flags);
int run_bench(const BenchFlags& flags);
int run_view(const SceneDescription& scene, const ViewFlags& flags);
int run_filter_check(const SceneDescription& scene, const FilterCheckFlags& flags);
int run_gallery(const GalleryFlags& flags);
int run_textures(const std::string& name);
int run_texture(const std::string& spec, const std::string& output, float thickness, float unit_length);
int run_meshes(const std::string& name, bool formats);

// The renderer --backend names (cpu, gl); throws Error("--backend", ...) on another name, or the gl
// renderer's own error where no OpenGL 4.5 context can be had.
std::unique_ptr<Renderer> make_backend(const std::string& backend);

// Shared helpers.
using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t);
std::string strf(const char* format, ...) __attribute__((format(printf, 1, 2)));
std::string sort_summary(const SortStats& stats, SortMethod method);
// The scene files of the project whose names start with `prefix`: ./scenes when run from the source
// tree, else the folder the command was built from.
std::vector<std::string> project_scenes(const std::string& prefix);

}  // namespace meso::app
