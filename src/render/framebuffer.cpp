#include <glm/geometric.hpp>

#include <cctype>
#include <cmath>

#include "meso/error.h"
#include "meso/params.h"
#include "meso/render.h"

namespace meso {

void check_frame_input(const FrameInput& in) {
    const RenderSettings& s = in.settings;
    if (in.volume.levels.empty()) throw Error("texture", "has no levels");
    if (!(s.unit_length > 0.0f) || !std::isfinite(s.unit_length))
        throw Error("unit_length", "must be positive");
    if (s.samples < 1 || s.samples > 4096) throw Error("samples", "must be in [1, 4096]");
    if (!(s.lod_bias >= -16.0f && s.lod_bias <= 16.0f))
        throw Error("lod_bias", "must be in [-16, 16] levels");
    for (const OpaqueObject& o : in.objects) {
        if (o.indices.size() % 3 != 0 || (!o.normals.empty() && o.normals.size() != o.positions.size()) ||
            (!o.uvs.empty() && o.uvs.size() != o.positions.size()))
            throw Error("objects", o.name + ": inconsistent arrays");
        for (uint32_t v : o.indices)
            if (v >= o.positions.size()) throw Error("objects", o.name + ": an index past the vertices");
    }
}

void Framebuffer::resize(int w, int h) {
    width = w, height = h;
    pixels.assign(size_t(w) * size_t(h), glm::vec4(0.0f));
    shell_layer.clear();
    opacity.clear();
}

Light make_light(Light::Type type, glm::vec3 vector, glm::vec3 colour) {
    Light l;
    l.type = type;
    l.vector = vector;
    for (float x : {vector.x, vector.y, vector.z})
        if (!std::isfinite(x)) throw Error("light", "position or direction must be finite");
    if (type == Light::Type::Directional) {
        float len = std::sqrt(glm::dot(l.vector, l.vector));
        if (!(len > 0.0f)) throw Error("light", "direction must not be zero");
        l.vector /= len;
    }
    for (float x : {colour.x, colour.y, colour.z})
        if (!(x >= 0.0f) || !std::isfinite(x)) throw Error("light", "colour must be finite and not negative");
    l.colour = colour;
    return l;
}

Light parse_light(const std::string& text) {
    auto colon = text.find(':');
    if (colon == std::string::npos)
        throw Error("light", "expected dir:X,Y,Z[:R,G,B][:SHADOWS] or point:X,Y,Z[:R,G,B][:SHADOWS], got '" +
                                 text + "'");
    std::string kind = text.substr(0, colon), rest = text.substr(colon + 1);
    Light::Type type;
    if (kind == "dir")
        type = Light::Type::Directional;
    else if (kind == "point")
        type = Light::Type::Point;
    else
        throw Error("light", "unknown light type '" + kind + "' in '" + text + "' (valid: dir, point)");
    std::string vec = rest, col;
    auto c2 = rest.find(':');
    if (c2 != std::string::npos) vec = rest.substr(0, c2), col = rest.substr(c2 + 1);
    // A last field that is a shadow mode: this light's own (dir:0,1,0:depth, dir:0,1,0:1,1,1:none).
    std::optional<ShadowMode> shadows;
    const size_t c3 = col.rfind(':');
    const std::string last = c3 == std::string::npos ? col : col.substr(c3 + 1);
    if (!last.empty() && std::isalpha((unsigned char)last[0])) {
        shadows = parse_shadow_mode(last);
        col = c3 == std::string::npos ? "" : col.substr(0, c3);
    }
    try {
        auto v = parse_numbers(vec, 3, "light");
        glm::vec3 colour(1.0f);
        if (!col.empty()) {
            auto c = parse_numbers(col, 3, "light");
            colour = glm::vec3(float(c[0]), float(c[1]), float(c[2]));
        }
        Light l = make_light(type, glm::vec3(float(v[0]), float(v[1]), float(v[2])), colour);
        l.shadows = shadows;
        return l;
    } catch (const Error& e) {
        throw Error("light", e.problem() + " in '" + text + "'");
    }
}

}  // namespace meso
