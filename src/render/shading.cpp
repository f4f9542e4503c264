#include "render/shading.h"

#include "meso/error.h"

#include <cstddef>

namespace meso::shading {

// The shaders read these structs with std430 layout (a vec3 and a float share 16 bytes): the C++
// layout must be the same, byte for byte (the GL renderer's test reads the offsets back from GL).
static_assert(sizeof(ShadeLight) == 32 && offsetof(ShadeLight, colour) == 16);
static_assert(offsetof(ShadeParams, specular) == 12 && offsetof(ShadeParams, shininess) == 16 &&
              offsetof(ShadeParams, light_count) == 20 && offsetof(ShadeParams, unlit) == 24 &&
              offsetof(ShadeParams, lights) == 32);

ShadeParams shade_params(const RenderSettings& s) {
    if (s.lights.size() > MESO_MAX_LIGHTS)
        throw Error("lights", std::to_string(s.lights.size()) + " lights (at most " +
                                  std::to_string(MESO_MAX_LIGHTS) + ")");
    ShadeParams p{};
    p.ambient = s.ambient;
    p.specular = s.specular;
    p.shininess = s.shininess;
    p.unlit = s.unlit ? 1 : 0;
    p.light_count = int(s.lights.size());
    for (size_t i = 0; i < s.lights.size(); ++i) {
        const Light& l = s.lights[i];
        p.lights[i] = {l.vector, l.type == Light::Type::Point ? 1.0f : 0.0f, l.colour, 0.0f};
    }
    return p;
}

LightShadows light_shadows(std::span<const ShadowMap> maps, size_t light_count) {
    LightShadows r;
    for (const ShadowMap& m : maps)
        if (m.light >= 0 && size_t(m.light) < light_count && m.light < MESO_MAX_LIGHTS) {
            r.map[m.light] = &m;
            r.any = true;
        }
    return r;
}

}  // namespace meso::shading
