// A scene: what to render (mesh, shell, texture, view, lights, settings) and the policies that make
// any mesh render something sensible with no options (DESIGN section 15): the default thickness and
// its refit where it would fold, the default key light, framing. The command, the viewer and any
// program built on the library make scenes here, from a description (typed values, or a scene file:
// docs/scene-format.md), and render frames of them with any Renderer.
//
// Errors about a described value name it by its scene-file key ("thickness", "camera/eye", "samples",
// "lights/0"), so that a caller can say which option or file carried it.
#pragma once
#include <array>
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "meso/camera.h"
#include "meso/mesh.h"
#include "meso/progress.h"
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

constexpr glm::vec2 kDefaultTiling{12.0f, 6.0f};
constexpr float kDefaultTiles = 72.0f;     // as many as the 12 x 6 of the default sphere
constexpr float kMaxUvStretch = 2.5f;      // density spread or mean anisotropy beyond which a uv is unusable
constexpr float kThicknessPerTile = 0.2f;  // default shell height over the tile size, in object units

// What the paper reports for a scene (Table 1), for benchmarks.
struct PaperFigures {
    int triangles = 0;  // the paper's count: base triangles x 3 tets x 4 faces
    int samples = 0;
    double fps = 0.0;
    std::string texture;
};

// An opaque object of the scene (drawn with the shell, no texture volume): a mesh file or generator
// spec, or "ground": a plane under the shell, four times its bounding radius across, just below its
// lowest point. Placed by scale, then rotation (degrees about x, then y, then z), then translation.
struct ObjectDescription {
    std::string mesh;
    glm::vec3 scale{1.0f}, rotate{0.0f}, translate{0.0f};
    glm::vec3 colour{0.6f};
    std::string texture;  // a colour image (PNG, JPEG, EXR) mapped by the mesh's uv; "" none
};

// What a scene does over time (paper plates B and F; docs/scene-format.md, "animation"). Nothing is
// precomputed: each frame deforms the rest mesh, sets the thickness and texture, updates the shell.
struct AnimationDescription {
    float duration = 0.0f;  // seconds of a sequence (`--frames` default range); 0: a still scene
    enum class Deform { None, Wave, Breathe, Bend } deform = Deform::None;
    // Wave: a bulge along the normals, amplitude * sin(2 pi (s / wavelength - t / period)) with s the
    // position along `axis` (a wave running along a tube); Breathe: positions scaled about the centre
    // by 1 + amplitude * sin(2 pi t / period); Bend: the mesh bent about `axis` through its centre, up
    // to `amplitude` radians at its ends along the longest extent, times sin(2 pi t / period).
    float amplitude = 0.0f, wavelength = 1.0f, period = 2.0f;
    glm::vec3 axis{0.0f, 1.0f, 0.0f};
    // The shell's height times 1 + thickness_amplitude * sin(2 pi t / thickness_period).
    float thickness_amplitude = 0.0f, thickness_period = 2.0f;
    glm::vec2 drift{0.0f};  // the texture's uv moves by drift * t (tiles per second)
    // The top of the shell's uv offset along u by sway * sin(2 pi t / sway_period) tiles: strands lean
    // back and forth (the texture's map sheared, the volume unchanged).
    float sway = 0.0f, sway_period = 2.0f;
    // A numeric key of the texture spec animated: value = rate * t + mean + amplitude * sin(2 pi t /
    // period); the volume is regenerated each frame (clouds:phase evolves the clouds).
    struct TextureKey {
        std::string key;
        float rate = 0.0f, mean = 0.0f, amplitude = 0.0f, period = 2.0f;
    };
    std::vector<TextureKey> texture_keys;
    // The camera: turning `orbit` degrees a second about the up axis through its target, and its
    // distance from the target times 1 + recede * t (a view receding into the distance: a filter's test).
    float orbit = 0.0f, recede = 0.0f;
    // The mesh file's own motion (load_mesh_motion): a numbered sequence's frames at mesh_fps, or the
    // file's animation of this name or number ("" the first it has; "none": the file stands still).
    std::string mesh_animation;
    float mesh_fps = 24.0f;
    bool moves_camera() const { return orbit != 0.0f || recede != 0.0f; }
    bool animated() const {
        return deform != Deform::None || thickness_amplitude != 0.0f || drift != glm::vec2(0.0f) ||
               sway != 0.0f || !texture_keys.empty() || moves_camera();
    }
};
AnimationDescription::Deform parse_deform(const std::string& text);  // throws Error("animation/deform")

