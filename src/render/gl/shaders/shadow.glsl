// (Each program is compiled for the features a frame uses, MESO_SHADOWS among them: llvmpipe runs both
// sides of every branch under a lane mask, so code a frame does not need costs it all the same.)
#if MESO_SHADOWS
// Shadow maps as the shading reads them (ShadowMap::visibility in render/shadow.cpp, line for line):
// each light's map (none: its views' count is 0), its views (one, or a cube of six), their texels and
// optical-depth layers. The maps themselves come from the caller (render_shadow_maps).
struct GlShadowMap {
    vec4 position_bias;  // a point light's position; w: bias in texels
    vec4 params;         // slope bias, layers per texel (0: depth mode), unused, unused
    ivec4 views;         // first view, view count (0: no map), unused, unused
};
struct GlShadowView {
    vec4 eye_ortho;  // the light's eye; w: orthographic height (0: perspective)
    vec4 f_aspect;
    vec4 r_k;
    vec4 u_angle;    // up; w: the angle a texel subtends (perspective)
    ivec4 size;      // width, height, first texel, first layer value
};
struct GlShadowTexel {
    float opaque;  // t of the first opaque stop (infinity: none)
    int record;    // offset of its layers after the view's first, -1: no medium
    float start, inv_spacing;
};
layout(std140, binding = 2) uniform ShadowMapBlock { GlShadowMap shadow_maps[MESO_MAX_LIGHTS]; };
layout(std430, binding = 9) readonly buffer ShadowViewBlock { GlShadowView shadow_views[]; };
layout(std430, binding = 10) readonly buffer ShadowTexelBlock { GlShadowTexel shadow_texels[]; };
layout(std430, binding = 11) readonly buffer ShadowLayerBlock { float shadow_layers[]; };

float g_open, g_tau;
void shadow_tap(GlShadowView v, int layers, int x, int y, float t_open, float t, float w) {
    x = clamp(x, 0, v.size.x - 1);
    y = clamp(y, 0, v.size.y - 1);
    const GlShadowTexel k = shadow_texels[v.size.z + y * v.size.x + x];
    const float open = t_open > k.opaque ? 0.0 : 1.0;
    float tau = 0.0;
    if (k.record >= 0 && open != 0.0) {
        const float f = (t - k.start) * k.inv_spacing;
        if (f > 0.0) {
            const int base = v.size.w + k.record;
            if (f >= float(layers - 1)) {
                tau = shadow_layers[base + layers - 1];
            } else {
                const int l = int(f);
                tau = shadow_layers[base + l] + (f - float(l)) * (shadow_layers[base + l + 1] - shadow_layers[base + l]);
            }
        }
    }
    g_open += w * open;
    g_tau += w * open * tau;
}

