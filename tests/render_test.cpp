#include <gtest/gtest.h>
#define GLM_ENABLE_EXPERIMENTAL
#include <tbb/global_control.h>
#include <glm/geometric.hpp>
#include <glm/gtc/constants.hpp>
#include <glm/gtx/intersect.hpp>
#include <glm/trigonometric.hpp>
#include <random>

#include <cmath>
#include <memory>

#include "meso/camera.h"
#include "meso/image.h"
#include "meso/mesh.h"
#include "meso/render.h"
#include "meso/shell.h"
#include "meso/visibility.h"
#include "meso/volume.h"
#include "render/cpu/packet.h"
#include "render/cpu/tiled.h"
#include "render/shading.h"
#include "slab.h"
#include "test_util.h"

using namespace meso;
using namespace meso::test;  // the slab (slab.h)

namespace {

Framebuffer render(const Shell& s, const Volume& v, const Camera& cam, RenderSettings st) {
    VisibilitySorter sorter;
    const VisibilityOrder& o = sorter.sort(s, cam, SortMethod::Sxmpvo);
    Framebuffer fb;
    make_cpu_renderer()->render({s, v, cam, o.back_to_front, st}, fb);
    return fb;
}

}  // namespace

TEST(Integration, UniformSlabMatchesBeerLambertAtSeveralAngles) {
    Slab slab(2.0);
    for (const Camera& cam : slab_views()) {
        Framebuffer fb = render(slab.shell, slab.volume, cam, unlit_settings(slab.h / 8, 10));
        EXPECT_GT(expect_beer_lambert(fb, cam, slab.h, slab.sigma), 1000u);
    }
}

TEST(Integration, UniformSlabMatchesBeerLambertInOrthographicViews) {
    // Parallel rays from the eye's plane (a directional light's view): every pixel sees the slab at the
    // same angle, through the packets and one pixel at a time, and through the exact reference.
    Slab slab(2.0);
    for (const Camera& persp : slab_views()) {
        const Camera cam = Camera::orthographic(persp.eye, persp.target, persp.up, 2.6f, 96, 80);
        for (bool packets : {true, false}) {
            RenderSettings st = unlit_settings(slab.h / 8, 10);
            st.packets = packets;
            const Framebuffer fb = render(slab.shell, slab.volume, cam, st);
            EXPECT_GT(expect_beer_lambert(fb, cam, slab.h, slab.sigma), 400u);
            // The rays that pass beside the slab (from their own origins) see only the background.
            size_t beside = 0;
            for (int y = 0; y < fb.height; ++y)
                for (int x = 0; x < fb.width; ++x) {
                    const glm::dvec3 o(cam.ray_origin(x, y)), d(cam.ray_dir(x, y));
                    const glm::dvec3 a = o + ((slab.h - o.y) / d.y) * d, b = o - (o.y / d.y) * d;
                    // Both ends of its path between the planes y = h and y = 0 on one side of the square.
                    const bool out = (a.x > 1.05 && b.x > 1.05) || (a.x < -1.05 && b.x < -1.05) ||
                                     (a.z > 1.05 && b.z > 1.05) || (a.z < -1.05 && b.z < -1.05);
                    if (!out) continue;
                    EXPECT_EQ(fb.at(x, y).x, 0.0f) << x << "," << y;
                    ++beside;
                }
            EXPECT_GT(beside, 100u);
        }
        Framebuffer ref;
        make_reference_renderer()->render({slab.shell, slab.volume, cam, {}, unlit_settings(slab.h / 8, 10)},
                                          ref);
        EXPECT_GT(expect_beer_lambert(ref, cam, slab.h, slab.sigma), 400u);
    }
}

TEST(Integration, UniformMediumIsInvariantToTheSampleCount) {
    Slab slab(3.0);
    Camera cam = slab_views()[2];
    Framebuffer a = render(slab.shell, slab.volume, cam, unlit_settings(slab.h / 8, 4));
    Framebuffer b = render(slab.shell, slab.volume, cam, unlit_settings(slab.h / 8, 64));
    expect_beer_lambert(a, cam, slab.h, slab.sigma);
    float max_diff = 0;
    for (size_t i = 0; i < a.pixels.size(); ++i)
        max_diff = std::max(max_diff, std::abs(a.pixels[i].x - b.pixels[i].x));
    EXPECT_LT(max_diff, 1.0f / 255.0f);
}

TEST(Integration, EveryMipLevelGivesTheSameTransmittance) {
    Slab slab(2.5);
    ASSERT_EQ(slab.volume.level_count(), 4);
    Camera cam = slab_views()[1];
    for (int k = 0; k < slab.volume.level_count(); ++k) {
        RenderSettings st = unlit_settings(slab.h / 8, 7);
        st.mip_level = k;
        EXPECT_GT(expect_beer_lambert(render(slab.shell, slab.volume, cam, st), cam, slab.h, slab.sigma),
                  2000u)
            << "level " << k;
    }
}

TEST(Integration, OpaqueModeMatchesTheSortedPipelineOnAnOpaqueMedium) {
    Slab slab(1e6);  // a_t = 1: the first sample stops every ray
    Camera cam = slab_views()[1];
    RenderSettings st = unlit_settings(slab.h / 8, 8);
    Framebuffer sorted = render(slab.shell, slab.volume, cam, st);
    st.opaque = true;
    Framebuffer opaque = render(slab.shell, slab.volume, cam, st);
    size_t hit = 0;
    for (size_t i = 0; i < sorted.pixels.size(); ++i) {
        EXPECT_NEAR(sorted.pixels[i].x, opaque.pixels[i].x, 1e-4f);
        hit += opaque.pixels[i].x > 0.99f;
    }
    EXPECT_GT(hit, 2000u);
}

TEST(Render, TheBaseIsLitWhereADoubleRayCastMeetsItFirst) {
    // The base surface's raster (8 pixels of a row at a time, a row's last few in masked lanes) and
    // its shading (8 hits at a time) against a ray cast in double precision: a coarse sphere under an
    // empty shell, lit by one directional light with no ambient and no highlight, seen at odd image
    // sizes (rows of every length), in perspective and orthographic views. Each pixel's colour must be
    // the base colour times Lambert's cosine of the nearest triangle's interpolated normal (facing
    // the ray), or the background where no triangle is met; pixels within 1e-3 (barycentric) of an
    // edge, or with two hits at nearly one depth, are left out.
    ShellOptions o;
    o.thickness = 0.1f;
    const Shell s = build_shell(make_uv_sphere(1.0f, 11, 7), o);
    TextureContext ctx;
    ctx.thickness = o.thickness;
    const Volume empty = make_texture("uniform:color=1,1,1:size=8:sigma=0", ctx);
    RenderSettings st;
    st.unit_length = 0.1f;
    st.ambient = glm::vec3(0.0f);
    st.specular = 0.0f;
    st.base_colour = glm::vec3(0.9f, 0.6f, 0.3f);
    st.background = glm::vec4(0, 0, 0, 1);
    const glm::dvec3 to_light = glm::normalize(glm::dvec3(0.8, 0.5, -0.3));
    st.lights = {make_light(Light::Type::Directional, glm::vec3(to_light), glm::vec3(1.0f))};
    const std::vector<Camera> cams = {
        Camera::look_at({0.4f, 0.9f, 3.1f}, {0, 0, 0}, {0, 1, 0}, 45.0f, 97, 83),
        Camera::look_at({-2.2f, -1.1f, 1.7f}, {0.1f, 0, 0}, {0, 1, 0}, 60.0f, 61, 101),
        Camera::orthographic({2.5f, 1.5f, -2.0f}, {0, 0, 0}, {0, 1, 0}, 2.6f, 75, 67)};
    size_t checked = 0, covered = 0;
    for (const Camera& cam : cams) {
        const Framebuffer fb = render(s, empty, cam, st);
        for (int y = 0; y < cam.height; ++y)
            for (int x = 0; x < cam.width; ++x) {
                const glm::dvec3 e(cam.ray_origin(x, y)), d(cam.ray_dir(x, y));
                double best = INFINITY, second = INFINITY, margin = INFINITY;
                glm::dvec3 n(0.0);
                for (const auto& tri : s.base_triangles) {
                    const glm::dvec3 p0(s.vertices[tri[0]]), p1(s.vertices[tri[1]]), p2(s.vertices[tri[2]]);
                    const glm::dvec3 e1 = p1 - p0, e2 = p2 - p0, pv = glm::cross(d, e2);
                    const double det = glm::dot(e1, pv);
                    if (std::abs(det) < 1e-12) continue;
                    const glm::dvec3 q0 = e - p0, qv = glm::cross(q0, e1);
                    const double u = glm::dot(q0, pv) / det, v = glm::dot(d, qv) / det,
                                 t = glm::dot(e2, qv) / det;
                    if (!(t > 0.0)) continue;
                    const double m = std::min({u, v, 1.0 - u - v});
                    if (m < -1e-3) continue;
                    margin = std::min(margin, std::abs(m));
                    if (m < 0.0) continue;
                    if (t < best) {
                        second = best, best = t;
                        n = (1.0 - u - v) * glm::dvec3(s.normals[tri[0]]) +
                            u * glm::dvec3(s.normals[tri[1]]) + v * glm::dvec3(s.normals[tri[2]]);
                    } else {
                        second = std::min(second, t);
                    }
                }
                if (margin < 1e-3 || second - best < 1e-4 * best) continue;
                ++checked;
                const glm::vec4 c = fb.at(x, y);
                if (best == INFINITY) {
                    EXPECT_EQ(c.x + c.y + c.z, 0.0f) << x << "," << y;
                    continue;
                }
                ++covered;
                n = glm::normalize(n);
                if (glm::dot(n, d) > 0.0) n = -n;  // two-sided
                const double lambert = std::max(glm::dot(n, to_light), 0.0);
                EXPECT_NEAR(c.x, 0.9 * lambert, 2e-3) << x << "," << y;
                EXPECT_NEAR(c.z, 0.3 * lambert, 2e-3) << x << "," << y;
            }
    }
    EXPECT_GT(covered, size_t(4000));
    EXPECT_GT(checked, covered + size_t(4000));
}

