// The shell's per-tet data (render/gl/gl_layout.h has the C++ side), read by both shell stages.
layout(std430, binding = 1) readonly buffer PlaneBlock { vec4 planes[]; };     // 4 a tet: n, d (outward)
layout(std430, binding = 2) readonly buffer MapBlock { vec4 maps[]; };         // 6 a tet: A | b, then B
layout(std430, binding = 3) readonly buffer CornerBlock { uvec4 corners[]; };  // shell vertex indices
layout(std430, binding = 4) readonly buffer PositionBlock { vec4 positions[]; };
layout(std430, binding = 5) readonly buffer NormalBlock { vec4 vertex_normals[]; };
layout(std430, binding = 6) readonly buffer OrderBlock { uint order[]; };  // back to front
