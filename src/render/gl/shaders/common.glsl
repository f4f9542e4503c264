// What every stage of the OpenGL renderer reads (after meso/shading_math.h): the frame's parameters
// and the camera model of DESIGN section 9, the same arithmetic as meso::Camera. The C++ mirror of
// each block is in render/gl/gl_layout.h; GlLayout.* tests check the offsets GL reports against it.

struct GlFrame {
    vec4 eye_ortho;       // the eye; w: the orthographic image height (0: perspective)
    vec4 f_aspect;        // forward; w: W / H
    vec4 r_k;             // right; w: tan(fov / 2)
    vec4 u_unit;          // up; w: L0, the unit length of level-0 alpha
    vec4 res_bias;        // level 0's size in voxels; w: the level-of-detail bias
    vec4 background;      // straight colour and alpha
    vec4 base_term;       // the base's albedo; w: early termination's opacity
    ivec4 size_samples;   // width, height, N samples, forced mip level (-1: by footprint)
    ivec4 flags;          // last level, glow, unused, tets drawn
    vec4 lod;             // finer levels, min samples per voxel, depth scale, one level (1: no blend)
    vec4 density;         // max samples per voxel (0: none); unused x 3
    vec4 layer_length[8];  // L_k / L0 per level, four a vec4
};

// Uniform blocks (std140, which lays these out as std430 would: vec4s, and a light array of 32-byte
// structs): every lane reads the same, so llvmpipe and GPUs read them as constants; as storage buffers,
// the lighting's copies of `shade` cost llvmpipe 10x the frame.
layout(std140, binding = 0) uniform FrameBlock { GlFrame frame; };
layout(std140, binding = 1) uniform ShadeBlock { ShadeParams shade; };

float layer_length(int k) { return frame.layer_length[k >> 2][k & 3]; }

bool is_ortho() { return frame.eye_ortho.w > 0.0; }

// Pixel (i, j) of the image, j counted down from the top, from the window position (GL's y is up).
ivec2 pixel_of(vec4 frag_coord) {
    return ivec2(int(frag_coord.x), frame.size_samples.y - 1 - int(frag_coord.y));
}
vec3 ray_dir_of(ivec2 px) {
    if (is_ortho()) return frame.f_aspect.xyz;
    return perspective_ray_dir(frame.f_aspect.xyz, frame.r_k.xyz, frame.u_unit.xyz, frame.f_aspect.w,
                               frame.r_k.w, frame.size_samples.x, frame.size_samples.y, px.x, px.y);
}
vec3 ray_origin_of(ivec2 px) {
    if (!is_ortho()) return frame.eye_ortho.xyz;
    return orthographic_ray_origin(frame.eye_ortho.xyz, frame.r_k.xyz, frame.u_unit.xyz, frame.f_aspect.w,
                                   frame.eye_ortho.w, frame.size_samples.x, frame.size_samples.y, px.x, px.y);
}
// Clip coordinates of an object-space point: the camera's projection (meso::project) with the image's
// top row at the top of the window; z is left 0 (depth, where a pass needs it, is written per fragment
// from the ray's t), so only w > 0 clips: the eye's plane is the near plane.
vec4 clip_of(vec3 p) {
    const vec3 q = p - frame.eye_ortho.xyz;
    const float x = dot(q, frame.r_k.xyz), y = dot(q, frame.u_unit.xyz), z = dot(q, frame.f_aspect.xyz);
    if (is_ortho()) {
        const float h = 0.5 * frame.eye_ortho.w;
        return vec4(x / (frame.f_aspect.w * h), y / h, 0.0, 1.0);
    }
    return vec4(x / (frame.f_aspect.w * frame.r_k.w), y / frame.r_k.w, 0.0, z);
}
// Window depth of a ray parameter t >= 0: increasing, in [0, 1), fine near the scene's scale.
float depth_of_t(float t) {
    return t / (t + frame.lod.z);
}
