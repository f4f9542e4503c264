// The tets in visibility order, front to back (the order buffer read from its end), 12 vertices a tet:
// its 4 faces, face f opposite corner f. Only the faces a ray from the eye leaves by are drawn (the
// eye inside their planes): a ray leaves a convex tet by one face, so each pixel a tet covers gets one
// fragment, its segment, whether the eye is outside the tet, inside it, or on one of its faces' planes
// (drawing the faces rays enter by, as the paper does, loses the tets whose entry face passes through
// the eye: seen edge-on, it covers no pixel). The others collapse to a point.
flat out uint v_tet;
uniform uint u_tets;  // in the order buffer
void main() {
    const uint vid = uint(gl_VertexID);
    const uint face = (vid % 12u) / 3u, c = vid % 3u;
    const uint tet = order[u_tets - 1u - vid / 12u];
    v_tet = tet;
    const vec4 pl = planes[4u * tet + face];
    const bool drawn = is_ortho() ? dot(pl.xyz, frame.f_aspect.xyz) > 0.0 : dot(pl.xyz, frame.eye_ortho.xyz) < pl.w;
    if (!drawn) {
        gl_Position = vec4(2.0, 2.0, 0.0, 1.0);  // the same for the face's 3 corners: no area
        return;
    }
    const uint corner = c + (c >= face ? 1u : 0u);
    gl_Position = clip_of(positions[corners[tet][corner]].xyz);
}
