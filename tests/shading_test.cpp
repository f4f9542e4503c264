// The shared shading maths (meso/shading_math.h) against closed forms, and the CPU renderer's 8-lane
// versions of it against it, lane by lane.
#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include <cmath>
#include <random>

#include "meso/error.h"
#include "meso/render.h"
#include "meso/shading_math.h"
#include "render/cpu/simd8.h"
#include "render/shading.h"

using namespace meso;

TEST(SharedShading, EachLevelIsCorrectedWithItsOwnUnitLengthBeforeTheBlend) {
    // A uniform medium of extinction sigma: level k's texel alpha holds for L_k = L0 2^k. A sample of
    // length ds then has opacity 1 - exp(-sigma ds) from either level and from any blend of the two.
    const float sigma = 3.0f, L0 = 0.05f, ds = 0.013f;
    for (int k = 0; k < 5; ++k) {
        const float Lk = L0 * float(1 << k), Lk1 = 2.0f * Lk;
        const glm::vec4 t0(0.2f, 0.8f, 0.3f, 1.0f - std::exp(-sigma * Lk)),
            t1(0.2f, 0.8f, 0.3f, 1.0f - std::exp(-sigma * Lk1));
        for (float frac : {0.0f, 0.25f, 0.5f, 0.9f}) {
            const glm::vec4 s = shading::blend_levels(t0, ds / Lk, t1, ds / Lk1, frac);
            EXPECT_NEAR(s.w, 1.0f - std::exp(-sigma * ds), 2e-6f) << k << " " << frac;
            EXPECT_NEAR(s.y, 0.8f * s.w, 2e-6f);
            // The rule a port gets wrong: blending the texels first, then correcting once. It is off.
            const float a_t = t0.w + frac * (t1.w - t0.w), L = Lk + frac * (Lk1 - Lk);
            if (frac > 0.0f && frac < 1.0f) {
                EXPECT_GT(std::abs(shading::corrected_opacity(a_t, ds / L) - s.w), 1e-4f) << k << " " << frac;
            }
        }
    }
}

TEST(SharedShading, FootprintsWeighTheirLongSideAndTheirArea) {
    using shading::surface_taps;
    using shading::voxel_footprint_scale;
    // A square footprint of side a reads a, turned any way.
    EXPECT_NEAR(voxel_footprint_scale({3.0f, 0.0f}, {0.0f, 3.0f}), 3.0f, 1e-5f);
    EXPECT_NEAR(voxel_footprint_scale({0.6f * 3.0f, 0.8f * 3.0f}, {-0.8f * 3.0f, 0.6f * 3.0f}), 3.0f, 1e-5f);
    // Four times as long as wide: the mean of the long side 4a and the area's side 2a, sqrt(8) a.
    EXPECT_NEAR(voxel_footprint_scale({4.0f, 0.0f}, {0.0f, 1.0f}), std::sqrt(8.0f), 1e-5f);
    // Edge-on (parallel moves, no area): one level finer than the long side, not level 0.
    EXPECT_NEAR(voxel_footprint_scale({2.0f, 0.0f}, {1.0f, 0.0f}), 1.0f, 1e-5f);
    // A surface texture's taps: a square footprint of side 8 texels is one tap at log2 8 - 1; one 32
    // long and 2 across, 4 taps along it (at most), each a square of 32 / 4 (log2 8 - 1, plus the
    // bias); 6 by 2, 3 taps each 2 across; forced levels one tap as they are; no move, level 0.
    EXPECT_EQ(surface_taps({8.0f, 0.0f}, {0.0f, 8.0f}, 0.0f, -1), glm::vec4(0.0f, 8.0f, 1.0f, 2.0f));
    const glm::vec4 t = surface_taps({32.0f, 0.0f}, {0.0f, 2.0f}, 0.5f, -1);
    EXPECT_EQ(glm::vec3(t), glm::vec3(32.0f, 0.0f, 4.0f));
    EXPECT_NEAR(t.w, 2.5f, 1e-5f);
    const glm::vec4 t3 = surface_taps({0.0f, 2.0f}, {6.0f, 0.0f}, 0.0f, -1);
    EXPECT_EQ(glm::vec3(t3), glm::vec3(6.0f, 0.0f, 3.0f));
    EXPECT_NEAR(t3.w, 0.0f, 1e-5f);
    EXPECT_EQ(surface_taps({32.0f, 0.0f}, {0.0f, 2.0f}, 0.5f, 2), glm::vec4(0.0f, 0.0f, 1.0f, 2.0f));
    EXPECT_EQ(surface_taps({0.0f, 0.0f}, {0.0f, 0.0f}, 0.0f, -1), glm::vec4(0.0f, 0.0f, 1.0f, 0.0f));
    // The Earth's mapping: moving along the equator by one 2 pi / W of arc is one texel of u; along
    // the meridian by pi / H, one texel of v.
    const glm::vec2 du = shading::spherical_texel_move({1.0f, 0.0f, 0.0f},
                                                       {0.0f, 0.0f, -6.2831853f / 2048.0f}, 2048.0f, 1024.0f);
    EXPECT_NEAR(du.x, 1.0f, 1e-4f);
    EXPECT_NEAR(du.y, 0.0f, 1e-6f);
    const glm::vec2 dv = shading::spherical_texel_move(
        {2.0f, 0.0f, 0.0f}, {0.0f, -2.0f * 3.14159265f / 1024.0f, 0.0f}, 2048.0f, 1024.0f);
    EXPECT_NEAR(dv.x, 0.0f, 1e-6f);
    EXPECT_NEAR(dv.y, 1.0f, 1e-4f);
}