// The render settings a scene starts from: RenderSettings' with the command's background and base.
RenderSettings default_scene_settings();

struct SceneDescription {
    std::string name;                         // for reports (meso bench's table)
    std::string mesh = "sphere:segments=96";  // generator spec or mesh file (make_mesh)
    // The texture mapping (DESIGN section 15, "A tile the same size everywhere"). A mesh file's own uv
    // is rescaled chart by chart to object units and used if its stretch is acceptable (kMaxUvStretch),
    // else replaced by an atlas (UvMode::Auto); in object units, a tile spans tile_size (none: from
    // the mesh's area, kDefaultTiles tiles over it). Counting repeats instead (tiling) is what a
    // generator mesh's uv, a generated spherical/cylindrical/planar uv, or a given tiling gets.
    std::optional<UvMode> uv;              // generated uv; none: as above
    std::optional<float> tile_size;        // object units per tile, where uv is in object units
    std::optional<glm::vec2> tiling;       // repeats across u, v; none: kDefaultTiling where counted
    std::string texture = "fur";           // texture generator spec (make_texture)
    MipFilter filter = kDefaultMipFilter;  // how the texture's mip levels are made
    std::optional<float> thickness;        // none: from the tile or the bounding radius, refitted
    std::optional<float> unit_length;      // L0; none: thickness / texture depth
    bool fit_thickness = false;
    size_t max_memory = 0;  // bytes a mesh file's import may take (LoadOptions); 0: half the machine's
    // The mesh's up axis: a Z-up mesh is turned Y-up (z_up_to_y_up) before anything else, so that it
    // stands up and faces the default view. Auto: what the file says (MeshFileInfo); y for generators.
    enum class UpAxis { Auto, Y, Z } up_axis = UpAxis::Auto;
    // A mesh given in memory instead of `mesh` (a program's own, or a deformed one), used as a file's.
    std::shared_ptr<const TriangleMesh> mesh_data;
    std::vector<ObjectDescription> objects;
    // The base's albedo: "" (base_color), a colour image mapped by the base's uv, or "earth[:seed=N]",
    // a procedural Earth (continents from noise, oceans, ice caps) mapped by direction from the centre.
    std::string base_texture;
    AnimationDescription animation;
    float time = 0.0f;  // seconds: the pose build_scene gives the scene (pose_scene changes it)
    ViewDescription view;
    RenderSettings render = default_scene_settings();  // lights empty: the default key light
    SortMethod sort = SortMethod::Sxmpvo;
    PaperFigures paper;

    // The default scene (the default mesh) is a fur sphere, with a deeper default shell.
    bool default_mesh() const { return mesh == SceneDescription{}.mesh; }
};

// "auto", "y" or "z"; throws Error("up_axis", ...) otherwise.
SceneDescription::UpAxis parse_up_axis(const std::string& text);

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
    std::vector<OpaqueObject> objects;  // other opaque meshes, in the shell's coordinates
    Camera camera;
    RenderSettings settings;  // the description's, with L0 and the default key light filled in
    std::vector<SceneNote> notes;
    double ms_shell = 0.0;  // building the shell
    // The texture mapping used: counted repeats (tiling), or object units with a tile size; how the uv
    // came about ("file", "file, rescaled", "auto", "spherical", ...), and its stretch under the tiling.
    glm::vec2 tiling{1.0f};
    float tile_size = 0.0f;  // 0: counted repeats
    // The rest pose animation starts from: the mesh's positions, the tets' texture coordinates.
    std::vector<glm::vec3> rest_positions;
    std::vector<std::array<glm::vec3, 4>> rest_uvw;
    float rest_thickness = 0.0f;
    Camera rest_camera;  // the view at time 0 (an animation's orbit and recede move it from there)
    std::vector<float> rest_vertex_thickness;
    float time = 0.0f;  // the pose's
    // The mesh file's motion (null: none): for each vertex of `mesh` the file's vertex it follows (the
    // uv mapping copies vertices at seams), then the midpoints a fitted shell's refinement added, each
    // the middle of its two vertices; Z-up files turned as the mesh was.
    std::shared_ptr<const MeshMotion> motion;
    std::vector<uint32_t> motion_source;
    std::vector<std::array<uint32_t, 2>> motion_midpoints;
    bool motion_z_up = false;
    // Whether anything moves (the description's animation or the mesh file's motion), and the seconds
    // of a sequence: the description's duration, else the motion's.
    bool animated() const { return description.animation.animated() || motion != nullptr; }
    float duration() const {
        return description.animation.duration > 0.0f || !motion ? description.animation.duration
                                                                : motion->duration();
    }
    std::string uv_source;
    UvStretch uv_stretch;
};

