// Shading maths of DESIGN sections 6 and 8, the one copy both renderers follow (the GLSL mirrors it).
#pragma once
#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

#include "meso/render.h"

namespace meso::shading {

// log2 and exp2 without libm calls (they were a quarter of the frame): log2 through atanh's series on a
// mantissa in [sqrt(1/2), sqrt(2)), relative error below 1e-7; exp2 by a degree-6 polynomial on the
// fraction, relative error below 2e-7.
inline float fast_log2(float x) {  // x > 0, finite
    uint32_t bits;
    std::memcpy(&bits, &x, 4);
    int e = int((bits >> 23) & 0xff) - 127;
    bits = (bits & 0x007fffffu) | 0x3f800000u;  // mantissa in [1, 2)
    float m;
    std::memcpy(&m, &bits, 4);
    if (m > 1.41421356f) m *= 0.5f, ++e;
    const float s = (m - 1.0f) / (m + 1.0f), s2 = s * s;
    const float ln =
        2.0f * s * (1.0f + s2 * (1.0f / 3.0f + s2 * (1.0f / 5.0f + s2 * (1.0f / 7.0f + s2 * (1.0f / 9.0f)))));
    return float(e) + ln * 1.44269504f;
}
inline float fast_exp2(float y) {  // y <= 0
    if (y < -126.0f) return 0.0f;
    const float n = std::floor(y), f = y - n;  // f in [0, 1)
    const float p =
        1.0f +
        f * (0.69314718f +
             f * (0.24022651f + f * (0.05550411f + f * (0.00961813f + f * (0.00133336f + f * 0.00015469f)))));
    uint32_t bits;
    std::memcpy(&bits, &p, 4);
    bits += uint32_t(int32_t(n)) << 23;
    float r;
    std::memcpy(&r, &bits, 4);
    return r;
}

// Opacity of a sample of length ds from a texel alpha a_t that holds for a path of length L:
// a = 1 - (1 - a_t)^(ds / L), `exponent` = ds / L (DESIGN section 6).
inline float corrected_opacity(float a_t, float exponent) {
    if (a_t <= 0.0f) return 0.0f;
    if (a_t >= 1.0f) return 1.0f;
    return 1.0f - fast_exp2(exponent * fast_log2(1.0f - a_t));
}

// Front-to-back compositing of a premultiplied colour (paper's blend (1 - a_dst, 1)).
struct Accum {
    glm::vec3 colour{0.0f};
    float alpha = 0.0f;
    void add(glm::vec3 premultiplied, float a) {
        const float w = 1.0f - alpha;
        colour += w * premultiplied;
        alpha += w * a;
    }
};

// Blinn-Phong at `pos` with unit normal `n` (zero: no orientation, lit as an isotropic medium), viewed
// along `view` (unit, from the point towards the eye). Returns the factor that multiplies the albedo,
// and adds the specular term to `spec`.
inline glm::vec3 lighting(const RenderSettings& s, glm::vec3 pos, glm::vec3 n, glm::vec3 view,
                          glm::vec3& spec) {
    glm::vec3 diffuse = s.ambient;
    const bool oriented = glm::dot(n, n) > 0.0f;
    for (const Light& l : s.lights) {
        glm::vec3 to_light = l.vector, radiance = l.colour;
        if (l.type == Light::Type::Point) {
            to_light = l.vector - pos;
            float d2 = glm::dot(to_light, to_light);
            if (!(d2 > 0.0f)) continue;
            to_light *= 1.0f / std::sqrt(d2);
            radiance /= d2;
        }
        if (!oriented) {
            diffuse += radiance;
            continue;
        }
        float ndl = glm::dot(n, to_light);
        if (ndl <= 0.0f) continue;
        diffuse += ndl * radiance;
        glm::vec3 h = to_light + view;
        float hl = glm::dot(h, h);
        if (hl > 0.0f && s.specular > 0.0f) {
            float ndh = glm::dot(n, h) / std::sqrt(hl);
            if (ndh > 0.0f) spec += s.specular * fast_exp2(s.shininess * fast_log2(ndh)) * radiance;
        }
    }
    return diffuse;
}

}  // namespace meso::shading
