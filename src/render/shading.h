// Shading maths of DESIGN sections 6 and 8, the one copy both renderers follow (the GLSL mirrors it).
#pragma once
#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include <algorithm>
#include <cmath>

#include "meso/render.h"

namespace meso::shading {

// Opacity of a sample of length ds from a texel alpha a_t that holds for a path of length L:
// a = 1 - (1 - a_t)^(ds / L), `exponent` = ds / L. log1p/expm1 keep small alphas exact.
inline float corrected_opacity(float a_t, float exponent) {
    if (a_t <= 0.0f) return 0.0f;
    if (a_t >= 1.0f) return 1.0f;
    return -std::expm1(exponent * std::log1p(-a_t));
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
inline glm::vec3 lighting(const RenderSettings& s, glm::vec3 pos, glm::vec3 n, glm::vec3 view, glm::vec3& spec) {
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
            float ndh = std::max(0.0f, glm::dot(n, h) / std::sqrt(hl));
            spec += s.specular * std::pow(ndh, s.shininess) * radiance;
        }
    }
    return diffuse;
}

// Texture-space normal to object space through the tet's map: n_o = normalize(A^T n_t).
inline glm::vec3 object_normal(const glm::mat3& A, glm::vec3 nt) {
    glm::vec3 n(glm::dot(A[0], nt), glm::dot(A[1], nt), glm::dot(A[2], nt));
    float l2 = glm::dot(n, n);
    return l2 > 1e-20f ? n / std::sqrt(l2) : glm::vec3(0.0f);
}

}  // namespace meso::shading