float map_visibility(int li, vec3 p, vec3 normal, vec3 to_light, bool surface) {
    const GlShadowMap m = shadow_maps[li];
    if (m.views.y == 0) return 1.0;
    int face = 0;
    if (m.views.y == 6) {
        const vec3 q = p - m.position_bias.xyz, a = abs(q);
        face = a.x >= a.y && a.x >= a.z ? (q.x >= 0.0 ? 0 : 1) : a.y >= a.z ? (q.y >= 0.0 ? 2 : 3) : (q.z >= 0.0 ? 4 : 5);
    }
    const GlShadowView v = shadow_views[m.views.x + face];
    const bool ortho = v.eye_ortho.w > 0.0;
    const vec3 q = p - v.eye_ortho.xyz;
    const float z = dot(q, v.f_aspect.xyz);
    const float sxs = ortho ? v.f_aspect.w * (0.5 * v.eye_ortho.w) : z * v.f_aspect.w * v.r_k.w,
                sys = ortho ? 0.5 * v.eye_ortho.w : z * v.r_k.w;
    const float sx = (dot(q, v.r_k.xyz) / sxs + 1.0) * 0.5 * float(v.size.x) - 0.5,
                sy = (1.0 - dot(q, v.u_angle.xyz) / sys) * 0.5 * float(v.size.y) - 0.5;
    if (!ortho && !(z > 0.0)) return 1.0;
    if (!(abs(sx) <= 1e6) || !(abs(sy) <= 1e6)) return 1.0;
    const float t = ortho ? z : length(p - v.eye_ortho.xyz);
    const float texel = ortho ? v.eye_ortho.w / float(v.size.y) : t * v.u_angle.w;
    float b = m.position_bias.w;
    float gx = 0.0, gy = 0.0;
    if (surface && dot(normal, normal) > 0.0) {
        normal = normalize(normal);
        const float cs = clamp(abs(dot(normal, to_light)), 0.1, 1.0);
        b += m.params.x * sqrt(1.0 - cs * cs) / cs;
        const vec3 rd = ortho ? v.f_aspect.xyz : normalize(p - v.eye_ortho.xyz);
        float nf = dot(normal, rd);
        nf = nf >= 0.0 ? max(nf, 0.1) : min(nf, -0.1);
        gx = -texel * dot(normal, v.r_k.xyz) / nf, gy = texel * dot(normal, v.u_angle.xyz) / nf;
    }
    const float t_open = t - texel * b;
    const int layers = int(m.params.y);
    g_open = 0.0, g_tau = 0.0;
    if (!surface) {  // bilinear
        const int x0 = int(floor(sx)), y0 = int(floor(sy));
        const float fx = sx - float(x0), fy = sy - float(y0);
        for (int j = 0; j < 2; ++j)
            for (int i = 0; i < 2; ++i) {
                const float dt = (float(x0 + i) - sx) * gx + (float(y0 + j) - sy) * gy;
                shadow_tap(v, layers, x0 + i, y0 + j, t_open + dt, t + dt,
                           (i == 0 ? 1.0 - fx : fx) * (j == 0 ? 1.0 - fy : fy));
            }
    } else {  // 3 x 3 texels weighted by a quadratic B-spline
        const int xc = int(round(sx)), yc = int(round(sy));
        const float dx = sx - float(xc), dy = sy - float(yc);
        const float wx[3] = float[3](0.5 * (0.5 - dx) * (0.5 - dx), 0.75 - dx * dx, 0.5 * (0.5 + dx) * (0.5 + dx));
        const float wy[3] = float[3](0.5 * (0.5 - dy) * (0.5 - dy), 0.75 - dy * dy, 0.5 * (0.5 + dy) * (0.5 + dy));
        for (int j = 0; j < 3; ++j)
            for (int i = 0; i < 3; ++i) {
                const int x = xc - 1 + i, y = yc - 1 + j;
                const float dt = (float(x) - sx) * gx + (float(y) - sy) * gy;
                shadow_tap(v, layers, x, y, t_open + dt, t + dt, wx[i] * wy[j]);
            }
    }
    if (!(g_open > 0.0)) return 0.0;
    return g_tau > 0.0 ? g_open * exp2(-1.44269504 * g_tau / g_open) : g_open;
}

#endif

// The lit premultiplied colour of a sample or surface, each light's share from its map (`surface`: an
// opaque hit, filtered and biased as a surface; else a sample in a medium).
vec3 shade_lit(vec3 premul, float a, vec3 n, vec3 pos, vec3 dir, bool surface) {
#if !MESO_LIT
    return premul;
#elif !MESO_SHADOWS
    return shade_sample(shade, premul, a, n, pos, dir);
#else
    float vis[MESO_MAX_LIGHTS];
    for (int li = 0; li < MESO_MAX_LIGHTS; ++li) vis[li] = 1.0;
    for (int li = 0; li < shade.light_count; ++li) {  // (a uniform bound: the loop stops there)
        const vec4 ld = light_direction(shade.lights[li], pos);
        if (ld.w > 0.0) vis[li] = map_visibility(li, pos, n, ld.xyz, surface);
    }
    return shade_sample_shadowed(shade, premul, a, n, pos, dir, vis);
#endif
}
