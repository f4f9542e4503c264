// Shadow maps (DESIGN section 8; paper section 5.3, and past it): per light, a map rendered from the
// light with the same shell, texture and renderer as the frame, queried at every sample's position, at
// the base surface and at other objects.
//
// What a texel holds is the light's transmittance along its ray as a function of the distance t from
// the light (the light view's ray parameter: the distance from the eye plane of an orthographic view,
// from the light of a perspective one):
//   - a texel's `opaque`: where an opaque surface (the base, another object, an opaque texture's hit) stops
//     the ray; in depth mode also where the accumulated opacity first exceeds the threshold (the
//     paper's map); infinity where nothing does.
//   - transmittance mode (beyond the paper, which names it as too costly): the optical depth
//     tau = -ln T of the semi-transparent medium at `layers` depths spaced evenly from where the medium
//     first absorbs to where it last does, on the texel's own ray (a deep opacity map whose layers follow
//     the medium, as Yuksel & Keyser's; the shell is thin, so a texel's range is short). Linear in tau
//     between layers, which is exact in a uniform medium; constant past the last layer, so what reaches
//     the base below a slab is Beer-Lambert's exp(-sigma H / cos theta) to the march's precision.
//     The error elsewhere: a layer spacing of depth (range / (layers - 1)) of smearing of sharp steps.
#pragma once
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "meso/camera.h"

namespace meso {

enum class ShadowMode : uint8_t {
    Auto,           // transmittance for a semi-transparent texture, depth for an opaque one
    None,           // no shadows from this light
    Depth,          // the paper's: where the accumulated opacity first exceeds the threshold
    Transmittance,  // a graded shadow that follows Beer-Lambert through the medium
};
// "auto", "none", "depth" or "transmittance"; throws Error("shadows", ...) otherwise.
ShadowMode parse_shadow_mode(const std::string& text);
const char* to_string(ShadowMode mode);

struct ShadowSettings {
    ShadowMode mode = ShadowMode::Auto;  // a light's own mode (Light::shadows) overrides it
    int resolution = 0;      // texels per side of each view; 0: the frame's larger side up to 256, half of it
                             // beyond (at most 2048)
    float threshold = 0.5f;  // depth mode: the accumulated opacity that makes the depth
    // The bias that keeps a lit surface from shadowing itself (acne), in texels of the map at the point:
    // `bias` everywhere plus `slope_bias` times the tangent of the light's angle to a surface. (A
    // surface's filter taps also compare at the depth of its own plane there, so the slope term only
    // covers its curvature.) It moves only the test against opaque stops; the optical depth of a
    // medium is read where the point is.
    float bias = 1.0f, slope_bias = 0.5f;
    int layers = 16;  // transmittance mode: optical-depth layers per texel, in [2, 64]
    // A medium's samples (the CPU renderer's packets, directional lights) read the maps at knots at most
    // `medium_stride` samples apart along a tet's segment, and no more than a texel of the map apart
    // unless `medium_tolerance` allows more, the samples between taking the knots' visibility
    // linearly (docs/design-notes.md, "Shadow maps"); 1: every sample reads the maps. In [1, 64].
    int medium_stride = 8;
    // Knots more than a texel apart: a stretch of up to `medium_stride` samples between two knots is
    // kept where the visibility at its middle sample lies within `medium_tolerance` of the line
    // between them in every lane, weighed by what the lane's pixel still sees (1 - its opacity so
    // far), else halved (down to the texel rule above). 0: the texel rule alone. In [0, 0.1].
    float medium_tolerance = 0.004f;
};
// The side of a light's views for these settings and a frame whose larger side is frame_side.
int shadow_map_resolution(const ShadowSettings& settings, int frame_side);

// The opacity at which a depth-mode light pass (a depth map's, a frame's depth pass) may stop a ray
// whose frame stops at `termination`: the depth is where the opacity first reaches `threshold`, and
// 1 - (1 - threshold)^2, twice its optical depth, also covers a stretch the march composites twice
// where the map's nodes count it once (tets overlapping by rounding).
float depth_pass_termination(float threshold, float termination);

// Throws Error("shadows/...", ...) on a value out of its range.
void check_shadow_settings(const ShadowSettings& s);

// One view of a map: the light's camera and its texels (row by row from the top, as a Framebuffer).
struct ShadowTexel {
    float opaque = INFINITY;  // t of the first opaque stop, infinity where none
    // Transmittance mode: -1 where no medium absorbs along the texel's ray, else the offset into
    // `layer_data` of its `layers` optical depths, at start + l / inv_spacing (l = 0 .. layers - 1).
    int32_t record = -1;
    float start = 0.0f, inv_spacing = 0.0f;
};
struct ShadowView {
    Camera camera;
    std::vector<ShadowTexel> texels;
    std::vector<float> layer_data;
    int layers = 0;  // 0: depth mode

    // Texel (x, y)'s ray (clamped to the view): whether it is open at t_open (`open`, 0 or 1: no opaque
    // stop before it; the look-up's biased distance) and the medium's optical depth at t (the unbiased
    // one): the transmittance there is open x exp(-tau).
    void texel_depth(int x, int y, float t_open, float t, float& open, float& tau) const {
        x = x < 0 ? 0 : x >= camera.width ? camera.width - 1 : x;
        y = y < 0 ? 0 : y >= camera.height ? camera.height - 1 : y;
        texel_at(size_t(y) * size_t(camera.width) + size_t(x), t_open, t, open, tau);
    }
    // The same for texel index i (row by row), in the view.
    void texel_at(size_t i, float t_open, float t, float& open, float& tau) const {
        const ShadowTexel& k = texels[i];
        tau = 0.0f;
        open = t_open > k.opaque ? 0.0f : 1.0f;
        if (k.record < 0 || open == 0.0f) return;
        const float f = (t - k.start) * k.inv_spacing;
        if (!(f > 0.0f)) return;
        const float* layer = layer_data.data() + k.record;
        if (f >= float(layers - 1)) {
            tau = layer[layers - 1];
            return;
        }
        const int l = int(f);
        tau = layer[l] + (f - float(l)) * (layer[l + 1] - layer[l]);
    }
};

struct ShadowMap {
    int light = 0;                        // its light's index in RenderSettings::lights
    ShadowMode mode = ShadowMode::Depth;  // Depth or Transmittance
    bool point = false;
    glm::vec3 light_position{0.0f};  // point lights
    std::vector<ShadowView> views;   // one; six (a cube, +x -x +y -y +z -z) for a point light inside
    float bias = 1.0f, slope_bias = 0.5f;
    double ms = 0.0;            // rendering it
    double ms_first_use = 0.0;  // one-time work of the renderer in it, not counted in `ms`

    // The share of the light that reaches p (1 lit, 0 shadowed, between in a penumbra or behind a
    // medium). `normal`: the unit normal of a surface at p, for the slope-scaled bias (zero: a sample in a
    // medium; used only with `surface`); `to_light`: unit, from p towards the light. `surface`: a 3x3
    // percentage-closer filter (a quadratic B-spline's weights) for surfaces, a bilinear one for samples in a
    // medium. The filter weighs the texels whose rays are open at p (percentage-closer) and their optical
    // depths, then takes one exponential: open share x exp(-mean tau) (the mean of the exponentials where the
    // texels' media differ, within the filter's footprint, a smoothing of the same order).
    float visibility(glm::vec3 p, glm::vec3 normal, glm::vec3 to_light, bool surface) const;
};

}  // namespace meso