TEST(Shading, BaseSurfaceFollowsLambertsCosine) {
    Slab slab(0.0);  // an empty shell: only the base surface shows
    Camera cam = Camera::look_at({0.3f, 3, 0.2f}, {0, 0, 0}, {0, 1, 0}, 20.0f, 32, 32);
    for (float deg : {0.0f, 60.0f}) {
        RenderSettings st;
        st.unit_length = slab.h / 8;
        st.ambient = glm::vec3(0.0f);
        st.specular = 0.0f;
        st.base_colour = glm::vec3(0.8f, 0.5f, 0.2f);
        st.background = glm::vec4(0, 0, 0, 1);
        Light l;
        l.vector = glm::vec3(std::sin(glm::radians(deg)), std::cos(glm::radians(deg)), 0.0f);
        st.lights = {l};
        Framebuffer fb = render(slab.shell, slab.volume, cam, st);
        const float c = std::cos(glm::radians(deg));
        EXPECT_NEAR(fb.at(16, 16).x, 0.8f * c, 1e-4f);
        EXPECT_NEAR(fb.at(16, 16).z, 0.2f * c, 1e-4f);
    }
}

TEST(Render, ALightPassesOpticalDepthFollowsItsSamplesInAnyOrder) {
    // A light pass's capture (cpu::OpticalDepth): runs of samples, some out of the light's order (a
    // visibility cycle's tets), one overlapping another, one with nothing; its nodes against tau(t)
    // integrated from the samples themselves (each sample's depth spread evenly over its span, the
    // part an earlier one covers not counted twice).
    cpu::OpticalDepth od;
    const float stage[] = {0.2f, 0.0f, 0.3f, 0.1f};  // one run of 4, the second with nothing
    od.add_run(2.0f, 0.25f, stage, 1, 4);            // centres 2, 2.25, 2.5, 2.75: [1.875, 2.875]
    od.add(1.0f, 0.5f, 0.4f);                        // [0.75, 1.25], before the run: out of order
    od.add(1.5f, 0.5f, 0.2f);                        // [1.25, 1.75], extends it
    od.add(2.8125f, 0.125f, 0.6f);                   // [2.75, 2.875]: inside the run's last sample
    std::vector<glm::vec2> nodes;
    std::vector<glm::vec3> scratch;
    const size_t n = od.nodes(nodes, scratch);
    ASSERT_GT(n, 2u);
    auto tau_at = [&](float t) {  // the nodes, linear between
        if (t <= nodes[0].x) return 0.0f;
        for (size_t m = 1; m < n; ++m)
            if (t <= nodes[m].x)
                return nodes[m - 1].y +
                       (t - nodes[m - 1].x) / (nodes[m].x - nodes[m - 1].x) * (nodes[m].y - nodes[m - 1].y);
        return nodes[n - 1].y;
    };
    // Sorted by start: [0.75, 1.25] 0.4, [1.25, 1.75] 0.2, [1.875, 2.125] 0.2, [2.375, 2.625] 0.3,
    // [2.625, 2.875] 0.1, then [2.75, 2.875] 0.6 wholly inside what is counted: dropped.
    EXPECT_NEAR(tau_at(0.5f), 0.0f, 1e-6f);
    EXPECT_NEAR(tau_at(1.0f), 0.2f, 1e-6f);
    EXPECT_NEAR(tau_at(1.8f), 0.6f, 1e-6f);  // the gap: flat
    EXPECT_NEAR(tau_at(2.0f), 0.7f, 1e-6f);
    EXPECT_NEAR(tau_at(2.5f), 0.95f, 1e-6f);
    EXPECT_NEAR(tau_at(3.0f), 1.2f, 1e-6f);
    // The same samples in the light's order give the same nodes.
    cpu::OpticalDepth in_order;
    in_order.add(1.0f, 0.5f, 0.4f);
    in_order.add(1.5f, 0.5f, 0.2f);
    in_order.add_run(2.0f, 0.25f, stage, 1, 4);
    in_order.add(2.8125f, 0.125f, 0.6f);
    std::vector<glm::vec2> again;
    ASSERT_EQ(in_order.nodes(again, scratch), n);
    for (size_t m = 0; m < n; ++m) EXPECT_EQ(again[m], nodes[m]) << m;
}

TEST(Render, ATexelsLayersFollowItsNodesLinearly) {
    // cpu::resample_layers (8 layers at a time in AVX2, the rest one by one) against tau(t) read off
    // the nodes by a binary search: random increasing nodes (some steps of zero length, a flat tail),
    // layer counts that leave every remainder of 8, and the range rule (from the first node to where
    // tau comes within 0.01 of its last value; for a ray fainter than that, 99% of it).
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    for (int L : {2, 5, 8, 9, 15, 16, 17, 24, 33})
        for (int trial = 0; trial < 40; ++trial) {
            const size_t count = 2 + size_t(u(rng) * 60.0f);
            std::vector<glm::vec2> nodes(count);
            float t = 1.0f + 3.0f * u(rng), tau = 0.0f;
            for (size_t m = 0; m < count; ++m) {
                nodes[m] = {t, tau};
                t += u(rng) < 0.1f ? 0.0f : 0.01f + 0.2f * u(rng);
                tau += m + 4 > count ? 0.001f * u(rng) : u(rng) < 0.3f ? 0.0f : 0.5f * u(rng);
            }
            std::vector<float> layer(size_t(L), -1.0f);
            const cpu::LayerRange r = cpu::resample_layers(nodes.data(), count, L, layer.data());
            size_t last = count - 1;
            while (last > 0 && nodes[last - 1].y >= nodes[count - 1].y - 0.01f) --last;
            if (last == 0) {  // a faint ray: to where it reaches 99% of its last value
                last = count - 1;
                while (last > 0 && nodes[last - 1].y >= 0.99f * nodes[count - 1].y) --last;
            }
            EXPECT_EQ(r.start, nodes[0].x);
            const float t1 = std::max(nodes[last].x, r.start * (1.0f + 1e-6f) + 1e-12f);
            EXPECT_NEAR(r.spacing, (t1 - r.start) / float(L - 1), 1e-6f);
            for (int l = 0; l < L - 1; ++l) {
                const float tl = r.start + float(l) * r.spacing;
                // The first node past node 0 at or after tl (the last one at most), and the one before.
                size_t m = size_t(std::lower_bound(nodes.begin() + 1, nodes.end() - 1, tl,
                                                   [](const glm::vec2& a, float x) { return a.x < x; }) -
                                  nodes.begin());
                const glm::vec2 a = nodes[m - 1], b = nodes[m];
                const float f = b.x > a.x ? std::clamp((tl - a.x) / (b.x - a.x), 0.0f, 1.0f) : 1.0f;
                EXPECT_NEAR(layer[size_t(l)], a.y + f * (b.y - a.y), 1e-5f) << "L " << L << ", layer " << l;
            }
            EXPECT_EQ(layer[size_t(L - 1)], nodes[count - 1].y);
        }
}

