#include <glm/geometric.hpp>

#include <cmath>

#include "meso/error.h"
#include "meso/params.h"
#include "meso/render.h"

namespace meso {

void Framebuffer::resize(int w, int h) {
    width = w, height = h;
    pixels.assign(size_t(w) * size_t(h), glm::vec4(0.0f));
}

Light parse_light(const std::string& text) {
    Light l;
    auto colon = text.find(':');
    if (colon == std::string::npos)
        throw Error("--light", "expected dir:X,Y,Z[:R,G,B] or point:X,Y,Z[:R,G,B], got '" + text + "'");
    std::string kind = text.substr(0, colon), rest = text.substr(colon + 1);
    if (kind == "dir")
        l.type = Light::Type::Directional;
    else if (kind == "point")
        l.type = Light::Type::Point;
    else
        throw Error("--light", "unknown light type '" + kind + "' (valid: dir, point)");
    std::string vec = rest, col;
    auto c2 = rest.find(':');
    if (c2 != std::string::npos) vec = rest.substr(0, c2), col = rest.substr(c2 + 1);
    auto v = parse_numbers(vec, 3, "--light " + text);
    l.vector = glm::vec3(float(v[0]), float(v[1]), float(v[2]));
    if (l.type == Light::Type::Directional) {
        float len = std::sqrt(glm::dot(l.vector, l.vector));
        if (!(len > 0.0f)) throw Error("--light " + text, "direction must not be zero");
        l.vector /= len;
    }
    if (!col.empty()) {
        auto c = parse_numbers(col, 3, "--light " + text);
        for (double x : c)
            if (x < 0) throw Error("--light " + text, "colour must not be negative");
        l.colour = glm::vec3(float(c[0]), float(c[1]), float(c[2]));
    }
    return l;
}

}  // namespace meso