TEST(SharedShading, CompositingAndEmissionFollowTheBlendEquation) {
    glm::vec4 acc(0.0f);
    acc = shading::composite(acc, glm::vec3(0.25f), 0.5f);
    acc = shading::add_emission(acc, glm::vec3(1.0f));  // (1 - A) e, A unchanged
    acc = shading::composite(acc, glm::vec3(0.4f), 0.5f);
    EXPECT_FLOAT_EQ(acc.w, 0.75f);
    EXPECT_FLOAT_EQ(acc.x, 0.25f + 0.5f * 1.0f + 0.5f * 0.4f);
}

TEST(SharedShading, TetSegmentMatchesTheClosedFormOfAUnitCornerTet) {
    // The tet x, y, z >= 0, x + y + z <= 1, and a ray from (0.2, 0.2, -1) along +z: in at z = 0, out at
    // x + y + z = 1, i.e. t = 1 and t = 1.6.
    const glm::vec3 e(0.2f, 0.2f, -1.0f), d(0.0f, 0.0f, 1.0f);
    const glm::vec3 n[4] = {{-1, 0, 0}, {0, -1, 0}, {0, 0, -1}, glm::normalize(glm::vec3(1.0f))};
    const float dist[4] = {0.0f, 0.0f, 0.0f, 1.0f / std::sqrt(3.0f)};
    float num[4];
    for (int f = 0; f < 4; ++f) num[f] = dist[f] - glm::dot(n[f], e);
    const glm::vec2 s = shading::tet_segment(n, num, d, 1e30f);
    EXPECT_NEAR(s.x, 1.0f, 1e-6f);
    EXPECT_NEAR(s.y, 1.6f, 1e-6f);
    EXPECT_FALSE(shading::tet_segment(n, num, d, 0.5f).x <
                 shading::tet_segment(n, num, d, 0.5f).y);  // its limit
    const glm::vec3 beside(2.0f, 0.2f, -1.0f);
    for (int f = 0; f < 4; ++f) num[f] = dist[f] - glm::dot(n[f], beside);
    const glm::vec2 miss = shading::tet_segment(n, num, d, 1e30f);
    EXPECT_FALSE(miss.x < miss.y);  // x = 2 is outside the tet along the whole ray
}