TEST(Render, SameImageWhateverTheThreadCount) {
    ShellOptions o;
    o.thickness = 0.15f;
    o.tiling = {4, 2};
    Shell s = build_shell(make_uv_sphere(1.0f, 24, 12), o);
    TextureContext ctx;
    ctx.thickness = o.thickness;
    Volume v = make_texture("fur:res=32:depth=16", ctx);
    Camera cam = Camera::look_at({0.5f, 0.8f, 3.0f}, {0, 0, 0}, {0, 1, 0}, 40.0f, 100, 90);
    RenderSettings st;
    st.unit_length = o.thickness / 16;
    st.lights = {Light{}};
    Framebuffer one, two;
    {
        tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
        one = render(s, v, cam, st);
    }
    {
        tbb::global_control c(tbb::global_control::max_allowed_parallelism, 2);
        two = render(s, v, cam, st);
    }
    ASSERT_EQ(one.pixels.size(), two.pixels.size());
    EXPECT_TRUE(one.pixels == two.pixels);
}

TEST(Render, TransparentBackgroundGivesAlphaOneMinusTransmittance) {
    Slab slab(2.0);
    Camera cam = slab_views()[0];
    RenderSettings st = unlit_settings(slab.h / 8, 10);
    st.draw_base = false;
    st.background = glm::vec4(0.0f);
    Framebuffer fb = render(slab.shell, slab.volume, cam, st);
    // Through the slab without a base: the path is the slab's full height over the view's cosine.
    const int x = 48, y = 48;
    glm::dvec3 d(cam.ray_dir(x, y));
    double expected = 1.0 - std::exp(-slab.sigma * slab.h / std::abs(d.y));
    EXPECT_NEAR(fb.at(x, y).w, expected, 1.0 / 255.0);
    EXPECT_EQ(fb.at(0, 0).w, 0.0f);
}

namespace {

double psnr(const Framebuffer& a, const Framebuffer& b) {
    double sum = 0;
    for (size_t i = 0; i < a.pixels.size(); ++i)
        for (int c = 0; c < 3; ++c)
            sum += double(a.pixels[i][c] - b.pixels[i][c]) * double(a.pixels[i][c] - b.pixels[i][c]);
    return 10.0 * std::log10(1.0 / (sum / (3.0 * double(a.pixels.size()))));
}

struct FurScene {
    Shell shell;
    Volume volume;
    Camera camera;
    RenderSettings settings;
    FurScene(const TriangleMesh& mesh, glm::vec3 eye) {
        ShellOptions o;
        o.thickness = 0.12f;
        o.tiling = {6, 3};
        shell = build_shell(mesh, o);
        TextureContext ctx;
        ctx.thickness = o.thickness;
        volume = make_texture("fur:res=32:depth=16", ctx);
        camera = Camera::look_at(eye, {0, 0, 0}, {0, 1, 0}, 40.0f, 80, 80);
        settings.unit_length = o.thickness / 16;
        settings.lights = {Light{}};
    }
    Framebuffer cpu(int samples, SortMethod method = SortMethod::Sxmpvo) {
        Framebuffer fb;
        render(samples, method, &fb);
        return fb;
    }
    RenderStats render(int samples, SortMethod method = SortMethod::Sxmpvo, Framebuffer* out = nullptr) {
        VisibilitySorter sorter;
        RenderSettings st = settings;
        st.samples = samples;
        Framebuffer fb;
        return make_cpu_renderer()->render(
            {shell, volume, camera, sorter.sort(shell, camera, method).back_to_front, st}, out ? *out : fb);
    }
    Framebuffer reference() {
        Framebuffer fb;
        make_reference_renderer(8.0f)->render({shell, volume, camera, {}, settings}, fb);
        return fb;
    }
    // A frame of N samples a segment with the settings as they stand: its PSNR against `ref`, and the
    // samples it took.
    struct Trial {
        double psnr;
        uint64_t samples;
    };
    Trial trial(int samples, const Framebuffer& ref) {
        Framebuffer fb;
        const RenderStats s = render(samples, SortMethod::Sxmpvo, &fb);
        return {psnr(fb, ref), s.samples};
    }
};

TEST(Render, StatsStateTheTexturesMemoryPerVoxel) {
    // What the CPU renderer holds of a texture, counted here from the layout: per voxel of every
    // level, the float texel (16 bytes) and normal (12) and the renderer's own packed word (8) while the
    // volume is not packed, the volume's word (8) once it is; alpha8 (1), two cell bits; a spare normal
    // per level, and bricks and tables that are small beside these.
    FurScene scene(make_uv_sphere(1.0f, 12, 6), {0.5f, 0.8f, 3.0f});  // fur:res=32:depth=16
    const RenderStats r = scene.render(10);
    ASSERT_EQ(r.texture_voxels, size_t(32 * 32 * 16));
    double floats = 0.0, packed = 0.0;
    for (const VolumeLevel& l : scene.volume.levels) {
        floats += double(l.voxel_count()) * (16 + 12 + 8 + 1 + 0.25) + 12;
        packed += double(l.voxel_count()) * (8 + 1 + 0.25);
    }
    EXPECT_GE(double(r.texture_bytes), floats);
    EXPECT_LE(double(r.texture_bytes), 1.1 * floats);
    const Framebuffer before = scene.cpu(10);
    pack_volume(scene.volume);
    const RenderStats p = scene.render(10);
    EXPECT_GE(double(p.texture_bytes), packed);
    EXPECT_LE(double(p.texture_bytes), 1.1 * packed);
    EXPECT_LE(double(p.texture_bytes), 16.0 * double(p.texture_voxels));  // issue 13's bound
    // The same texels either way: the same image, bit for bit.
    const Framebuffer after = scene.cpu(10);
    EXPECT_EQ(before.pixels, after.pixels);
}

}  // namespace

TEST(Render, ALodBiasShiftsTheLevelsTheFootprintChooses) {
    // The level of detail plus lod_bias, clamped to the pyramid: a bias past its depth gives every
    // segment the coarsest level, as forcing that level does, and one far below zero level 0, as forcing
    // level 0 does; a bias of one level in between is neither.
    FurScene scene(make_uv_sphere(1.0f, 24, 12), {0.6f * 6, 0.9f * 6, 4.5f * 6});
    VisibilitySorter sorter;
    const auto order = sorter.sort(scene.shell, scene.camera, SortMethod::Sxmpvo).back_to_front;
    auto draw = [&](float bias, int level) {
        RenderSettings st = scene.settings;
        st.lod_bias = bias, st.mip_level = level;
        Framebuffer fb;
        make_cpu_renderer()->render({scene.shell, scene.volume, scene.camera, order, st}, fb);
        return fb;
    };
    const int last = scene.volume.level_count() - 1;
    ASSERT_GE(last, 3);
    const Framebuffer coarse = draw(16.0f, -1), fine = draw(-16.0f, -1), one = draw(1.0f, -1);
    const Framebuffer forced_last = draw(0.0f, last), forced_0 = draw(0.0f, 0), by_footprint = draw(0.0f, -1);
    EXPECT_GT(compare_images(coarse, forced_last).psnr, 90.0);
    EXPECT_GT(compare_images(fine, forced_0).psnr, 90.0);
    EXPECT_LT(compare_images(one, by_footprint).psnr, 60.0);
    EXPECT_LT(compare_images(one, forced_last).psnr, 60.0);
    EXPECT_LT(compare_images(by_footprint, forced_0).psnr, 60.0);  // (minified: the footprint reads coarser)
    RenderSettings bad = scene.settings;
    bad.lod_bias = std::nanf("");
    Framebuffer fb;
    EXPECT_THROW(make_cpu_renderer()->render({scene.shell, scene.volume, scene.camera, order, bad}, fb),
                 Error);
}

