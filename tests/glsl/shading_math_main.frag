// The body of the fragment shader that tests/glsl/compile.cmake appends to meso/shading_math.h: it
// calls every shared function, so that the GLSL compiler checks each one as it is used.
layout(location = 0) out vec4 colour;
void main() {
    vec3 n[4] = vec3[4](vec3(1, 0, 0), vec3(0, 1, 0), vec3(0, 0, 1), vec3(-1, -1, -1));
    float num[4] = float[4](1.0, 1.0, 1.0, 1.0);
    vec3 d = perspective_ray_dir(vec3(0, 0, -1), vec3(1, 0, 0), vec3(0, 1, 0), 1.0, 0.4, 64, 64, int(gl_FragCoord.x), int(gl_FragCoord.y));
    vec2 seg = tet_segment(n, num, d, 1e30);
    float lod = segment_lod(seg.x * 0.01, 3.0, 0.0, 1.0, -1, 5, seg.y > 1.0);
    vec4 s = blend_levels(vec4(1.0, 0.5, 0.2, 0.3), 0.5, vec4(0.2, 0.2, 0.2, 0.6), 0.25, fract(lod));
    vec3 e = blend_emission(vec3(1.0), 0.5, vec3(0.5), 0.25, fract(lod));
    ShadeParams p;
    p.ambient = vec3(0.2); p.specular = 0.2; p.shininess = 32.0; p.light_count = 1; p.unlit = 0; p.pad = 0;
    p.lights[0].vector = vec3(0, 1, 0); p.lights[0].type = 0.0; p.lights[0].colour = vec3(1.0); p.lights[0].pad = 0.0;
    vec3 gw = smooth_grad_w(mat3(1.0), vec3(0.0), vec3(0, 0, 1), vec3(0, 0, 1), vec3(0, 0, 1), vec3(0, 0, 1), 1.0, vec3(0, 0, 1), d);
    vec3 nrm = object_normal(vec3(1, 0, 0), vec3(0, 1, 0), gw, vec3(0, 0, 1));
    vec3 c = shade_sample(p, s.xyz, s.w, nrm, d * seg.x, d);
    colour = add_emission(composite(vec4(0.0), c, s.w), e);
}