#if defined(MESO_SIMD8)
TEST(SharedShading, TheEightLaneLog2AndExp2FollowTheScalarOnes) {
    std::mt19937 rng(1);
    std::uniform_real_distribution<float> x(1e-6f, 1.0f), y(-130.0f, 0.0f);
    for (int i = 0; i < 2000; ++i) {
        alignas(32) float in[8], out[8], yin[8], yout[8];
        for (int k = 0; k < 8; ++k) in[k] = x(rng), yin[k] = y(rng);
        _mm256_store_ps(out, shading::fast_log2_8(_mm256_load_ps(in)));
        _mm256_store_ps(yout, shading::fast_exp2_8(_mm256_load_ps(yin)));
        for (int k = 0; k < 8; ++k) {
            ASSERT_NEAR(out[k], shading::fast_log2(in[k]), 2e-6f * std::max(1.0f, std::abs(out[k]))) << in[k];
            ASSERT_NEAR(yout[k], shading::fast_exp2(yin[k]), 1e-6f * shading::fast_exp2(yin[k]) + 1e-38f)
                << yin[k];
        }
    }
}

TEST(SharedShading, ShadeEightMatchesTheSharedBlinnPhongLaneByLane) {
    // shade8 (normals from the frame's gradients, per-lane depths and directions, directional and point
    // lights, unoriented samples) against object_normal + shade_sample on each lane.
    std::mt19937 rng(5);
    std::uniform_real_distribution<float> u(-1.0f, 1.0f), pos(0.0f, 1.0f);
    RenderSettings s;
    s.lights = {make_light(Light::Type::Directional, {0.3f, 0.8f, 0.5f}, {1.0f, 0.9f, 0.8f}),
                make_light(Light::Type::Point, {1.5f, 2.0f, 1.0f}, {2.0f, 2.0f, 2.5f})};
    const shading::ShadeParams p = shading::shade_params(s);
    for (int round = 0; round < 500; ++round) {
        const glm::vec3 gu(u(rng), u(rng), u(rng)), gv(u(rng), u(rng), u(rng)), eye(u(rng), u(rng), 3.0f);
        cpu::Lanes3 gw, premul, nt, dir, origin, out;  // origins per lane, as an orthographic view's
        alignas(32) float a[8], t[8];
        for (int k = 0; k < 8; ++k) {
            gw.set(k, glm::vec3(u(rng), u(rng), u(rng)));
            premul.set(k, glm::vec3(pos(rng), pos(rng), pos(rng)));
            nt.set(k,
                   k == 3 ? glm::vec3(0.0f) : glm::vec3(u(rng), u(rng), u(rng)));  // lane 3: no orientation
            dir.set(k, glm::normalize(glm::vec3(u(rng), u(rng), -1.0f)));
            a[k] = pos(rng), t[k] = 1.0f + 2.0f * pos(rng);
            origin.set(k, eye + 0.3f * glm::vec3(u(rng), u(rng), 0.0f));
        }
        cpu::shade8(p, gu, gv, gw, premul, a, nt, t, origin, dir, out, shading::LightShadows{}, false);
        for (int k = 0; k < 8; ++k) {
            const glm::vec3 n = shading::object_normal(gu, gv, gw.get(k), nt.get(k));
            const glm::vec3 want = shading::shade_sample(p, premul.get(k), a[k], n,
                                                         origin.get(k) + t[k] * dir.get(k), dir.get(k));
            for (int c = 0; c < 3; ++c)
                ASSERT_NEAR(out.get(k)[c], want[c], 2e-5f * std::max(1.0f, std::abs(want[c]))) << k;
        }
    }
}

