// The CPU renderer's 8-lane versions of the shared shading maths (meso/shading_math.h: the one source,
// which these follow operation by operation and are tested against lane by lane), and what the CPU
// code wraps around it.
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
#include "meso/shading_math.h"
#include "meso/shadow.h"

namespace meso::shading {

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

// Front-to-back compositing (shading::composite) of premultiplied colours onto a pixel's colour and
// opacity.
struct Accum {
    glm::vec3 colour{0.0f};
    float alpha = 0.0f;
    void add(glm::vec3 premultiplied, float a) {
        const glm::vec4 r = composite(glm::vec4(colour, alpha), premultiplied, a);
        colour = glm::vec3(r), alpha = r.w;
    }
};

// The frame's shadow maps by light (null: none), as the shading reads them.
struct LightShadows {
    const ShadowMap* map[MESO_MAX_LIGHTS] = {};
    bool any = false;
    // Light li's visibility at pos (ShadowMap::visibility; 1 without a map).
    float visibility_of(const ShadeParams& p, int li, glm::vec3 pos, glm::vec3 n, bool surface) const {
        const ShadowMap* m = map[li];
        if (!m) return 1.0f;
        const glm::vec4 ld = light_direction(p.lights[li], pos);
        return ld.w > 0.0f ? m->visibility(pos, n, glm::vec3(ld), surface) : 1.0f;
    }
    // Each light's into vis[0 .. light_count).
    void visibility(const ShadeParams& p, glm::vec3 pos, glm::vec3 n, bool surface, float* vis) const {
        for (int li = 0; li < p.light_count; ++li) vis[li] = visibility_of(p, li, pos, n, surface);
    }
};
LightShadows light_shadows(std::span<const ShadowMap> maps, size_t light_count);

// The shaders' light parameters from the settings (at most MESO_MAX_LIGHTS lights; throws Error
// otherwise).
ShadeParams shade_params(const RenderSettings& s);

}  // namespace meso::shading