// Builds the mesh, shell, texture, camera and settings. A default thickness that folds the shell is
// fitted where it would fold, and halved (up to 6 times) only if even that folds; a thickness that was
// asked for is never changed without fit_thickness: its fold is an error.
Scene build_scene(const SceneDescription& description, const Progress& progress = {});

// Recomputes the shell's positions, planes and maps from the mesh (nothing precomputed: what a
// deforming mesh needs every frame). Returns the milliseconds it took.
double update_scene_geometry(Scene& scene);

// The default key light: over the viewer's right shoulder, whatever the mesh.
Light default_key_light(const Camera& camera);

// Poses the scene at `time` seconds (its description's animation): the mesh deformed from its rest
// positions, the thickness and texture mapping set, the shell updated (refitted where the fit asks),
// the volume regenerated where a texture key moves. Deterministic: the same time gives the same scene,
// whatever was posed before. Returns the milliseconds it took.
double pose_scene(Scene& scene, float time);
// The rest mesh's positions deformed to `time` by `animation` (what pose_scene applies).
std::vector<glm::vec3> deform_positions(const AnimationDescription& animation, const TriangleMesh& rest,
                                        float time);
// The procedural Earth as an equirectangular colour image (width x width / 2).
SurfaceTexture make_earth_texture(int width, uint64_t seed);

// One frame: the visibility order when the renderer needs one (Renderer::needs_order), then the
// render, with the tets on visibility cycles drawn in exact per-pixel order.
struct FrameResult {
    const VisibilityOrder* order = nullptr;  // owned by the sorter; null when none was needed
    double sort_ms = 0.0;
    double shadow_ms = 0.0;  // rendering the shadow maps
    size_t shadow_maps = 0;
    RenderStats stats;
};
FrameResult render_frame(const Scene& scene, VisibilitySorter& sorter, Renderer& renderer, Framebuffer& out);
// Shadow maps kept from frame to frame while what they depend on stays (the shell's geometry and the
// texture by their revisions, the objects, the lights, the shadow settings and modes, the frame's larger
// side): a viewer whose camera moves renders them once. A shell or texture of revision 0 is never
// reused. FrameResult::shadow_maps counts them either way; shadow_ms is 0 where they were reused.
struct ShadowCache {
    std::vector<ShadowMap> maps;
    std::string key;  // what they were made for
};
// The same with settings other than the scene's (a benchmark's override, a viewer's panel), and maps
// from `cache` where they still hold.
FrameResult render_frame(const Scene& scene, const RenderSettings& settings, VisibilitySorter& sorter,
                         Renderer& renderer, Framebuffer& out, ShadowCache* cache = nullptr);

// The frame and its compositing passes (RenderPasses: depth, normal, opacity, the shell alone), at the
// frame's resolution (with spp > 1 the depth and normal are of each pixel's centre ray; the layers
// are averaged as the pixels). The depth is a depth-mode light pass from the camera: the renderer's
// own march. Throws Error("passes", ...) where the renderer cannot give the shell-alone layers.
FrameResult render_frame_passes(const Scene& scene, const RenderSettings& settings, VisibilitySorter& sorter,
                                Renderer& renderer, Framebuffer& out, RenderPasses& passes,
                                ShadowCache* cache = nullptr);

}  // namespace meso
