// One pixel's segment through one tet, as the CPU renderer's march (render/cpu/march_segment.cpp):
// the segment from the tet's planes clipped at the opaque surfaces, its level of detail and two-level
// blend, N samples (or more: the density floor; fewer: its ceiling) with opacity correction, the
// segment's smooth shading frame, Blinn-Phong, front-to-back compositing (the framebuffer's blend composites the segments), glow;
// in opaque mode the first alpha of 1/2, bisected, shaded, its depth written. Compiled for each mode
// (MESO_OPAQUE, MESO_GLOW, MESO_LIT, MESO_SHADOWS: render/gl/gl_renderer.cpp).
flat in uint v_tet;
layout(location = 0) out vec4 o_colour;
#if MESO_OPAQUE
layout(location = 1) out float o_t;  // the hit's t (a shadow map's opaque stop)
#endif
#if MESO_CAPTURE
// A shadow map's light pass (render/gl/shaders/shadow_nodes.comp reads it): each segment's samples'
// optical depths, from its first absorbing sample, as a record of a list per pixel: next record, sample
// count, t where the first sample's interval starts, the step, then one optical depth a sample.
layout(std430, binding = 12) buffer CaptureHeads { uint capture_heads[]; };  // ~0u: none
layout(std430, binding = 13) buffer CaptureRecords { uint capture_count; uint capture_words[]; };
uniform uint u_capture_capacity;  // words of capture_words
#endif
#if MESO_EXACT
// Visibility cycles (FrameInput::exact_tets): at the pixels the cycle's tets cover (u_exact_mask), each
// segment's colour and opacity go to a list per pixel instead of the blend, and exact.comp composites
// them in exact depth order. Record: next, t_in, tet, premultiplied colour, opacity.
layout(binding = 4) uniform sampler2D u_exact_mask;
layout(std430, binding = 12) buffer ExactHeads { uint exact_heads[]; };
layout(std430, binding = 13) buffer ExactRecords { uint exact_count; uint exact_words[]; };
uniform uint u_exact_capacity;
#endif

layout(binding = 0) uniform sampler3D u_rgba;      // straight colour, alpha; the mip pyramid
layout(binding = 1) uniform sampler3D u_normals;   // texture-space normals (length: coherence)
layout(binding = 2) uniform sampler3D u_emission;  // glow, where the texture has it
layout(binding = 3) uniform sampler2D u_limit;     // t of the opaque surface at each pixel

float g_frac;
int g_k0, g_k1;
bool g_blend;

vec4 level_rgba(int k, vec3 p) { return textureLod(u_rgba, p, float(k)); }
vec3 level_normal(int k, vec3 p) { return textureLod(u_normals, p, float(k)).xyz; }
float alpha_at(vec3 p) {
    const float a = level_rgba(g_k0, p).a;
    return g_blend ? mix(a, level_rgba(g_k1, p).a, g_frac) : a;
}