TEST(Render, ARunOfFogIsTheClosedFormOfItsProfile) {
    // A fog of extinction sigma exp(-w / f) over a plane (its bricks all layered), unlit, at level 0,
    // seen at four angles: a pixel's opacity is 1 - exp(-L sigma f (1 - exp(-1 / f))), L its path
    // through the slab. The runs of fog (RenderSettings::fog_runs) meet that closed form within 1e-3 at
    // 4 samples a segment, in packets and one pixel at a time; the same march sample by sample misses it
    // (the midpoint rule on an exponential: 5e-3 to 1e-2 here, the runs 1.5e-4), which the test also
    // asserts, so that the runs are what passes. Lit by a directional light (the fog's light then the
    // same along a run), the runs agree with the reference renderer's dense march (3e-5; sampled: 0.02).
    const float h = 0.25f;
    ShellOptions o;
    o.thickness = h;
    const Shell shell = build_shell(make_plane(2.0f, 4), o);
    TextureContext ctx;
    ctx.thickness = h;
    const double sigma = 8.0, f = 0.3;
    const Volume fog = make_texture("fog:res=8:depth=32:sigma=8:falloff=0.3:color=1,1,1", ctx);
    const double per_length = sigma * f * (1.0 - std::exp(-1.0 / f));
    for (const Camera& cam : slab_views()) {
        RenderSettings st = unlit_settings(h / 32.0f, 4);
        st.mip_level = 0;
        const Framebuffer runs = render(shell, fog, cam, st);
        st.packets = false;
        const Framebuffer one_pixel = render(shell, fog, cam, st);
        st.packets = true, st.fog_runs = false;
        const Framebuffer sampled = render(shell, fog, cam, st);
        double worst_runs = 0.0, worst_one = 0.0, worst_sampled = 0.0;
        size_t seen = 0;
        for (int y = 0; y < cam.height; ++y)
            for (int x = 0; x < cam.width; ++x) {
                double length;
                if (!slab_path(cam, x, y, h, length)) continue;
                const double expect = 1.0 - std::exp(-per_length * length);
                worst_runs = std::max(worst_runs, std::abs(double(runs.at(x, y).x) - expect));
                worst_one = std::max(worst_one, std::abs(double(one_pixel.at(x, y).x) - expect));
                worst_sampled = std::max(worst_sampled, std::abs(double(sampled.at(x, y).x) - expect));
                ++seen;
            }
        EXPECT_GT(seen, 1000u);
        EXPECT_LT(worst_runs, 1e-3);
        EXPECT_LT(worst_one, 1e-3);
        EXPECT_GT(worst_sampled, 3.0 * worst_runs);
    }
    RenderSettings lit;
    lit.samples = 4, lit.mip_level = 0, lit.unit_length = h / 32.0f;
    lit.background = glm::vec4(0, 0, 0, 1), lit.base_colour = glm::vec3(0.2f, 0.3f, 0.1f);
    lit.lights = {
        make_light(Light::Type::Directional, glm::normalize(glm::vec3(0.3f, 1.0f, 0.2f)), glm::vec3(0.9f))};
    // (The same fog with its normals cleared: lit as an isotropic medium, the same light all along.)
    Volume ground = make_volume(8, 8, 32, "fog without normals");
    for (int z = 0; z < 32; ++z) {
        const double w = (double(z) + 0.5) / 32.0;
        const float a = float(-std::expm1(-sigma * std::exp(-w / f) * double(h) / 32.0));
        for (int y = 0; y < 8; ++y)
            for (int x = 0; x < 8; ++x) ground.levels[0].rgba[ground.levels[0].index(x, y, z)] = {1, 1, 1, a};
    }
    build_mip_pyramid(ground);
    for (VolumeLevel& l : ground.levels) std::fill(l.normals.begin(), l.normals.end(), glm::vec3(0.0f));
    pack_volume(ground);
    const Camera cam = slab_views()[2];
    const Framebuffer runs = render(shell, ground, cam, lit);
    lit.fog_runs = false;
    Framebuffer dense;
    make_reference_renderer()->render({shell, ground, cam, {}, lit}, dense);
    lit.fog_runs = true, lit.samples = 4;
    const Framebuffer sampled_lit = [&] {
        RenderSettings t = lit;
        t.fog_runs = false;
        return render(shell, ground, cam, t);
    }();
    float worst = 0.0f, worst_sampled = 0.0f;
    for (size_t i = 0; i < dense.pixels.size(); ++i) {
        worst = std::max(worst, glm::length(glm::vec3(runs.pixels[i] - dense.pixels[i])));
        worst_sampled =
            std::max(worst_sampled, glm::length(glm::vec3(sampled_lit.pixels[i] - dense.pixels[i])));
    }
    EXPECT_LT(worst, 1e-3f);
    EXPECT_GT(worst_sampled, 3.0f * worst);
}

TEST(Render, PacketsOfEightPixelsGiveThePerPixelImage) {
    // The 8-lane march against the one-pixel march (itself checked against Beer-Lambert and the
    // reference): fur and clouds (mixed bricks, levels blended at this distance), trees in fog (layered
    // bricks), with a point light, unlit, and with a density floor (lanes with different sample counts).
    struct Case {
        const char* texture;
        bool point_light, unlit;
        float floor, ceiling = 0.0f;
    };
    for (const Case& c :
         {Case{"fur:res=32:depth=16", false, false, 0.0f}, Case{"clouds:res=32:depth=16", true, false, 0.0f},
          Case{"trees:res=32:depth=16:count=3:fog=30", false, false, 0.0f},
          Case{"trees:res=32:depth=16:count=3:fog=30", true, true, 1.0f},
          Case{"fur:res=32:depth=16", false, false, 0.0f, 1.5f}}) {
        FurScene scene(make_uv_sphere(1.0f, 24, 12), {0.6f, 0.9f, 4.5f});
        TextureContext ctx;
        ctx.thickness = 0.12f;
        scene.volume = make_texture(c.texture, ctx);
        if (c.point_light)
            scene.settings.lights.push_back(Light{Light::Type::Point, {2, 2, 2}, {3, 3, 3}, std::nullopt});
        scene.settings.unlit = c.unlit;
        scene.settings.min_samples_per_voxel = c.floor;
        scene.settings.max_samples_per_voxel = c.ceiling;
        VisibilitySorter sorter;
        const auto order = sorter.sort(scene.shell, scene.camera, SortMethod::Sxmpvo).back_to_front;
        Framebuffer lanes, single;
        RenderSettings st = scene.settings;
        st.samples = 12;
        const RenderStats a =
            make_cpu_renderer()->render({scene.shell, scene.volume, scene.camera, order, st}, lanes);
        st.packets = false;
        const RenderStats b =
            make_cpu_renderer()->render({scene.shell, scene.volume, scene.camera, order, st}, single);
        // Rounding may end a ray one sample earlier or later at the termination threshold, which moves
        // a pixel by up to 1 - termination; everything else agrees to float rounding.
        float worst = 0.0f;
        double sum2 = 0.0;
        size_t seen = 0;
        for (size_t i = 0; i < lanes.pixels.size(); ++i) {
            const glm::vec4 d = glm::abs(lanes.pixels[i] - single.pixels[i]);
            worst = std::max({worst, d.x, d.y, d.z, d.w});
            sum2 += double(glm::dot(d, d));
            seen += single.pixels[i].w > 0.0f;
        }
        EXPECT_LT(worst, 2.0f * (1.0f - st.termination)) << c.texture;
        EXPECT_LT(std::sqrt(sum2 / double(lanes.pixels.size())), 1e-5) << c.texture;
        EXPECT_GT(seen, 1000u) << c.texture;
        EXPECT_EQ(a.segments, b.segments) << c.texture;
    }
}

