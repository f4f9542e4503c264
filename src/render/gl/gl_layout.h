// The C++ side of the blocks the OpenGL renderer's shaders read (render/gl/shaders/common.glsl,
// shell_common.glsl, shadow.glsl), laid out as std140 (the uniform blocks) and std430 (the storage
// buffers) lay them out: vec4s and 4-byte scalars only, so that the
// struct's offsets are the shader's without padding rules to remember. GlLayout tests compare every
// member's offset with the one GL reports for the linked program.
#pragma once
#include <glm/vec4.hpp>

#include <cstddef>
#include <cstdint>

#include "meso/shading_math.h"

namespace meso::gl {

constexpr int kMaxLevels = 32;

struct GlFrame {
    glm::vec4 eye_ortho;      // eye; w: orthographic image height (0: perspective)
    glm::vec4 f_aspect;       // forward; w: W / H
    glm::vec4 r_k;            // right; w: tan(fov / 2)
    glm::vec4 u_unit;         // up; w: L0
    glm::vec4 res_bias;       // level 0's size; w: lod bias
    glm::vec4 background;     // straight colour and alpha
    glm::vec4 base_term;      // base albedo; w: early termination
    glm::ivec4 size_samples;  // width, height, N, forced mip level
    glm::ivec4 flags;         // last level, glow, unused, tets drawn
    glm::vec4 lod;            // finer levels, min samples per voxel, depth scale, one level (1: no blend)
    glm::vec4 density;        // max samples per voxel (0: none); unused x 3
    float layer_length[kMaxLevels];  // the shader's vec4 layer_length[8]: four a vec4, as std140 packs them
};
static_assert(offsetof(GlFrame, layer_length) == 176 && sizeof(GlFrame) == 176 + 4 * kMaxLevels);

// Per tet, in four arrays (each under GL's smallest guaranteed block size for a million tets): the
// outward planes (n, d) x 4; the texture map's columns of A with b in w, then the columns of the
// barycentric matrix B (render/cpu/tiled.h TetSetup); the shell vertex indices of its corners.
struct GlTetMaps {
    glm::vec4 a[3];
    glm::vec4 b[3];
};
static_assert(sizeof(GlTetMaps) == 96);

// A light's shadow map, its views (render/gl/shaders/shadow.glsl).
struct GlShadowMap {
    glm::vec4 position_bias;  // a point light's position; w: bias in texels
    glm::vec4 params;         // slope bias, layers (0: depth mode)
    glm::ivec4 views;         // first view, count (0: none)
};
struct GlShadowView {
    glm::vec4 eye_ortho, f_aspect, r_k;
    glm::vec4 u_angle;  // up; w: a texel's angle (perspective)
    glm::ivec4 size;    // width, height, first texel, first layer value
};

// A member of a block as GL reports it, for the layout test: the name the shader uses and the offset
// the C++ struct has.
struct LayoutMember {
    const char* name;
    size_t offset;
};
constexpr LayoutMember kFrameMembers[] = {
    {"frame.eye_ortho", offsetof(GlFrame, eye_ortho)},
    {"frame.f_aspect", offsetof(GlFrame, f_aspect)},
    {"frame.r_k", offsetof(GlFrame, r_k)},
    {"frame.u_unit", offsetof(GlFrame, u_unit)},
    {"frame.res_bias", offsetof(GlFrame, res_bias)},
    {"frame.background", offsetof(GlFrame, background)},
    {"frame.base_term", offsetof(GlFrame, base_term)},
    {"frame.size_samples", offsetof(GlFrame, size_samples)},
    {"frame.flags", offsetof(GlFrame, flags)},
    {"frame.lod", offsetof(GlFrame, lod)},
    {"frame.density", offsetof(GlFrame, density)},
    {"frame.layer_length[0]", offsetof(GlFrame, layer_length)},
};
constexpr LayoutMember kShadowMembers[] = {
    {"shadow_maps[0].position_bias", offsetof(GlShadowMap, position_bias)},
    {"shadow_maps[0].params", offsetof(GlShadowMap, params)},
    {"shadow_maps[0].views", offsetof(GlShadowMap, views)},
    {"shadow_maps[1].position_bias", sizeof(GlShadowMap)},
    {"shadow_views[0].eye_ortho", offsetof(GlShadowView, eye_ortho)},
    {"shadow_views[0].u_angle", offsetof(GlShadowView, u_angle)},
    {"shadow_views[0].size", offsetof(GlShadowView, size)},
    {"shadow_texels[0].opaque", 0},
    {"shadow_texels[0].record", 4},
    {"shadow_texels[0].start", 8},
    {"shadow_texels[0].inv_spacing", 12},
};
constexpr LayoutMember kShadeMembers[] = {
    {"shade.ambient", offsetof(shading::ShadeParams, ambient)},
    {"shade.specular", offsetof(shading::ShadeParams, specular)},
    {"shade.shininess", offsetof(shading::ShadeParams, shininess)},
    {"shade.light_count", offsetof(shading::ShadeParams, light_count)},
    {"shade.unlit", offsetof(shading::ShadeParams, unlit)},
    {"shade.lights[0].vector",
     offsetof(shading::ShadeParams, lights) + offsetof(shading::ShadeLight, vector)},
    {"shade.lights[0].type", offsetof(shading::ShadeParams, lights) + offsetof(shading::ShadeLight, type)},
    {"shade.lights[0].colour",
     offsetof(shading::ShadeParams, lights) + offsetof(shading::ShadeLight, colour)},
    {"shade.lights[1].vector", offsetof(shading::ShadeParams, lights) + sizeof(shading::ShadeLight)},
};

}  // namespace meso::gl
