// A shadow map's texels from the light pass's records (shell.frag, MESO_CAPTURE), as the CPU renderer's
// render_shadow_view makes them (render/cpu/tiled.cpp; OpticalDepth::nodes in tiled.h): each texel's
// segments in depth order, their samples as a piecewise-linear optical depth tau(t) (a stretch already
// counted by an earlier segment is not counted twice), then depth mode's stop (where tau reaches the
// threshold's) or transmittance mode's layers (evenly from the first node to where tau comes within 0.01
// of its end). Records are walked one after another, sorted by their first sample: the CPU sorts the
// samples themselves, which differs only where two segments of one ray overlap (a ray along a face).
layout(local_size_x = 64) in;
layout(std430, binding = 12) readonly buffer CaptureHeads { uint capture_heads[]; };
layout(std430, binding = 13) readonly buffer CaptureRecords { uint capture_count; uint capture_words[]; };
layout(std430, binding = 14) writeonly buffer NodeTexels { vec4 node_texels[]; };  // stop, start, 1/spacing, layers?
layout(std430, binding = 15) writeonly buffer NodeLayers { float node_layers[]; };  // `u_layers` a texel
uniform int u_texels, u_layers, u_transmittance;
uniform float u_tau_threshold;

const int kMaxRecords = 128;  // segments a texel's ray may cross; more: the texel is flagged (w = -1)
const float kStop = 7.0;      // OpticalDepth::kStop
uint g_rec[kMaxRecords];
int g_count;

// The node stream: g_a, g_b the last two nodes (t, tau); next_node() makes the next, false at the end.
int g_r, g_s;  // record, sample within it
float g_tau, g_reach;
bool g_any, g_pending, g_done;
vec2 g_pending_node;
vec2 g_node;
void start_nodes() {
    g_r = 0, g_s = 0, g_tau = 0.0, g_reach = 0.0, g_any = false, g_pending = false, g_done = false;
}
bool next_node() {
    if (g_pending) {
        g_pending = false;
        g_node = g_pending_node;
        return true;
    }
    while (!g_done && g_r < g_count) {
        const uint rec = g_rec[g_r];
        const int n = int(capture_words[rec + 1u]);
        if (g_s >= n) {
            ++g_r, g_s = 0;
            continue;
        }
        const float start = uintBitsToFloat(capture_words[rec + 2u]), ds = uintBitsToFloat(capture_words[rec + 3u]);
        float d = uintBitsToFloat(capture_words[rec + 4u + uint(g_s)]);
        const float ts = start + (float(g_s) + 0.5) * ds;
        float t0 = ts - 0.5 * ds;
        const float t1 = ts + 0.5 * ds;
        ++g_s;
        if (!(d > 0.0) || !(t1 > t0)) continue;
        if (g_any) {
            if (t1 <= g_reach) continue;
            if (t0 < g_reach) d *= (t1 - g_reach) / (t1 - t0), t0 = g_reach;
        }
        const bool gap = !g_any || g_reach < t0;
        const vec2 start_node = vec2(t0, g_tau);
        g_tau = min(g_tau + d, kStop);
        g_reach = t1;
        g_any = true;
        if (g_tau >= kStop) g_done = true;
        if (gap) {
            g_node = start_node;
            g_pending = true, g_pending_node = vec2(t1, g_tau);
        } else {
            g_node = vec2(t1, g_tau);
        }
        return true;
    }
    return false;
}

void main() {
    const int texel = int(gl_GlobalInvocationID.x);
    if (texel >= u_texels) return;
    // The texel's records, sorted by where their first sample starts (insertion: a few a texel).
    g_count = 0;
    bool overflow = false;
    for (uint r = capture_heads[texel]; r != ~0u; r = capture_words[r]) {
        if (g_count == kMaxRecords) {
            overflow = true;
            break;
        }
        const float t = uintBitsToFloat(capture_words[r + 2u]);
        int k = g_count;
        g_count += 1;
        while (k > 0) {
            const uint before = g_rec[k - 1];
            if (!(uintBitsToFloat(capture_words[before + 2u]) > t)) break;
            g_rec[k] = before;
            k -= 1;
        }
        g_rec[k] = r;
    }
    const float kInfinity = uintBitsToFloat(0x7f800000u);
    vec4 result = vec4(kInfinity, 0.0, 0.0, 0.0);
    if (overflow) {
        node_texels[texel] = vec4(0.0, 0.0, 0.0, -1.0);
        return;
    }
    // First pass: the first node, the last tau, the node count; the depth mode's stop.
    start_nodes();
    float t_first = 0.0, tau_end = 0.0;
    int count = 0;
    vec2 prev = vec2(0.0);
    bool stopped = false;
    while (next_node()) {
        if (count == 0) t_first = g_node.x;
        if (u_transmittance == 0 && count > 0 && !stopped && g_node.y >= u_tau_threshold) {
            const float f = g_node.y > prev.y ? (u_tau_threshold - prev.y) / (g_node.y - prev.y) : 1.0;
            result.x = prev.x + f * (g_node.x - prev.x);
            stopped = true;
        }
        prev = g_node, tau_end = g_node.y, ++count;
    }
    if (count == 0 || u_transmittance == 0) {
        node_texels[texel] = result;
        return;
    }
    // Second: where tau first comes within 0.01 of its end.
    start_nodes();
    float t_last = t_first;
    while (next_node())
        if (g_node.y >= tau_end - 0.01) {
            t_last = g_node.x;
            break;
        }
    const float t0 = t_first, t1 = max(t_last, t0 * (1.0 + 1e-6) + 1e-12);
    const float spacing = (t1 - t0) / float(u_layers - 1);
    result = vec4(kInfinity, t0, 1.0 / spacing, 1.0);
    // Third: tau at each layer, linear between nodes.
    start_nodes();
    next_node();
    vec2 a = g_node;
    const bool more = next_node();
    vec2 b = more ? g_node : a;
    bool have_next = more && next_node();
    vec2 c = g_node;
    for (int l = 0; l < u_layers; ++l) {
        const float t = l == u_layers - 1 ? t1 : t0 + float(l) * spacing;
        while (have_next && b.x < t) {
            a = b, b = c;
            have_next = next_node();
            c = g_node;
        }
        const float f = b.x > a.x ? clamp((t - a.x) / (b.x - a.x), 0.0, 1.0) : 1.0;
        node_layers[texel * u_layers + l] = l == u_layers - 1 ? tau_end : a.y + f * (b.y - a.y);
    }
    node_texels[texel] = result;
}