TEST(Render, OpaquePacketsFindAndShadeTheSurfacesThePerPixelMarchFinds) {
    // Opaque mode in 8 lanes (search, bisection, shading) against the one-pixel march (itself checked
    // against the half-alpha surface): rocks and a statue, one and two mip levels. The lanes' arithmetic
    // rounds differently, so a sample right at alpha 0.5 may fall either side: a few edge pixels may
    // differ, the rest to float rounding.
    for (const char* texture : {"rocks:res=64:depth=16:count=12", "statue:res=32:depth=16"}) {
        for (float distance : {2.8f, 6.0f}) {
            FurScene scene(make_uv_sphere(1.0f, 24, 12), {0.6f, 0.9f, distance});
            TextureContext ctx;
            ctx.thickness = 0.12f;
            scene.volume = make_texture(texture, ctx);
            RenderSettings st = scene.settings;
            st.opaque = true;
            Framebuffer lanes, single;
            make_cpu_renderer()->render({scene.shell, scene.volume, scene.camera, {}, st}, lanes);
            st.packets = false;
            make_cpu_renderer()->render({scene.shell, scene.volume, scene.camera, {}, st}, single);
            size_t differ = 0, rock = 0;
            double sum2 = 0.0;
            for (size_t i = 0; i < lanes.pixels.size(); ++i) {
                const glm::vec4 d = glm::abs(lanes.pixels[i] - single.pixels[i]);
                differ += std::max({d.x, d.y, d.z, d.w}) > 1.0f / 255.0f;
                sum2 += double(glm::dot(d, d));
                rock += single.pixels[i] != single.pixels[0];
            }
            EXPECT_LE(differ, rock / 500) << texture << " at " << distance;
            EXPECT_LT(std::sqrt(sum2 / double(lanes.pixels.size())), 1e-3) << texture << " at " << distance;
            EXPECT_GT(rock, 500u) << texture;
        }
    }
}

// A tiled renderer that marches nothing: its frame set-up, and the tet-level tests opaque mode skips
// tets by, open to a test.
class SetUpOnly final : public cpu::TiledRenderer {
  public:
    const char* name() const override { return "set-up only"; }
    using TiledRenderer::tet_may_hold_surface;

  protected:
    const uint32_t* tet_sequence(const FrameInput&) override { return nullptr; }
    void march_tile(const FrameInput&, size_t, const PixelRect&, cpu::TileScratch&,
                    cpu::TileCounters&) override {}
};

TEST(Render, OpaqueTetsSkippedByTheirBoxesHoldNoSurface) {
    // Against brute force: in every tet the skip says holds nothing, no point (barycentric samples
    // mapped by the tet's corners' uvw) has alpha8 of 1/2 or more on any level a pixel's segment through
    // it reads (segment_lod at the point's distance, and the next level for a blend). And it skips
    // a good part of a statue's tets, or the test proves nothing.
    for (float distance : {2.8f, 8.0f}) {
        FurScene scene(make_uv_sphere(1.0f, 48, 24), {0.6f, 0.9f, distance});
        TextureContext ctx;
        ctx.thickness = 0.12f;
        scene.volume = make_texture("statue:res=128:depth=16", ctx);
        RenderSettings st = scene.settings;
        st.opaque = true;
        SetUpOnly r;
        Framebuffer fb;
        const FrameInput in{scene.shell, scene.volume, scene.camera, {}, st};
        r.render(in, fb);
        const auto cache = cpu::volume_cache(scene.volume);
        const int last = scene.volume.level_count() - 1;
        std::mt19937 rng(3);
        std::uniform_real_distribution<float> u(0.0f, 1.0f);
        size_t skipped = 0;
        for (uint32_t t = 0; t < scene.shell.tet_count(); ++t) {
            if (r.tet_may_hold_surface(in, t)) continue;
            ++skipped;
            const cpu::TetSetup ts =
                cpu::tet_setup(scene.shell, scene.camera, t,
                               glm::vec3(float(scene.volume.base().nx), float(scene.volume.base().ny),
                                         float(scene.volume.base().nz)));
            for (int k = 0; k < 200; ++k) {
                float b[4] = {u(rng), u(rng), u(rng), u(rng)};
                const float sum = b[0] + b[1] + b[2] + b[3];
                glm::vec3 p(0.0f), q(0.0f);
                for (int c = 0; c < 4; ++c)
                    p += b[c] / sum * scene.shell.vertex(t, c), q += b[c] / sum * scene.shell.uvw[t][c];
                const float lod = shading::segment_lod(
                    scene.camera.pixel_size(glm::length(p - scene.camera.eye)), ts.lod_scale, st.lod_bias,
                    scene.volume.finer_levels, st.mip_level, last, !st.blend_levels);
                for (int level : {int(lod), std::min(int(lod) + 1, last)}) {
                    const cpu::CpuLevel& l = cache->levels[size_t(level)];
                    ASSERT_LT(cpu::trilinear_alpha8(l, trilinear_cell(l, q)), 0.5f)
                        << "tet " << t << " level " << level << " at " << distance;
                }
            }
        }
        EXPECT_GT(skipped, scene.shell.tet_count() / 10) << distance;
    }
}

#if defined(MESO_SIMD8)
TEST(Render, PacketRaysAreThePixelSegmentsLaneByLane) {
    // packet_rays (8 pixels' segments through a tet in AVX2 lanes, each from its own origin in an
    // orthographic view) against pixel_segment on each lane: the same hits and ends, except lanes the
    // packet flags as missing by a hair (it hands those to the one-pixel march).
    ShellOptions o;
    o.thickness = 0.15f;
    const Shell shell = build_shell(make_uv_sphere(1.0f, 16, 8), o);
    for (const Camera& cam : {Camera::look_at({0.3f, 0.8f, 3.0f}, {0, 0, 0}, {0, 1, 0}, 50.0f, 64, 48),
                              Camera::orthographic({0.3f, 0.8f, 3.0f}, {0, 0, 0}, {0, 1, 0}, 2.5f, 64, 48)}) {
        auto sc = std::make_unique<cpu::TileScratch>();
        sc->ortho = cam.is_orthographic();
        size_t lanes_hit = 0;
        for (uint32_t t = 0; t < uint32_t(shell.tet_count()); t += 3) {
            const cpu::TetSetup ts = cpu::tet_setup(shell, cam, t, glm::vec3(32.0f));
            for (int y = 0; y < cam.height; y += 5)
                for (int x0 = 0; x0 + 8 <= cam.width; x0 += 8) {
                    for (int k = 0; k < 8; ++k) {
                        const glm::vec3 d = cam.ray_dir(x0 + k, y), off = cam.ray_origin(x0 + k, y) - cam.eye;
                        sc->dir_x[size_t(k)] = d.x, sc->dir_y[size_t(k)] = d.y, sc->dir_z[size_t(k)] = d.z;
                        sc->off_x[size_t(k)] = off.x, sc->off_y[size_t(k)] = off.y,
                        sc->off_z[size_t(k)] = off.z;
                        sc->t_limit[size_t(k)] = k == 5 ? 3.0f : INFINITY;  // one lane with a limit
                    }
                    const unsigned lanes = 0xffu & ~(1u << (x0 % 7));  // one lane off
                    const cpu::PacketRays r = cpu::packet_rays(ts, cam.eye, *sc, 0, lanes);
                    alignas(32) float t_in[8], t_out[8];
                    _mm256_store_ps(t_in, r.t_in), _mm256_store_ps(t_out, r.t_out);
                    for (int k = 0; k < 8; ++k) {
                        if (!((lanes >> k) & 1u)) {
                            ASSERT_EQ((r.hit >> k) & 1u, 0u);
                            continue;
                        }
                        if ((r.near_miss >> k) & 1u) continue;
                        float a, b;
                        const bool hit = cpu::pixel_segment(ts, *sc, size_t(k), a, b);
                        ASSERT_EQ((r.hit >> k) & 1u, hit ? 1u : 0u)
                            << "tet " << t << " pixel " << x0 + k << "," << y;
                        if (!hit) continue;
                        ++lanes_hit;
                        ASSERT_NEAR(t_in[k], a, 1e-5f * (1.0f + b));
                        ASSERT_NEAR(t_out[k], b, 1e-5f * (1.0f + b));
                        const glm::vec3 origin = r.origin.get(k);
                        EXPECT_NEAR(glm::distance(origin, cam.ray_origin(x0 + k, y)), 0.0f, 1e-5f);
                    }
                }
        }
        EXPECT_GT(lanes_hit, 500u);
    }
}
#endif

