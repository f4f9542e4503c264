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

// The texture's level-0 texel coordinates at a point (SurfaceTexture::texel_coords), by direction from
// u_centre (mode 2) or by uv (mode 1).
vec2 texel_coords(vec3 pos, vec2 uv, vec2 size) {
    if (u_texture_mode == 2) {
        const vec3 q = pos - u_centre;
        const float l = length(q);
        const vec3 d = l > 0.0 ? q / l : vec3(0.0, 1.0, 0.0);
        const float u = atan(-d.z, d.x) * (0.5 / 3.14159265);
        return vec2((u - floor(u)) * size.x, acos(clamp(d.y, -1.0, 1.0)) / 3.14159265 * size.y);
    }
    const vec2 q = uv * u_uv_scale;
    return vec2((q.x - floor(q.x)) * size.x, (1.0 - (q.y - floor(q.y))) * size.y);  // v up, rows down
}

// SurfaceTexture::lookup at the pixel's footprint, its taps (TiledRenderer::surface_albedo): the texel
// coordinates' move to the neighbouring pixels, from the surface point's and uv's derivatives (dpx, dpy,
// duvx, duvy, taken before any fragment of the quad is discarded).
vec3 albedo_at(vec3 pos, vec3 dpx, vec3 dpy, vec2 duvx, vec2 duvy) {
    if (u_texture_mode == 0) return u_albedo;
    const vec2 size = vec2(textureSize(u_texture, 0));
    const vec2 c = texel_coords(pos, v_uv, size);
    vec2 dx, dy;
    if (u_texture_mode == 1) {
        dx = duvx * u_uv_scale * vec2(size.x, -size.y), dy = duvy * u_uv_scale * vec2(size.x, -size.y);
    } else {
        dx = spherical_texel_move(pos - u_centre, dpx, size.x, size.y);
        dy = spherical_texel_move(pos - u_centre, dpy, size.x, size.y);
    }
    const vec4 taps = surface_taps(dx, dy, frame.res_bias.w, frame.size_samples.w);
    const int n = int(taps.z);
    vec3 sum = vec3(0.0);
    for (int k = 0; k < n; ++k)
        sum += textureLod(u_texture, (c + ((float(k) + 0.5) / float(n) - 0.5) * taps.xy) / size, taps.w).rgb;
    return sum / float(n);
}

void main() {
    const vec3 dpx = dFdx(v_position), dpy = dFdy(v_position);
    const vec2 duvx = dFdx(v_uv), duvy = dFdy(v_uv);
    const ivec2 px = pixel_of(gl_FragCoord);
    const vec3 d = ray_dir_of(px), o = ray_origin_of(px);
    const float t = dot(v_position - o, d);
    if (!(t > 0.0)) discard;
    const vec3 pos = o + t * d;
    vec3 nb = v_normal;
    if (dot(nb, d) > 0.0) nb = -nb;  // two-sided
    const float l2 = dot(nb, nb);
    const vec3 n = l2 > 0.0 ? nb / sqrt(l2) : -d;
    const vec3 albedo = albedo_at(pos, dpx, dpy, duvx, duvy);
    o_colour = vec4(shade_lit(albedo, 1.0, n, pos, d, true), 1.0);
    o_limit = t;
    gl_FragDepth = depth_of_t(t);
}