void main() {
    const ivec2 px = pixel_of(gl_FragCoord);
    const vec3 d = ray_dir_of(px), o = ray_origin_of(px);
    const uint tet = v_tet;
    vec3 n[4];
    float num[4];
    for (int f = 0; f < 4; ++f) {
        const vec4 pl = planes[4u * tet + uint(f)];
        n[f] = pl.xyz;
        num[f] = pl.w - dot(pl.xyz, o);
    }
    const float t_limit = texelFetch(u_limit, ivec2(gl_FragCoord.xy), 0).r;
    const vec2 seg = tet_segment(n, num, d, t_limit);
    const float t_in = seg.x, t_out = seg.y;
    if (!(t_in < t_out)) discard;
#if MESO_MASK
    o_colour = vec4(1.0);  // (the mask of the cycle's pixels: coverage only)
    return;
#endif
#if MESO_OPAQUE
    if (t_out - t_in <= 1e-5 * t_out) discard;  // vanishing (render/cpu/march.h)
#endif

    const vec4 m0 = maps[6u * tet], m1 = maps[6u * tet + 1u], m2 = maps[6u * tet + 2u];
    const mat3 A = mat3(m0.xyz, m1.xyz, m2.xyz);
    const vec3 b = vec3(m0.w, m1.w, m2.w);
    const vec3 gu = vec3(A[0].x, A[1].x, A[2].x), gv = vec3(A[0].y, A[1].y, A[2].y),
               gw_tet = vec3(A[0].z, A[1].z, A[2].z);
    // Level of detail (render/cpu/tiled.cpp tet_setup, march.h segment_lod).
    const vec3 res = frame.res_bias.xyz;
    const vec3 fr = res * (A * frame.r_k.xyz), fu = res * (A * frame.u_unit.xyz);
    const float lod_scale = voxel_footprint_scale(fr.xy, fu.xy);
    const float t_mid = 0.5 * (t_in + t_out);
    const float pixel_size = is_ortho() ? frame.eye_ortho.w / float(frame.size_samples.y)
                                        : t_mid * (2.0 * frame.r_k.w / float(frame.size_samples.y));
    const int last = frame.flags.x;
    const float lod = segment_lod(pixel_size, lod_scale, frame.res_bias.w, frame.lod.x, frame.size_samples.w,
                                  last, frame.lod.w > 0.0);
    g_k0 = int(lod);
    g_frac = level_weight(lod - float(g_k0));
    g_blend = g_frac > 0.0 && g_k0 < last;
    g_k1 = g_blend ? g_k0 + 1 : g_k0;
    const vec3 ad = A * d, origin_tex = A * o + b;
    int N = frame.size_samples.z;
    if (frame.lod.y > 0.0 || frame.density.x > 0.0) {  // the density's floor and ceiling: voxels crossed
        const vec3 dims = vec3(textureSize(u_rgba, g_k0));
        const float voxels = (t_out - t_in) * length(dims * ad);
        if (frame.lod.y > 0.0) N = max(N, int(min(ceil(frame.lod.y * voxels), 4096.0)));
        if (frame.density.x > 0.0) N = min(N, max(int(ceil(frame.density.x * voxels)), 1));
    }
    const float ds = (t_out - t_in) / float(N);
    const vec3 step = ds * ad;
    const float L0 = frame.u_unit.w;
    const float e0 = ds / (L0 * layer_length(g_k0)), e1 = ds / (L0 * layer_length(g_k1));
    const bool lit = MESO_LIT != 0;
    // The segment's shading frame, at its middle (render/cpu/march.h shading_frame).
    const uvec4 cs = corners[tet];
    const vec3 x0 = positions[cs.x].xyz;
    const vec4 b0 = maps[6u * tet + 3u], b1 = maps[6u * tet + 4u], b2 = maps[6u * tet + 5u];
#if MESO_LIT
    const vec3 gw = smooth_grad_w(mat3(b0.xyz, b1.xyz, b2.xyz), x0, vertex_normals[cs.x].xyz,
                                  vertex_normals[cs.y].xyz, vertex_normals[cs.z].xyz, vertex_normals[cs.w].xyz,
                                  length(gw_tet), gw_tet, o + t_mid * d);
#else
    const vec3 gw = gw_tet;
#endif

#if MESO_OPAQUE
    {
        // The first sample at or above 1/2 (the previous one below it, or the entry), bisected 4 times,
        // then interpolated (march_segment.cpp find_surface, surface_hit).
        float prev = -1.0, t0 = 0.0, a0 = 0.0, t1 = 0.0, a1 = 0.0;
        bool hit = false;
        float ts = t_in + 0.5 * ds;
        for (int i = 0; i < N; ++i, ts += ds) {
            const float a = alpha_at(origin_tex + ts * ad);
            if (a >= 0.5) {
                t0 = prev >= 0.0 ? ts - ds : t_in;
                a0 = prev >= 0.0 ? prev : alpha_at(origin_tex + t0 * ad);
                t1 = ts, a1 = a, hit = true;
                break;
            }
            prev = a;
        }
        if (!hit) {
            const float a_exit = alpha_at(origin_tex + t_out * ad);
            if (!(a_exit >= 0.5)) discard;
            t0 = t_in + (float(N) - 0.5) * ds, a0 = max(prev, 0.0), t1 = t_out, a1 = a_exit, hit = true;
        }
        float t_hit = t0;
        if (a0 < 0.5) {
            for (int k = 0; k < 4; ++k) {
                const float tm = 0.5 * (t0 + t1), am = alpha_at(origin_tex + tm * ad);
                if (am >= 0.5)
                    t1 = tm, a1 = am;
                else
                    t0 = tm, a0 = am;
            }
            t_hit = t0 + (t1 - t0) * (0.5 - a0) / max(a1 - a0, 1e-12);
        }
        const vec3 q = origin_tex + t_hit * ad;
        vec3 c = level_rgba(g_k0, q).rgb, nt = vec3(0.0);
        if (lit) nt = level_normal(g_k0, q);
        if (g_blend) {
            c = mix(c, level_rgba(g_k1, q).rgb, g_frac);
            if (lit) nt = mix(nt, level_normal(g_k1, q), g_frac);
        }
        const vec3 pos = o + t_hit * d;
        o_colour = vec4(shade_lit(c, 1.0, object_normal(gu, gv, gw, nt), pos, d, true), 1.0);
        o_t = t_hit;
        gl_FragDepth = depth_of_t(t_hit);
    }
#else
    const float frac = g_blend ? g_frac : 0.0;
    vec4 acc = vec4(0.0);
    vec3 p = origin_tex + (t_in + 0.5 * ds) * ad;
    float ts = t_in + 0.5 * ds;
#if MESO_CAPTURE
    uint record = ~0u;  // made at the first absorbing sample, with room for the rest
    int first = 0, written = 0;
#endif
    for (int i = 0; i < N; ++i, p += step, ts += ds) {
        const vec4 c0 = level_rgba(g_k0, p);
        const vec4 c1 = g_blend ? level_rgba(g_k1, p) : vec4(0.0);
#if MESO_GLOW
        {
            const vec3 em0 = textureLod(u_emission, p, float(g_k0)).rgb;
            const vec3 em1 = g_blend ? textureLod(u_emission, p, float(g_k1)).rgb : vec3(0.0);
            acc = add_emission(acc, blend_emission(em0, e0, em1, e1, frac));
        }
#endif
        if (c0.a <= 0.0 && c1.a <= 0.0) continue;
        const vec4 pa = blend_levels(c0, e0, c1, e1, frac);  // the two-level mip rule
        if (pa.w <= 0.0) continue;
        vec3 colour = pa.xyz;
#if MESO_LIT
        vec3 nt = level_normal(g_k0, p);
        if (g_blend) nt = mix(nt, level_normal(g_k1, p), g_frac);
        colour = shade_lit(pa.xyz, pa.w, object_normal(gu, gv, gw, nt), o + ts * d, d, false);
#endif
        acc = composite(acc, colour, pa.w);
#if MESO_CAPTURE
        if (record == ~0u) {
            const uint words = 4u + uint(N - i);
            record = atomicAdd(capture_count, words);
            if (record + words > u_capture_capacity) record = ~1u;  // (counted: the caller grows the buffer)
            first = i;
            if (record != ~1u)
                for (int k = 0; k < N - i; ++k) capture_words[record + 4u + uint(k)] = 0u;
        }
        if (record != ~1u) {
            // OpticalDepth::depth_of: -ln(1 - a), 7 where a sample is opaque.
            capture_words[record + 4u + uint(i - first)] = floatBitsToUint(pa.w >= 1.0 ? 7.0 : -log(1.0 - pa.w));
            written = i - first + 1;
        }
#endif
        if (acc.w > frame.base_term.w) break;
    }
#if MESO_EXACT
    if (texelFetch(u_exact_mask, ivec2(gl_FragCoord.xy), 0).r > 0.0) {
        const uint at = atomicAdd(exact_count, 7u);
        if (at + 7u <= u_exact_capacity) {
            exact_words[at + 1u] = floatBitsToUint(t_in);
            exact_words[at + 2u] = tet;
            for (int c = 0; c < 4; ++c) exact_words[at + 3u + uint(c)] = floatBitsToUint(acc[c]);
            exact_words[at] = atomicExchange(exact_heads[px.y * frame.size_samples.x + px.x], at);
        }
        acc = vec4(0.0);  // (what the blend adds here: the pixel is composited by exact.comp)
    }
#endif
#if MESO_CAPTURE
    if (record != ~0u && record != ~1u) {
        capture_words[record + 1u] = uint(written);
        capture_words[record + 2u] = floatBitsToUint(t_in + float(first) * ds);
        capture_words[record + 3u] = floatBitsToUint(ds);
        capture_words[record] = atomicExchange(capture_heads[px.y * frame.size_samples.x + px.x], record);
    }
#endif
    o_colour = acc;
#endif
}