TEST(SharedShading, EightLaneShadowLookupsMatchTheScalarOneLaneByLane) {
    // A directional light's map of random texels (opaque stops, and in transmittance mode layered
    // optical depths on some), read at random points in and around its view by surface_visibility8 and
    // medium_visibility8 against ShadowMap::visibility on each lane: surfaces with normals of any length
    // (some zero), grazing the light or not; points past every edge (clamped taps) and far outside.
    std::mt19937 rng(11);
    std::uniform_real_distribution<float> u(-1.0f, 1.0f), pos(0.0f, 1.0f);
    const glm::vec3 to_light = glm::normalize(glm::vec3(0.3f, 0.8f, 0.5f));
    for (int layers : {0, 8}) {
        ShadowMap m;
        m.mode = layers ? ShadowMode::Transmittance : ShadowMode::Depth;
        m.bias = 1.0f, m.slope_bias = 0.5f;
        ShadowView v;
        v.camera = Camera::orthographic(3.0f * to_light, glm::vec3(0.0f), {0, 1, 0}, 2.0f, 40, 40);
        v.layers = layers;
        v.texels.resize(40 * 40);
        for (ShadowTexel& k : v.texels) {
            k.opaque = pos(rng) < 0.3f ? INFINITY : 2.0f + 2.0f * pos(rng);
            if (layers && pos(rng) < 0.6f) {
                k.record = int32_t(v.layer_data.size());
                k.start = 2.0f + pos(rng), k.inv_spacing = 4.0f + 4.0f * pos(rng);
                float tau = 0.0f;
                for (int l = 0; l < layers; ++l) v.layer_data.push_back(tau += 0.3f * pos(rng));
            }
        }
        m.views.push_back(v);
        for (int round = 0; round < 400; ++round) {
            alignas(32) float px[8], py[8], pz[8], nx[8], ny[8], nz[8], got_s[8], got_m[8];
            for (int k = 0; k < 8; ++k) {
                const float reach = round % 10 == 0 ? 3.0f : 1.2f;  // some beyond the view's edges
                glm::vec3 p = reach * glm::vec3(u(rng), u(rng), u(rng));
                if (round == 7 && k == 2) p = glm::vec3(1e7f, 0.0f, 0.0f);  // far outside: lit
                glm::vec3 n =
                    (k == 5 ? 0.0f : 0.2f + pos(rng)) * glm::normalize(glm::vec3(u(rng), u(rng), u(rng)));
                px[k] = p.x, py[k] = p.y, pz[k] = p.z, nx[k] = n.x, ny[k] = n.y, nz[k] = n.z;
            }
            __m256 vs, vm;
            ASSERT_TRUE(cpu::surface_visibility8(m, to_light, _mm256_load_ps(px), _mm256_load_ps(py),
                                                 _mm256_load_ps(pz), _mm256_load_ps(nx), _mm256_load_ps(ny),
                                                 _mm256_load_ps(nz), vs));
            ASSERT_TRUE(
                cpu::medium_visibility8(m, _mm256_load_ps(px), _mm256_load_ps(py), _mm256_load_ps(pz), vm));
            _mm256_store_ps(got_s, vs), _mm256_store_ps(got_m, vm);
            for (int k = 0; k < 8; ++k) {
                const glm::vec3 p(px[k], py[k], pz[k]), n(nx[k], ny[k], nz[k]);
                EXPECT_NEAR(got_s[k], m.visibility(p, n, to_light, true), 2e-5f)
                    << layers << " " << round << " " << k;
                EXPECT_NEAR(got_m[k], m.visibility(p, glm::vec3(0.0f), to_light, false), 2e-5f)
                    << layers << " " << round << " " << k;
            }
        }
    }
}
#endif

TEST(SharedShading, MoreLightsThanTheShadersHoldAreRefused) {
    RenderSettings s;
    s.lights.assign(MESO_MAX_LIGHTS + 1, Light{});
    EXPECT_THROW(shading::shade_params(s), Error);
    s.lights.resize(MESO_MAX_LIGHTS);
    EXPECT_EQ(shading::shade_params(s).light_count, MESO_MAX_LIGHTS);
}
