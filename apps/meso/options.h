// The options every `meso` subcommand builds a scene from, and scene files (docs/scene-format.md) that
// set them: the command line reads a scene file first, then its own options override the file's values.
#pragma once
#include <optional>
#include <string>
#include <vector>

namespace meso::app {

struct SceneOptions {
    std::string mesh = "sphere:segments=96";
    std::string texture = "fur";
    std::optional<float> thickness, unit_length;
    std::string tiling = "12,6";
    bool fit_thickness = false;
    std::string uv;
    int width = 512, height = 512;
    std::string eye, target, up = "0,1,0";
    float fov = 40.0f;
    int threads = 0;
    bool verbose = false;
};

struct RenderOptions {
    std::string sort = "sxmpvo";
    int samples = 10;
    float min_samples_per_voxel = 0.0f;
    bool opaque = false, unlit = false, no_base = false, no_packets = false;
    std::string background = "0.06,0.06,0.08,1";
    std::string base_color = "0.3,0.22,0.15";
    std::vector<std::string> lights;
    int mip_level = -1;
    bool reference = false;
    float samples_per_voxel = 8.0f;
};

// What the paper reports for a scene (Table 1), for `meso bench`.
struct PaperRow {
    std::string name;
    int triangles = 0;  // the paper's count: base triangles x 3 tets x 4 faces
    int samples = 0;
    double fps = 0.0;
    std::string texture;
};

// Reads a scene file onto the options (only the keys it has). Throws meso::Error naming the file and
// the JSON path of a bad value ("scene.json: /camera/eye: expected 3 numbers").
void apply_scene_file(const std::string& path, SceneOptions& scene, RenderOptions& render, PaperRow& paper);

}  // namespace meso::app
