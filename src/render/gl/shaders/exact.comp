// Visibility cycles drawn right (DESIGN section 4, beyond the paper; the CPU renderer's march_exact):
// at each pixel a cycle's tets cover, the segments shell.frag listed (MESO_EXACT) are sorted by their
// entry t, ties by tet, as the CPU renderer sorts its hits, and composited front to back into the
// shell's target, where the blend added nothing at these pixels.
layout(local_size_x = 64) in;
layout(std430, binding = 12) readonly buffer ExactHeads { uint exact_heads[]; };
layout(std430, binding = 13) readonly buffer ExactRecords { uint exact_count; uint exact_words[]; };
layout(rgba32f, binding = 0) uniform writeonly image2D u_shell;
uniform int u_width, u_height;
uniform float u_termination;

const int kMaxSegments = 256;  // a pixel's segments kept (more: the nearest first of those listed)
uint g_seg[kMaxSegments];

bool before(uint a, uint b) {
    const float ta = uintBitsToFloat(exact_words[a + 1u]), tb = uintBitsToFloat(exact_words[b + 1u]);
    return ta != tb ? ta < tb : exact_words[a + 2u] < exact_words[b + 2u];
}

void main() {
    const int pixel = int(gl_GlobalInvocationID.x);
    if (pixel >= u_width * u_height) return;
    uint r = exact_heads[pixel];
    if (r == ~0u) return;
    int n = 0;
    for (; r != ~0u && n < kMaxSegments; r = exact_words[r]) {
        int k = n;
        n += 1;
        while (k > 0) {
            const uint prev = g_seg[k - 1];
            if (!before(r, prev)) break;
            g_seg[k] = prev;
            k -= 1;
        }
        g_seg[k] = r;
    }
    vec4 acc = vec4(0.0);
    for (int k = 0; k < n && acc.w <= u_termination; ++k) {
        const uint s = g_seg[k];
        const vec4 c = vec4(uintBitsToFloat(exact_words[s + 3u]), uintBitsToFloat(exact_words[s + 4u]),
                            uintBitsToFloat(exact_words[s + 5u]), uintBitsToFloat(exact_words[s + 6u]));
        acc += (1.0 - acc.w) * c;
    }
    const int x = pixel % u_width, y = pixel / u_width;
    imageStore(u_shell, ivec2(x, u_height - 1 - y), acc);
}