TEST(Render, RowSpansHoldEveryPixelWhoseRayMeetsTheTet) {
    // Against the exact ray test: every pixel whose ray meets a tet lies in its row's projected span, for
    // a sphere shell seen whole, close up and from inside the shell (corners behind the eye: no narrowing);
    // and the spans are narrower than the rectangles, or they narrow nothing.
    ShellOptions o;
    o.thickness = 0.15f;
    const Shell shell = build_shell(make_uv_sphere(1.0f, 16, 8), o);
    struct View {
        glm::vec3 eye, target;
    };
    for (const View& v : {View{{0.3f, 0.8f, 3.0f}, {0, 0, 0}}, View{{0.2f, 0.4f, 1.4f}, {0, 0.2f, 0}},
                          View{{0.0f, 0.0f, 1.07f}, {0.3f, 0.1f, 0.0f}}}) {
        const Camera cam = Camera::look_at(v.eye, v.target, {0, 1, 0}, 50.0f, 64, 48);
        size_t in_rect = 0, in_span = 0, hits = 0;
        for (uint32_t t = 0; t < uint32_t(shell.tet_count()); ++t) {
            const cpu::TetSetup ts = cpu::tet_setup(shell, cam, t, glm::vec3(32.0f));
            glm::vec3 p[4];
            for (int c = 0; c < 4; ++c) p[c] = shell.vertex(t, c);
            PixelRect r;
            if (!pixel_rect(cam, p, 4, r)) continue;
            for (int y = r.y0; y <= r.y1; ++y) {
                int x0 = r.x0, x1 = r.x1;
                const bool any = cpu::row_span(ts.hull, y, x0, x1);
                in_rect += size_t(r.x1 - r.x0 + 1);
                if (any) in_span += size_t(x1 - x0 + 1);
                for (int x = r.x0; x <= r.x1; ++x) {
                    float t_in, t_out;
                    if (!cpu::tet_segment(ts, cam.ray_dir(x, y), INFINITY, t_in, t_out)) continue;
                    ++hits;
                    ASSERT_TRUE(any && x >= x0 && x <= x1) << "tet " << t << " pixel " << x << "," << y;
                }
            }
        }
        EXPECT_GT(hits, 1000u);
        EXPECT_LT(in_span, in_rect);
        // The same for the base triangles (the base raster narrows its rows too), against glm's own
        // ray-triangle test.
        size_t base_hits = 0;
        for (const auto& tri : shell.base_triangles) {
            const glm::vec3 p[3] = {shell.vertices[tri[0]], shell.vertices[tri[1]], shell.vertices[tri[2]]};
            PixelRect r;
            if (!pixel_rect(cam, p, 3, r)) continue;
            float zmin, zmax;
            const cpu::ScreenHull hull = cpu::screen_hull(cam, p, 3, zmin, zmax);
            for (int y = r.y0; y <= r.y1; ++y) {
                int x0 = r.x0, x1 = r.x1;
                const bool any = cpu::row_span(hull, y, x0, x1);
                for (int x = r.x0; x <= r.x1; ++x) {
                    glm::vec2 bary;
                    float dist;
                    if (!glm::intersectRayTriangle(cam.eye, cam.ray_dir(x, y), p[0], p[1], p[2], bary,
                                                   dist) ||
                        dist <= 0.0f)
                        continue;
                    ++base_hits;
                    ASSERT_TRUE(any && x >= x0 && x <= x1) << "triangle pixel " << x << "," << y;
                }
            }
        }
        EXPECT_GT(base_hits, 500u);
    }
}

TEST(Render, TetsSurelyBehindARaysLimitAreMissedByIt) {
    // Against the exact ray test: where a pixel's limit depth (t_limit times dir . f) lies surely before
    // a tet's z_near, its ray meets the tet nowhere before the limit, with limits drawn around the
    // tet's own entries (the cases near the margin); and some segments are skipped so, or nothing is.
    ShellOptions o;
    o.thickness = 0.15f;
    const Shell shell = build_shell(make_uv_sphere(1.0f, 16, 8), o);
    std::mt19937 rng(9);
    std::uniform_real_distribution<float> near(0.9f, 1.1f);
    for (const glm::vec3 eye : {glm::vec3(0.3f, 0.8f, 3.0f), glm::vec3(0.0f, 0.0f, 1.07f)}) {
        const Camera cam = Camera::look_at(eye, {0.3f, 0.1f, 0.0f}, {0, 1, 0}, 50.0f, 64, 48);
        size_t skipped = 0;
        for (uint32_t t = 0; t < uint32_t(shell.tet_count()); ++t) {
            const cpu::TetSetup ts = cpu::tet_setup(shell, cam, t, glm::vec3(32.0f));
            for (int y = 0; y < cam.height; y += 2)
                for (int x = 0; x < cam.width; x += 2) {
                    const glm::vec3 d = cam.ray_dir(x, y);
                    float t_in, t_out;
                    const bool meets = cpu::tet_segment(ts, d, INFINITY, t_in, t_out);
                    // Limits just before and after the entry, and far ones.
                    for (const float limit :
                         {meets ? t_in * near(rng) : 2.0f, meets ? t_in * 0.9999f : 0.5f, 5.0f}) {
                        if (!cpu::surely_behind(limit * glm::dot(d, cam.f), ts.z_near)) continue;
                        ++skipped;
                        float a, b;
                        ASSERT_FALSE(cpu::tet_segment(ts, d, limit, a, b))
                            << "tet " << t << " pixel " << x << "," << y;
                    }
                }
        }
        EXPECT_GT(skipped, 1000u);
    }
}

TEST(Opaque, TheBaseSeenFromTheSideAwayFromTheShellShowsNoneOfIt) {
    // From inside an open tube (its shell outside), every ray meets the base's inner side before any
    // tet: an opaque medium filling the shell must change no pixel of the base-only image, for both
    // renderers, whatever the rounding where a tet's inner face lies on the base.
    ShellOptions o;
    o.thickness = 0.15f;
    const Shell shell = build_shell(make_cylinder(1.0f, 2.0f, 20, 3), o);
    TextureContext ctx;
    ctx.thickness = o.thickness;
    const Volume dense = make_texture("uniform:size=8:sigma=2000", ctx),
                 none = make_texture("uniform:size=8:sigma=0", ctx);
    RenderSettings st;
    st.opaque = true;
    st.unit_length = o.thickness / 8.0f;
    for (const glm::vec3 target : {glm::vec3(1.0f, 0.1f, 0.2f), glm::vec3(-0.3f, -0.2f, 1.0f)}) {
        const Camera cam = Camera::look_at({0.05f, 0.02f, -0.03f}, target, {0, 1, 0}, 60.0f, 64, 48);
        for (bool reference : {false, true}) {
            Framebuffer with, without;
            auto r = reference ? make_reference_renderer() : make_cpu_renderer();
            r->render({shell, dense, cam, {}, st}, with);
            r->render({shell, none, cam, {}, st}, without);
            size_t differ = 0;
            for (size_t i = 0; i < with.pixels.size(); ++i) differ += with.pixels[i] != without.pixels[i];
            EXPECT_EQ(differ, 0u) << (reference ? "reference" : "cpu");
        }
    }
}

TEST(Reference, MatchesBeerLambertOnTheSlab) {
    Slab slab(2.0);
    for (const Camera& cam : {slab_views()[0], slab_views()[2]}) {
        Framebuffer fb;
        make_reference_renderer()->render({slab.shell, slab.volume, cam, {}, unlit_settings(slab.h / 8, 10)},
                                          fb);
        EXPECT_GT(expect_beer_lambert(fb, cam, slab.h, slab.sigma), 1000u);
    }
}

TEST(Reference, OrthographicViewsConvergeToTheReferenceAndPacketsToThePerPixelMarch) {
    // Fur on a sphere and rocks on a torus (opaque) seen along parallel rays: the sorted renderer
    // against the exact per-pixel order, and its 8-lane packets (each lane from its own origin)
    // against one pixel at a time.
    for (const bool opaque : {false, true}) {
        FurScene scene(opaque ? make_torus(1.0f, 0.35f, 24, 12) : make_uv_sphere(1.0f, 24, 12),
                       {0.6f, 0.9f, 2.8f});
        scene.camera = Camera::orthographic({0.6f, 2.9f, 2.8f}, {0, 0, 0}, {0, 1, 0}, 2.6f, 80, 80);
        if (opaque) {
            TextureContext ctx;
            ctx.thickness = 0.12f;
            scene.volume = make_texture("rocks:res=64:depth=16:count=12", ctx);
            scene.settings.opaque = true;
        }
        scene.settings.lights.push_back(Light{Light::Type::Point, {2, 2, 2}, {3, 3, 3}, std::nullopt});
        const Framebuffer ref = scene.reference();
        EXPECT_GT(psnr(scene.cpu(64), ref), opaque ? 40.0 : 38.0) << (opaque ? "rocks" : "fur");
        Framebuffer lanes = scene.cpu(12);
        scene.settings.packets = false;
        Framebuffer single = scene.cpu(12);
        double sum2 = 0.0;
        size_t covered = 0;
        for (size_t i = 0; i < lanes.pixels.size(); ++i) {
            const glm::vec4 d = lanes.pixels[i] - single.pixels[i];
            sum2 += double(glm::dot(d, d));
            covered += single.pixels[i] != single.pixels[0];
        }
        // (Float rounding: the sanitizers' build measured 1.03e-5 semi-transparent, half of it one pixel
        // 4.5e-4 apart, since the colour bleeding and normal lengths of issue 12; a wrong lane is 1e-2.)
        EXPECT_LT(std::sqrt(sum2 / double(lanes.pixels.size())), opaque ? 1e-3 : 1.5e-5);
        EXPECT_GT(covered, 2000u);
    }
}

