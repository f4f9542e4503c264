// The final composite, as the CPU renderer's finish_tile: the shell's accumulated colour and opacity,
// then the opaque surface under it, then the background.
layout(location = 0) out vec4 o_colour;
layout(binding = 0) uniform sampler2D u_shell;
layout(binding = 1) uniform sampler2D u_surface;
void main() {
    const ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 acc = texelFetch(u_shell, p, 0);
    const vec4 s = texelFetch(u_surface, p, 0);
    if (s.a > 0.0) acc = composite(acc, s.rgb, 1.0);
    const vec4 bg = frame.background;
    o_colour = composite(acc, bg.rgb * bg.a, bg.a);
}
