// What both renderers share: lights, settings, the framebuffer, and the small interface they implement
// (DESIGN section 2). The shading maths both use lives in render/shading.h.
#pragma once
#include <cstdint>
#include <glm/vec3.hpp>
#include <glm/vec4.hpp>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "meso/camera.h"
#include "meso/shadow.h"
#include "meso/shell.h"
#include "meso/visibility.h"
#include "meso/volume.h"

namespace meso {

struct Light {
    enum class Type { Directional, Point } type = Type::Directional;
    glm::vec3 vector{0.37139f, 0.74278f,
                     0.55709f};         // unit, towards the light (directional); position (point)
    glm::vec3 colour{1.0f};             // radiance; a point light's falls off as 1 / distance^2
    std::optional<ShadowMode> shadows;  // this light's shadow mode; none: RenderSettings::shadows.mode
};
// A light from its type, direction (towards the light; normalised here) or position, and colour;
// throws Error("light", ...) on a zero direction, a negative colour or a non-finite value.
Light make_light(Light::Type type, glm::vec3 vector, glm::vec3 colour);
// "dir:X,Y,Z[:R,G,B]" or "point:X,Y,Z[:R,G,B]"; throws Error("light", ...) saying what is wrong.
Light parse_light(const std::string& text);

// A colour image on an opaque surface (linear RGB, row by row from the top, wrapping, read
// bilinearly): mapped by the surface's uv, or by direction from a centre (Spherical: longitude along u
// from +x towards -z, latitude along v from the north pole +y), as the procedural Earth is. Its mip
// pyramid (build_mips) lets a renderer read it at the pixel's footprint, as a GPU reads a mipmapped
// texture: trilinearly, between the two levels about the footprint's log2 size in texels.
struct SurfaceTexture {
    int width = 0, height = 0;
    std::vector<glm::vec3> texels;
    enum class Mapping { Uv, Spherical } mapping = Mapping::Uv;
    glm::vec3 centre{0.0f};
    glm::vec2 uv_scale{1.0f};  // Uv: the uv read is the surface's times this
    // Levels 1, 2, ...: each side halved (at least 1) down to 1x1, a texel the mean of what it covers
    // of the level before (a box filter, fractional at odd sides). Empty: level 0 is read everywhere.
    struct Level {
        int width = 0, height = 0;
        std::vector<glm::vec3> texels;
    };
    std::vector<Level> mips;
    void build_mips();  // makes `mips` from width, height and texels
    int level_count() const { return 1 + int(mips.size()); }
    // Texture coordinates (texels of level 0, x along the row, y down the image, centres at +0.5) of a
    // point with surface uv at `position`.
    glm::vec2 texel_coords(glm::vec2 uv, glm::vec3 position) const;
    // The colour there, read at level of detail `lod` (log2 of the footprint in level-0 texels; <= 0:
    // level 0; between levels, the two blended).
    glm::vec3 lookup(glm::vec2 uv, glm::vec3 position, float lod = 0.0f) const;
    // The same at level-0 texel coordinates c (texel_coords').
    glm::vec3 sample(glm::vec2 c, float lod) const;
};

// An opaque triangle mesh drawn with the shell (DESIGN section 8): no texture volume, the same
// lighting and shadows; it clips the shell's segments at its depth (visual masking) and casts and
// receives shadows.
struct OpaqueObject {
    std::string name;
    std::vector<glm::vec3> positions, normals;      // per vertex
    std::vector<glm::vec2> uvs;                     // per vertex, or empty
    std::vector<uint32_t> indices;                  // 3 per triangle
    glm::vec3 colour{0.6f};                         // albedo
    std::shared_ptr<const SurfaceTexture> texture;  // the albedo instead, where given
};

struct RenderSettings {
    int samples = 10;  // N samples per tet segment (DESIGN section 6)
    // Beyond the paper: a floor on the sample density, in samples per voxel of the mip level sampled
    // along the segment (0: none, N everywhere). A tet that spans many voxels gets more than N samples,
    // so that thin matter inside large tets is not stepped over.
    float min_samples_per_voxel = 0.0f;
    // Beyond the paper: a ceiling on the same density (0: none). A segment shorter than N / max voxels
    // takes ceil(max x its voxels) samples, at least one, instead of N: the paper's fixed N spends most
    // of its samples on the many short segments of a thin shell (the default fur sphere's median
    // segment crosses 2-4 voxels). Semi-transparent marches and their light passes; opaque mode's
    // surface search keeps N. With both, a segment takes N clamped to [min, max] x its voxels.
    float max_samples_per_voxel = 0.0f;
    // Beyond the paper: fewer samples where little of the pixel is left to see (Danskin and Hanrahan's
    // sampling by accumulated opacity). A segment entered where the pixel's transmittance T is below
    // this takes ceil(n T / fewer_samples_below) of the n samples the rules above give it (at least
    // one): what it adds is weighed by T, and so is its sampling error. 0: n everywhere. The CPU
    // renderer's semi-transparent marches and their light passes; opaque mode keeps its N, and the
    // OpenGL renderer, whose blending does not show a fragment the pixel's transmittance, samples as
    // with 0.
    float fewer_samples_below = 0.25f;
    bool opaque = false;        // z-buffer over samples, first a_t >= 0.5 is the hit; no sort needed
    bool unlit = false;         // emission-absorption only: colour = albedo
    std::vector<Light> lights;  // empty: no direct light (callers add a default key light)
    glm::vec3 ambient{0.2f};
    float specular = 0.2f, shininess = 32.0f;
    bool draw_base = true;  // the base surface, opaque, under the shell
    glm::vec3 base_colour{0.3f, 0.22f, 0.15f};
    // The base's albedo instead of base_colour where given (Uv mapping: the shell's base texture
    // coordinates over the tiling, uv_scale).
    std::shared_ptr<const SurfaceTexture> base_texture;
    ShadowSettings shadows;
    glm::vec4 background{0.0f, 0.0f, 0.0f, 0.0f};  // straight colour and alpha
    float unit_length = 0.0f;                      // L0 in object units (required > 0)
    int mip_level = -1;  // -1: chosen per segment from the screen footprint; k: force level k
    float lod_bias = 0.0f;
    // Each sample between two levels reads both and blends them (the paper's rule, smooth as the
    // footprint changes); false: only the nearer of the two, half the texel reads. Shadow maps' light
    // passes read one level (their filtered look-up hides the step; docs/design-notes.md, "Shadow maps").
    bool blend_levels = true;
    float termination = 0.999f;  // early ray termination once accumulated opacity exceeds this
    // The CPU renderer marches runs of 8 pixels through a tet in 8 SIMD lanes where it can (semi-
    // transparent, no glow, AVX2); false: one pixel at a time. The same image within float rounding.
    bool packets = true;
    // The CPU renderer composites a run of samples in layered bricks (a fog of one colour, unlit or
    // under directional lights: without shadow maps, or with maps the packets read at knots) as one,
    // its optical depth in closed form over the run (docs/design-notes.md, "Fog between the samples");
    // false: sample by sample, as the OpenGL renderer does. Within the N-sample march's own error of
    // each other.
    bool fog_runs = true;
    // Also fill Framebuffer::shell_layer and ::opacity (the compositing passes, render_passes); the
    // renderers that cannot leave them empty.
    bool shell_layers = false;
    // Rays per pixel (1, 4, 9, 16, ...: a square): render_frame draws the view at sqrt(spp) times the
    // resolution, so each pixel gets a stratified sqrt(spp) x sqrt(spp) grid of rays (sorted and
    // shaded as any frame's), and averages each block (a box filter), so silhouettes do not alias.
    int spp = 1;
};

// Linear RGBA, premultiplied by alpha; alpha = 1 - transmittance when the background is transparent.
struct Framebuffer {
    int width = 0, height = 0;
    std::vector<glm::vec4> pixels;  // row by row from the top
    // With RenderSettings::shell_layers (empty otherwise): the shell alone, premultiplied colour and
    // alpha, before the base and objects are composited under it; and the frame's alpha before the
    // background (the shell over the base and objects).
    std::vector<glm::vec4> shell_layer;
    std::vector<float> opacity;
    void resize(int w, int h);  // (the layers emptied)
    glm::vec4& at(int x, int y) { return pixels[size_t(y) * size_t(width) + size_t(x)]; }
    const glm::vec4& at(int x, int y) const { return pixels[size_t(y) * size_t(width) + size_t(x)]; }
};

struct RenderStats {
    uint64_t segments = 0, samples = 0;
    uint64_t covered_pixels = 0;
    uint64_t pixel_tests = 0;  // (pixel, tet) pairs whose ray was intersected with the tet
    double ms = 0.0;
    // The texture's memory as this renderer holds it: every level's texels (the volume's own, which the
    // renderer reads in place) and the caches it keeps of them (the CPU renderer's: texel words, 8-bit
    // alpha, cell bits, bricks, layer tables); and level 0's voxel count, to state it per voxel.
    size_t texture_bytes = 0, texture_voxels = 0;
    // One-time work for this frame's inputs, not counted in `ms`: the CPU renderer's caches of a
    // texture it draws for the first time (texels.h).
    double ms_first_use = 0.0;
};

struct FrameInput {
    const Shell& shell;
    const Volume& volume;
    const Camera& camera;
    std::span<const uint32_t> back_to_front;  // visibility order; ignored (may be empty) in opaque mode
    const RenderSettings& settings;
    // Tets on visibility cycles (SortStats::cycle_tets): the CPU renderer draws the pixels they may cover
    // in the exact per-pixel order instead.
    std::span<const uint32_t> exact_tets = {};
    std::span<const OpaqueObject> objects = {};  // drawn with the base, clipping the shell
    std::span<const ShadowMap> shadows = {};     // the lights' maps (render_shadow_maps)
};

// What every renderer refuses before it draws: a texture with no levels, L0 not positive, N out of
// [1, 4096], objects whose arrays disagree. Throws Error naming the input.
void check_frame_input(const FrameInput& input);

// A frame's compositing passes (render_passes), row by row as a Framebuffer's pixels.
struct RenderPasses {
    int width = 0, height = 0;
    // The view depth (along the camera's forward axis) of the first point of each pixel's ray where the
    // accumulated opacity passes 0.5 (the march's, as a depth shadow map finds it), else of the base's
    // or an object's hit; infinity where the ray meets none.
    std::vector<float> depth;
    // The unit world normal of the surface the depth pass makes, from the points of the pixel and its
    // nearer neighbours, facing the camera; zero where the depth is infinite.
    std::vector<glm::vec3> normal;
    std::vector<float> opacity;    // Framebuffer::opacity
    std::vector<glm::vec4> shell;  // Framebuffer::shell_layer
};

class Renderer {
  public:
    virtual ~Renderer() = default;
    virtual const char* name() const = 0;
    // What it runs on, for reports: "cpu"; "gl: OpenGL 4.5 (Core Profile) Mesa 22.3.6, llvmpipe (...)".
    virtual std::string description() const { return name(); }
    // Whether render() reads FrameInput::back_to_front for these settings (the CPU renderer: unless
    // opaque; the exact reference: never), so that callers sort only when it is used.
    virtual bool needs_order(const RenderSettings& settings) const { return !settings.opaque; }
    // Throws Error on inconsistent input (order of the wrong size, L0 not positive...).
    virtual RenderStats render(const FrameInput& input, Framebuffer& out) = 0;
    // One view of a shadow map: input.camera is the light's view, input.settings the pass's (unlit);
    // fills out.texels and, with `transmittance`, the optical-depth layers (ShadowSettings::layers).
    // Returns the milliseconds of one-time work in it (a texture's caches, as RenderStats::ms_first_use).
    // Throws Error("shadows", ...) where a renderer draws none.
    virtual double render_shadow_view(const FrameInput& input, bool transmittance, ShadowView& out);
};

// The shadow mode light `light` of these settings gets (its own, else the settings'; Auto resolved by
// the texture's kind: transmittance when semi-transparent, depth when opaque; None when unlit).
ShadowMode shadow_mode(const RenderSettings& settings, size_t light);

// The frame's shadow maps, one per light whose mode is not None, rendered by `renderer` from each
// light: a directional light's orthographic view fitted to the bounds of the shell and the objects; a
// point light's perspective view of them, or a cube of six where the light is inside their bounds.
// `frame_side`: the frame's larger side, for the default resolution.
// `sorter` orders the tets from each light where the renderer needs an order (the frame's own sorter
// will do: the maps are made before the frame's sort).
std::vector<ShadowMap> render_shadow_maps(const FrameInput& frame, int frame_side, Renderer& renderer,
                                          VisibilitySorter& sorter);

// Tiled, multithreaded (oneTBB) CPU renderer. Same image whatever the thread count.
std::unique_ptr<Renderer> make_cpu_renderer();

// The OpenGL 4.5 core renderer (the paper's GPU pipeline, DESIGN section 5): the tets drawn in the
// visibility order, each fragment's segment from the tet's planes, marched with the CPU renderer's rules
// and shared maths (meso/shading_math.h in the shaders), composited by the framebuffer's blend; the
// same settings, images within rounding of the CPU renderer's (tests: 40 dB and more). Headless by
// default (its own EGL context: surfaceless on Mesa, the device platform on a GPU driver); with
// `use_current_context`, the context current on the calling thread (a window's). Every call must come
// from the thread that made it. Throws Error("gl", ...) where no OpenGL 4.5 core context can be had, or
// meso was built without OpenGL (MESO_GL=OFF). Not yet: shadow maps (render throws Error("shadows")),
// the exact per-pixel order on visibility cycles (FrameInput::exact_tets is ignored), segment counts.
std::unique_ptr<Renderer> make_gl_renderer(bool use_current_context = false);

// The exact reference: per pixel, the ray through every tet it meets in exact depth order (no global
// sort; `back_to_front` is ignored), `samples_per_voxel` samples per level-0 voxel crossed, the same
// shading. Slow; for measuring how right an image is.
std::unique_ptr<Renderer> make_reference_renderer(float samples_per_voxel = 8.0f);

}  // namespace meso