TEST(Reference, CpuRendererConvergesToTheReferenceAsSamplesGrow) {
    for (FurScene scene : {FurScene(make_uv_sphere(1.0f, 24, 12), {0.6f, 0.9f, 2.8f}),
                           FurScene(make_torus(1.0f, 0.35f, 24, 12), {0.4f, 2.2f, 2.4f})}) {
        const Framebuffer ref = scene.reference();
        const double p4 = psnr(scene.cpu(4), ref), p16 = psnr(scene.cpu(16), ref),
                     p64 = psnr(scene.cpu(64), ref);
        std::printf("psnr N=4 %.1f N=16 %.1f N=64 %.1f\n", p4, p16, p64);
        EXPECT_LT(p4, p16);
        EXPECT_LT(p16, p64);
        EXPECT_GT(p64, 40.0);
    }
}

TEST(Reference, ADensityFloorBringsLargeTetsToTheReference) {
    // Table 1's plane: 32 triangles under a tree texture, seen obliquely, so a ray crosses tens of voxels
    // in one tet and a fixed N steps over leaves; a floor of one sample per voxel does not.
    ShellOptions o;
    o.thickness = 0.3f;
    o.tiling = {2, 2};
    const Shell shell = build_shell(make_plane(2.0f, 4), o);
    TextureContext ctx;
    ctx.thickness = o.thickness;
    const Volume volume = make_texture("trees:res=64:depth=16:count=4", ctx);
    const Camera camera = Camera::look_at({1.5f, 0.9f, 1.9f}, {0, 0.05f, 0}, {0, 1, 0}, 40.0f, 96, 96);
    RenderSettings st;
    st.unit_length = o.thickness / 16;
    st.lights = {Light{}};
    st.samples = 6;
    VisibilitySorter sorter;
    const auto order = sorter.sort(shell, camera, SortMethod::Sxmpvo).back_to_front;
    Framebuffer ref, fixed, floored;
    make_reference_renderer(8.0f)->render({shell, volume, camera, {}, st}, ref);
    const RenderStats a = make_cpu_renderer()->render({shell, volume, camera, order, st}, fixed);
    st.min_samples_per_voxel = 1.0f;
    const RenderStats b = make_cpu_renderer()->render({shell, volume, camera, order, st}, floored);
    const double p_fixed = psnr(fixed, ref), p_floor = psnr(floored, ref);
    std::printf("psnr N=6 %.1f, N=6 with >= 1 sample per voxel %.1f (%.1fx the samples)\n", p_fixed, p_floor,
                double(b.samples) / double(a.samples));
    EXPECT_GT(b.samples, a.samples);
    EXPECT_GT(p_floor, p_fixed + 3.0);
}

TEST(Integration, SampleCountRulesKeepBeerLambert) {
    // The opacity correction makes a uniform medium's transmittance independent of the step: a segment
    // that takes ceil(max x its voxels) samples instead of N (down to one), or ceil(N T / T0) where the
    // pixel's transmittance T is below fewer_samples_below = T0 (1 here: every segment after a ray's
    // first), still gives exp(-sigma L), through the packets and one pixel at a time.
    Slab slab(2.0);
    for (const Camera& cam : slab_views())
        for (bool packets : {true, false})
            for (bool ceiling : {true, false}) {
                RenderSettings st = unlit_settings(slab.h / 8, 24);
                st.packets = packets;
                st.max_samples_per_voxel = ceiling ? 0.25f : 0.0f;
                st.fewer_samples_below = ceiling ? 0.0f : 1.0f;
                EXPECT_GT(
                    expect_beer_lambert(render(slab.shell, slab.volume, cam, st), cam, slab.h, slab.sigma),
                    1000u);
            }
}

TEST(Reference, ACeilingOnTheSampleDensitySpendsNOnLongSegments) {
    // The fur sphere: most of its segments are short (a voxel or two), where the paper's fixed N
    // oversamples, while the long ones want more than N. N = 20 with at most 2 samples a voxel takes
    // fewer samples than N = 10 and comes nearer the reference, well nearer: its samples go where the
    // segments are long.
    FurScene scene(make_uv_sphere(1.0f, 24, 12), {0.6f, 0.9f, 2.8f});
    const Framebuffer ref = scene.reference();
    const FurScene::Trial plain10 = scene.trial(10, ref), plain20 = scene.trial(20, ref);
    scene.settings.max_samples_per_voxel = 2.0f;
    const FurScene::Trial capped20 = scene.trial(20, ref);
    std::printf("psnr N=10 %.1f (%.2f M samples), N=20 %.1f (%.2f M), N=20 at most 2 a voxel %.1f (%.2f M)\n",
                plain10.psnr, double(plain10.samples) * 1e-6, plain20.psnr, double(plain20.samples) * 1e-6,
                capped20.psnr, double(capped20.samples) * 1e-6);
    EXPECT_LT(capped20.samples, plain10.samples);
    EXPECT_GT(capped20.psnr, plain10.psnr + 3.0);
    EXPECT_LT(capped20.psnr, plain20.psnr + 0.5);  // (a ceiling only takes samples away)
}

TEST(Reference, FewerSamplesWhereLittleIsLeftToSeeCostLittleOfTheImage) {
    // What a segment adds is weighed by the pixel's transmittance T as it enters, and so is its sampling
    // error: the fur sphere's segments entered at T < 1/4 taking ceil(N T / (1/4)) samples save a tenth
    // of the samples or more (14% here, 23% on the default 512x512 sphere) and stay within 0.3 dB of
    // the reference's distance with N everywhere, where N = 8 everywhere, a fifth fewer, loses 3 dB.
    FurScene scene(make_uv_sphere(1.0f, 24, 12), {0.6f, 0.9f, 2.8f});
    const Framebuffer ref = scene.reference();
    scene.settings.fewer_samples_below = 0.0f;
    const FurScene::Trial all10 = scene.trial(10, ref), all8 = scene.trial(8, ref);
    scene.settings.fewer_samples_below = 0.25f;
    const FurScene::Trial fewer10 = scene.trial(10, ref);
    std::printf("psnr N=10 %.2f (%.3f M samples), N=8 %.2f (%.3f M), N=10 fewer below T 1/4 %.2f (%.3f M)\n",
                all10.psnr, double(all10.samples) * 1e-6, all8.psnr, double(all8.samples) * 1e-6,
                fewer10.psnr, double(fewer10.samples) * 1e-6);
    EXPECT_LT(double(fewer10.samples), 0.9 * double(all10.samples));
    EXPECT_GT(fewer10.psnr, all10.psnr - 0.3);
    EXPECT_GT(fewer10.psnr, all8.psnr);
}

TEST(Reference, TakesItsOwnSampleCountsWhateverTheRenderSettingsSay) {
    // The exact reference samples by the voxels crossed: the settings' floor, ceiling and fewer samples
    // at low transmittance, which are the CPU renderer's, leave its image as it is, to the bit.
    FurScene scene(make_uv_sphere(1.0f, 24, 12), {0.6f, 0.9f, 2.8f});
    scene.settings.fewer_samples_below = 0.0f;
    const Framebuffer plain = scene.reference();
    scene.settings.max_samples_per_voxel = 1.0f;
    scene.settings.fewer_samples_below = 1.0f;
    const Framebuffer ruled = scene.reference();
    ASSERT_EQ(plain.pixels.size(), ruled.pixels.size());
    size_t differ = 0, covered = 0;
    for (size_t i = 0; i < plain.pixels.size(); ++i) {
        differ += plain.pixels[i] != ruled.pixels[i] ? 1 : 0;
        covered += plain.pixels[i].w > 0.0f ? 1 : 0;
    }
    EXPECT_EQ(differ, 0u);
    EXPECT_GT(covered, 1000u);
}

