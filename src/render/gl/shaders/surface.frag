// An opaque surface's fragment, as the CPU renderer's base raster and surface_colour: the ray's t at
// the surface (the shell's segments stop there), the two-sided interpolated normal, Blinn-Phong.
in vec3 v_position;
in vec3 v_normal;
in vec2 v_uv;
layout(location = 0) out vec4 o_colour;  // lit colour; alpha 1: a surface is here
layout(location = 1) out float o_limit;  // t of the hit along the pixel's ray
uniform vec3 u_albedo;
uniform int u_texture_mode;  // 0: u_albedo; 1: u_texture by uv; 2: by direction from u_centre
uniform sampler2D u_texture;
uniform vec3 u_centre;
uniform vec2 u_uv_scale;

vec3 albedo_at(vec3 pos) {
    if (u_texture_mode == 1) {
        const vec2 q = v_uv * u_uv_scale;
        return textureLod(u_texture, vec2(q.x, 1.0 - q.y), 0.0).rgb;  // v up, rows down
    }
    if (u_texture_mode == 2) {
        const vec3 q = pos - u_centre;
        const float l = length(q);
        const vec3 d = l > 0.0 ? q / l : vec3(0.0, 1.0, 0.0);
        const float u = atan(-d.z, d.x) * (0.5 / 3.14159265);
        return textureLod(u_texture, vec2(u - floor(u), acos(clamp(d.y, -1.0, 1.0)) / 3.14159265), 0.0).rgb;
    }
    return u_albedo;
}

void main() {
    const ivec2 px = pixel_of(gl_FragCoord);
    const vec3 d = ray_dir_of(px), o = ray_origin_of(px);
    const float t = dot(v_position - o, d);
    if (!(t > 0.0)) discard;
    const vec3 pos = o + t * d;
    vec3 nb = v_normal;
    if (dot(nb, d) > 0.0) nb = -nb;  // two-sided
    const float l2 = dot(nb, nb);
    const vec3 n = l2 > 0.0 ? nb / sqrt(l2) : -d;
    const vec3 albedo = albedo_at(pos);
    o_colour = vec4(shade_lit(albedo, 1.0, n, pos, d, true), 1.0);
    o_limit = t;
    gl_FragDepth = depth_of_t(t);
}
