// Shading maths of DESIGN sections 6 and 8, the one copy both renderers follow (the GLSL mirrors it).
#pragma once
#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#if defined(__AVX2__)
#include <immintrin.h>
#endif

#include "meso/render.h"

namespace meso::shading {

// log2 and exp2 without libm calls (they were a quarter of the frame): log2 through atanh's series on a
// mantissa in [sqrt(1/2), sqrt(2)), relative error below 1e-7; exp2 by a degree-6 polynomial on the
// fraction taken in [-1/2, 1/2] (relative error below 2e-7; on [0, 1) it was 1.5e-5, which for thin
// media is most of a sample's opacity: Shading.OpacityCorrectionMatchesThePowerLaw...).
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
    if (y < -125.0f) return 0.0f;
    const float n = std::floor(y + 0.5f), f = y - n;  // f in [-1/2, 1/2]: the polynomial is good there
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

#if defined(__AVX2__) && defined(__FMA__)
#define MESO_SIMD8 1
// fast_log2 and fast_exp2 on 8 lanes, the same operations lane by lane.
inline __m256 fast_log2_8(__m256 x) {  // x > 0, finite
    const __m256 one = _mm256_set1_ps(1.0f);
    const __m256i bits = _mm256_castps_si256(x);
    __m256i e = _mm256_sub_epi32(_mm256_and_si256(_mm256_srli_epi32(bits, 23), _mm256_set1_epi32(0xff)),
                                 _mm256_set1_epi32(127));
    __m256 m = _mm256_castsi256_ps(_mm256_or_si256(_mm256_and_si256(bits, _mm256_set1_epi32(0x007fffff)),
                                                   _mm256_set1_epi32(0x3f800000)));
    const __m256 big = _mm256_cmp_ps(m, _mm256_set1_ps(1.41421356f), _CMP_GT_OQ);
    m = _mm256_blendv_ps(m, _mm256_mul_ps(m, _mm256_set1_ps(0.5f)), big);
    e = _mm256_sub_epi32(e, _mm256_castps_si256(big));  // the mask is -1 where m was halved
    const __m256 sn = _mm256_div_ps(_mm256_sub_ps(m, one), _mm256_add_ps(m, one)), s2 = _mm256_mul_ps(sn, sn);
    __m256 poly = _mm256_fmadd_ps(s2, _mm256_set1_ps(1.0f / 9.0f), _mm256_set1_ps(1.0f / 7.0f));
    poly = _mm256_fmadd_ps(s2, poly, _mm256_set1_ps(1.0f / 5.0f));
    poly = _mm256_fmadd_ps(s2, poly, _mm256_set1_ps(1.0f / 3.0f));
    poly = _mm256_fmadd_ps(s2, poly, one);
    const __m256 ln = _mm256_mul_ps(_mm256_mul_ps(_mm256_set1_ps(2.0f), sn), poly);
    return _mm256_fmadd_ps(ln, _mm256_set1_ps(1.44269504f), _mm256_cvtepi32_ps(e));
}
inline __m256 fast_exp2_8(__m256 y) {  // y <= 0
    const __m256 n = _mm256_round_ps(_mm256_add_ps(y, _mm256_set1_ps(0.5f)),
                                     _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC),
                 f = _mm256_sub_ps(y, n);
    __m256 q = _mm256_fmadd_ps(f, _mm256_set1_ps(0.00015469f), _mm256_set1_ps(0.00133336f));
    q = _mm256_fmadd_ps(f, q, _mm256_set1_ps(0.00961813f));
    q = _mm256_fmadd_ps(f, q, _mm256_set1_ps(0.05550411f));
    q = _mm256_fmadd_ps(f, q, _mm256_set1_ps(0.24022651f));
    q = _mm256_fmadd_ps(f, q, _mm256_set1_ps(0.69314718f));
    q = _mm256_fmadd_ps(f, q, _mm256_set1_ps(1.0f));
    const __m256 r = _mm256_castsi256_ps(
        _mm256_add_epi32(_mm256_castps_si256(q), _mm256_slli_epi32(_mm256_cvtps_epi32(n), 23)));
    return _mm256_blendv_ps(r, _mm256_setzero_ps(), _mm256_cmp_ps(y, _mm256_set1_ps(-125.0f), _CMP_LT_OQ));
}
#endif

// corrected_opacity for 8 samples at once. A sample's opacity is a chain of some 30 dependent
// operations (a log2, an exp2); one sample after another, that latency held the semi-transparent
// renderer back, eight at a time it is throughput.
inline void corrected_opacity8(const float* a_t, float exponent, float* out) {
#if defined(MESO_SIMD8)
    const __m256 x = _mm256_loadu_ps(a_t), one = _mm256_set1_ps(1.0f);
    const __m256 r = fast_exp2_8(_mm256_mul_ps(_mm256_set1_ps(exponent), fast_log2_8(_mm256_sub_ps(one, x))));
    __m256 a = _mm256_sub_ps(one, r);
    a = _mm256_blendv_ps(a, _mm256_setzero_ps(), _mm256_cmp_ps(x, _mm256_setzero_ps(), _CMP_LE_OQ));
    a = _mm256_blendv_ps(a, one, _mm256_cmp_ps(x, one, _CMP_GE_OQ));
    _mm256_storeu_ps(out, a);
#else
    for (int j = 0; j < 8; ++j) out[j] = corrected_opacity(a_t[j], exponent);
#endif
}

#if defined(MESO_SIMD8)
// The same with one exponent per lane (8 pixels, each with its own step length).
inline __m256 corrected_opacity8(__m256 a_t, __m256 exponent) {
    const __m256 one = _mm256_set1_ps(1.0f);
    const __m256 r = fast_exp2_8(_mm256_mul_ps(exponent, fast_log2_8(_mm256_sub_ps(one, a_t))));
    __m256 a = _mm256_sub_ps(one, r);
    a = _mm256_blendv_ps(a, _mm256_setzero_ps(), _mm256_cmp_ps(a_t, _mm256_setzero_ps(), _CMP_LE_OQ));
    return _mm256_blendv_ps(a, one, _mm256_cmp_ps(a_t, one, _CMP_GE_OQ));
}
#endif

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