TEST(Reference, AWrongVisibilityOrderShowsAgainstTheReference) {
    FurScene scene(make_uv_sphere(1.0f, 24, 12), {0.6f, 0.9f, 2.8f});
    const Framebuffer ref = scene.reference();
    const double exact = psnr(scene.cpu(48, SortMethod::Sxmpvo), ref);
    const double centroid = psnr(scene.cpu(48, SortMethod::Centroid), ref);
    std::printf("psnr sxmpvo %.1f centroid %.1f\n", exact, centroid);
    EXPECT_GT(exact, centroid + 3.0);
}

TEST(Opaque, HitLiesOnTheHalfAlphaSurfaceWhateverTheSampleCount) {
    // Opaque below w = 0.5, empty above; red = w everywhere, so an unlit pixel's red is the w of its hit.
    ShellOptions o;
    o.thickness = 0.2f;
    Shell shell = build_shell(make_plane(2.0f, 4), o);
    Volume v = make_volume(4, 4, 8, "half");
    VolumeLevel& l = v.levels[0];
    for (int z = 0; z < 8; ++z)
        for (int y = 0; y < 4; ++y)
            for (int x = 0; x < 4; ++x)
                l.rgba[l.index(x, y, z)] = glm::vec4((float(z) + 0.5f) / 8.0f, 0, 0, z < 4 ? 1.0f : 0.0f);
    build_mip_pyramid(v);
    Camera cam = slab_views()[1];
    for (int samples : {3, 4, 7}) {
        RenderSettings st = unlit_settings(o.thickness / 8, samples);
        st.opaque = true;
        st.mip_level = 0;
        Framebuffer fb = render(shell, v, cam, st);
        size_t checked = 0;
        for (int y = 0; y < fb.height; ++y)
            for (int x = 0; x < fb.width; ++x) {
                glm::dvec3 d(cam.ray_dir(x, y)), e(cam.eye);
                glm::dvec3 a = e + ((0.1 - e.y) / d.y) * d;  // where the ray meets w = 0.5
                if (!(std::abs(a.x) < 0.9 && std::abs(a.z) < 0.9)) continue;
                EXPECT_NEAR(fb.at(x, y).x, 0.5f, 0.01f) << "N=" << samples << " pixel " << x << "," << y;
                ++checked;
            }
        EXPECT_GT(checked, 1000u);
    }
}

TEST(Emission, PureEmitterGivesRadianceTimesPathLengthAtAnyNAndLevel) {
    // No absorption, emission E per object unit: the pixel's colour is E times the path through the slab.
    const float h = 0.25f;
    ShellOptions o;
    o.thickness = h;
    Shell shell = build_shell(make_plane(2.0f, 4), o);
    TextureContext ctx;
    ctx.thickness = h;
    Volume v = make_texture("uniform:sigma=0:emission=0.8,0.4,0.2:size=8", ctx);
    ASSERT_TRUE(v.emissive());
    // The renderers read emission as RGB9_E5: what it keeps of E (within 1/512 of its largest channel,
    // GL's shared-exponent rule) is what the closed form integrates.
    const glm::vec3 E = unpack_rgb9e5(pack_rgb9e5({0.8f, 0.4f, 0.2f}));
    EXPECT_NEAR(E.x, 0.8f, 0.8f / 512.0f);
    EXPECT_NEAR(E.z, 0.2f, 0.8f / 512.0f);
    EXPECT_NE(E.x, 0.8f);  // (so that the renderers' 1e-4 below sees the stored value, not the spec's)
    Camera cam = slab_views()[2];
    for (int level : {-1, 0, 2}) {
        for (int samples : {3, 17}) {
            RenderSettings st = unlit_settings(h / 8, samples);
            st.mip_level = level;
            Framebuffer fb = render(shell, v, cam, st);
            size_t checked = 0;
            for (int y = 0; y < fb.height; ++y)
                for (int x = 0; x < fb.width; ++x) {
                    double length;
                    if (!slab_path(cam, x, y, h, length)) continue;
                    EXPECT_NEAR(fb.at(x, y).x, E.x * length, 1e-4) << "level " << level << " N " << samples;
                    EXPECT_NEAR(fb.at(x, y).z, E.z * length, 1e-4);
                    ++checked;
                }
            EXPECT_GT(checked, 1000u);
        }
    }
}

TEST(Render, VisibilityCyclesAreDrawnInExactPerPixelOrder) {
    // The three cyclically overlapping sticks of the visibility test, each opaque and of its own colour
    // (u picks a voxel of a 3x1x1 texture). No order is right for all pixels; with the cycle's tets
    // drawn per pixel in exact order, every pixel shows the colour of the stick its ray meets first.
    Shell s = test::cyclic_sticks();
    Volume v = make_volume(3, 1, 1, "sticks");
    const glm::vec3 colours[3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    for (int i = 0; i < 3; ++i) v.levels[0].rgba[size_t(i)] = glm::vec4(colours[i], 1.0f);
    build_mip_pyramid(v);
    Camera cam = Camera::look_at({0.1f, 0.05f, 8}, {0, 0, 0}, {0, 1, 0}, 30.0f, 96, 96);
    VisibilitySorter sorter;
    const VisibilityOrder& o = sorter.sort(s, cam, SortMethod::Sxmpvo);
    ASSERT_GT(o.stats.cycles, 0u);
    RenderSettings st = unlit_settings(1.0f, 4);
    st.mip_level = 0;
    auto wrong_pixels = [&](std::span<const uint32_t> exact) {
        Framebuffer fb;
        make_cpu_renderer()->render({s, v, cam, o.back_to_front, st, exact}, fb);
        size_t wrong = 0, checked = 0;
        for (int y = 0; y < fb.height; ++y)
            for (int x = 0; x < fb.width; ++x) {
                // The first stick along the ray, by exact double-precision intersection.
                const glm::dvec3 d(cam.ray_dir(x, y)), e(cam.eye);
                double best = INFINITY, first_length = 0;
                int first = -1;
                std::vector<std::pair<double, double>> segments;  // (t_in, t_out) per stick
                for (int t = 0; t < 3; ++t) {
                    double t_in, t_out;
                    exact_tet_segment(s.planes[size_t(t)], e, d, t_in, t_out);
                    segments.push_back({t_in, t_out});
                    if (t_out > t_in && t_in < best) best = t_in, first = t, first_length = t_out - t_in;
                }
                if (first < 0) continue;
                bool near_miss_in_front = false;
                for (int t = 0; t < 3; ++t)
                    if (t != first && segments[size_t(t)].first < best &&
                        segments[size_t(t)].second - segments[size_t(t)].first > -1e-3)
                        near_miss_in_front = true;
                ++checked;
                if (first_length < 1e-2) continue;  // the first stick only grazed: too close to call in float
                if (near_miss_in_front) continue;   // a ray grazing another stick first: too close to call
                wrong += glm::length(glm::vec3(fb.at(x, y)) - colours[first]) > 0.05f;
            }
        EXPECT_GT(checked, 500u);
        return wrong;
    };
    EXPECT_GT(wrong_pixels({}), 0u);                  // the cycle shows without the fallback...
    EXPECT_EQ(wrong_pixels(o.stats.cycle_tets), 0u);  // ...and never with it
}

TEST(Shading, OpacityCorrectionMatchesThePowerLawOneAndEightAtATime) {
    // a = 1 - (1 - a_t)^e against std::pow, over alphas from empty to opaque and exponents of thin and
    // long steps; the 8-lane version (the semi-transparent renderer's) against the scalar one.
    for (float e : {0.01f, 0.3f, 1.0f, 2.5f, 40.0f}) {
        float at[8], out[8];
        for (int k = 0; k <= 1000; k += 8) {
            for (int j = 0; j < 8; ++j)
                at[j] = std::min(1.0f, float(k + j) / 1000.0f) * (j == 7 ? 0.0f : 1.0f);
            shading::corrected_opacity8(at, e, out);
            for (int j = 0; j < 8; ++j) {
                const double exact = 1.0 - std::pow(1.0 - double(at[j]), double(e));
                EXPECT_NEAR(shading::corrected_opacity(at[j], e), exact, 2e-6) << at[j] << " " << e;
                EXPECT_NEAR(out[j], shading::corrected_opacity(at[j], e), 1e-6) << at[j] << " " << e;
            }
        }
    }
}
