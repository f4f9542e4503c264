// The tets in visibility order, front to back (the order buffer read from its end), 12 vertices a tet:
// its 4 faces, face f opposite corner f. Only the faces a ray from the eye enters by are drawn (each
// pixel a tet covers then gets one fragment: its segment); where the eye is inside the tet, the faces
// it leaves by. The others collapse to a point.
flat out uint v_tet;
void main() {
    const uint vid = uint(gl_VertexID);
    const uint face = (vid % 12u) / 3u, c = vid % 3u;
    const uint tet = order[uint(frame.flags.w) - 1u - vid / 12u];
    v_tet = tet;
    const vec3 eye = frame.eye_ortho.xyz;
    bool drawn;
    const vec4 pl = planes[4u * tet + face];
    if (is_ortho()) {
        drawn = dot(pl.xyz, frame.f_aspect.xyz) < 0.0;
    } else {
        bool inside = true;
        for (uint g = 0u; g < 4u; ++g) {
            const vec4 q = planes[4u * tet + g];
            inside = inside && dot(q.xyz, eye) <= q.w;
        }
        drawn = inside || dot(pl.xyz, eye) > pl.w;
    }
    if (!drawn) {
        gl_Position = vec4(2.0, 2.0, 0.0, 1.0);  // the same for the face's 3 corners: no area
        return;
    }
    const uint corner = c + (c >= face ? 1u : 0u);
    gl_Position = clip_of(positions[corners[tet][corner]].xyz);
}
