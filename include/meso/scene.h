// A scene: what to render (mesh, shell, texture, view, lights, settings) and the policies that make
// any mesh render something sensible with no options (DESIGN section 15): the default thickness and
// its refit where it would fold, the default key light, framing. The command, the viewer and any
// program built on the library make scenes here, from a description (typed values, or a scene file:
// docs/scene-format.md), and render frames of them with any Renderer.
//
// Errors about a described value name it by its scene-file key ("thickness", "camera/eye", "samples",
// "lights/0"), so that a caller can say which option or file carried it.
#pragma once
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>
#include <optional>
#include <string>
#include <vector>

#include "meso/camera.h"
#include "meso/mesh.h"
#include "meso/render.h"
#include "meso/shell.h"
#include "meso/visibility.h"
#include "meso/volume.h"

namespace meso {

// The camera of a scene before the mesh is known: with neither eye nor target, it frames the shell's
// bounding sphere; with one of them, the other is the shell's centre / the framing eye.
struct ViewDescription {
    int width = 512, height = 512;
    std::optional<glm::vec3> eye, target;
    glm::vec3 up{0.0f, 1.0f, 0.0f};
    float fov_degrees = 40.0f;  // vertical
    // An orthographic view (DESIGN section 9) instead, ortho_height object units tall (none: the
    // framed bounding sphere's diameter).
    bool orthographic = false;
    std::optional<float> ortho_height;
    // Around the target instead of an eye: azimuth and elevation in degrees (azimuth about the up axis,
    // 0 along the direction closest to +z, 90 towards +x; elevation above the plane normal to up) and a
    // distance (<= 0: the framing's). Refused together with an eye.
    std::optional<glm::vec3> orbit;
};

// What the paper reports for a scene (Table 1), for benchmarks.
struct PaperFigures {
    int triangles = 0;  // the paper's count: base triangles x 3 tets x 4 faces
    int samples = 0;
    double fps = 0.0;
    std::string texture;
};

// The render settings a scene starts from: RenderSettings' with the command's background and base.
RenderSettings default_scene_settings();

struct SceneDescription {
    std::string name;                         // for reports (meso bench's table)
    std::string mesh = "sphere:segments=96";  // generator spec or mesh file (make_mesh)
    std::optional<UvMode> uv;                 // generated uv; none: the file's (spherical if it has none)
    std::string texture = "fur";              // texture generator spec (make_texture)
    std::optional<float> thickness;           // none: a fraction of the bounding radius, refitted
    std::optional<float> unit_length;         // L0; none: thickness / texture depth
    glm::vec2 tiling{12.0f, 6.0f};
    bool fit_thickness = false;
    ViewDescription view;
    RenderSettings render = default_scene_settings();  // lights empty: the default key light
    SortMethod sort = SortMethod::Sxmpvo;
    PaperFigures paper;

    // The default scene (the default mesh) is a fur sphere, with a deeper default shell.
    bool default_mesh() const { return mesh == SceneDescription{}.mesh; }
};

// Reads a scene file onto `description` (only the keys it has; a relative mesh path is relative to the
// file's folder). Throws Error naming the file and the JSON path of a bad value
// ("scene.json: /camera/eye: expected an array of 3 numbers").
void read_scene_file(const std::string& path, SceneDescription& description);

// What building a scene found, for the caller to show (the library prints nothing).
struct SceneNote {
    enum class Kind { Summary, Warning, Detail } kind;  // Detail: for verbose output
    std::string text;
};

// A built scene. Other objects and animation tracks join it here (the lighting and animation issues):
// what the renderers read stays the FrameInput that render_frame assembles.
struct Scene {
    SceneDescription description;
    TriangleMesh mesh;
    ShellOptions shell_options;  // as built: a refitted default thickness is what was used
    Shell shell;
    Volume volume;
    Camera camera;
    RenderSettings settings;  // the description's, with L0 and the default key light filled in
    std::vector<SceneNote> notes;
    double ms_shell = 0.0;  // building the shell
};

// Builds the mesh, shell, texture, camera and settings. A default thickness that folds the shell is
// fitted where it would fold, and halved (up to 6 times) only if even that folds; a thickness that was
// asked for is never changed without fit_thickness: its fold is an error.
Scene build_scene(const SceneDescription& description);

// Recomputes the shell's positions, planes and maps from the mesh (nothing precomputed: what a
// deforming mesh needs every frame). Returns the milliseconds it took.
double update_scene_geometry(Scene& scene);

// The default key light: over the viewer's right shoulder, whatever the mesh.
Light default_key_light(const Camera& camera);

// One frame: the visibility order when the renderer needs one (Renderer::needs_order), then the
// render, with the tets on visibility cycles drawn in exact per-pixel order.
struct FrameResult {
    const VisibilityOrder* order = nullptr;  // owned by the sorter; null when none was needed
    double sort_ms = 0.0;
    RenderStats stats;
};
FrameResult render_frame(const Scene& scene, VisibilitySorter& sorter, Renderer& renderer, Framebuffer& out);
// The same with settings other than the scene's (a benchmark's override, a viewer's panel).
FrameResult render_frame(const Scene& scene, const RenderSettings& settings, VisibilitySorter& sorter,
                         Renderer& renderer, Framebuffer& out);

}  // namespace meso
