// The OpenGL renderer's shader sources, embedded at build time from render/gl/shaders/ and
// meso/shading_math.h (cmake/embed_shaders.cmake).
#pragma once

namespace meso::gl {
extern const char* const kShadingMath;
extern const char* const kCommon;
extern const char* const kShellCommon;
extern const char* const kShadow;
extern const char* const kSurfaceVert;
extern const char* const kSurfaceFrag;
extern const char* const kShellVert;
extern const char* const kShellFrag;
extern const char* const kFullscreenVert;
extern const char* const kCompositeFrag;
extern const char* const kShadowNodes;
extern const char* const kExact;
}  // namespace meso::gl
