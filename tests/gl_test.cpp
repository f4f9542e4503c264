// The OpenGL renderer against its oracles: the CPU renderer (every mode, through the library and the
// command), Beer-Lambert through a uniform slab, and the std430/std140 layouts the shaders read.
// Skipped, with the reason, only where no OpenGL 4.5 context can be had; with MESO_REQUIRE_GL set (the
// README's test command sets it: its set-up installs Mesa's llvmpipe) that is a failure instead.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <memory>
#include <string>

#include "checker.h"
#include "meso/error.h"
#include "meso/image.h"
#include "meso/render.h"
#include "meso/scene.h"
#include "meso/visibility.h"
#include "render/gl/gl_layout.h"
#include "render/gl/gl_renderer.h"
#include "slab.h"
#include "test_util.h"

using namespace meso;

namespace {

// The GL renderer, or null with `why` set where no context can be had.
std::unique_ptr<Renderer> gl_renderer(std::string& why) {
    try {
        return make_gl_renderer();
    } catch (const Error& e) {
        why = e.what();
        if (std::getenv("MESO_REQUIRE_GL")) ADD_FAILURE() << "MESO_REQUIRE_GL is set and: " << why;
        return nullptr;
    }
}
#define GL_OR_SKIP(r)                \
    std::string why_no_gl;           \
    auto r = gl_renderer(why_no_gl); \
    if (!r) GTEST_SKIP() << "no OpenGL: " << why_no_gl

// A scene of scenes/ at w x h (posed at `time` where it is animated), by both renderers: PSNR.
double gl_against_cpu(Renderer& gl, const std::string& name, int size, float time = -1.0f,
                      bool* shadowed = nullptr) {
    SceneDescription d;
    read_scene_file(std::string(MESO_SCENES_DIR) + "/" + name + ".json", d);
    d.view.width = d.view.height = size;
    Scene sc = build_scene(d);
    if (time >= 0.0f) pose_scene(sc, time);
    VisibilitySorter sorter;
    Framebuffer cpu, gpu;
    const FrameResult a = render_frame(sc, sorter, *make_cpu_renderer(), cpu);
    const FrameResult b = render_frame(sc, sorter, gl, gpu);
    if (shadowed) *shadowed = a.shadow_maps > 0 && b.shadow_maps > 0;
    EXPECT_EQ(cpu.width, gpu.width);
    // Not the empty image: the scene is in view.
    double mean = 0.0;
    for (const glm::vec4& p : gpu.pixels) mean += p.w;
    EXPECT_GT(mean / double(gpu.pixels.size()), 0.05) << name;
    return compare_images(cpu, gpu).psnr;
}

}  // namespace

TEST(GlLayout, EveryBlockMemberIsWhereTheShadersReadIt) {
    GL_OR_SKIP(gl);
    size_t checked = 0;
    auto check = [&](const auto& members) {
        for (const gl::LayoutMember& m : members) {
            EXPECT_EQ(gl::reported_offset(*gl, m.name), long(m.offset)) << m.name;
            ++checked;
        }
    };
    check(gl::kFrameMembers);
    check(gl::kShadeMembers);
    check(gl::kShadowMembers);
    EXPECT_EQ(gl::reported_offset(*gl, "frame.no_such_member"), -1);  // (the test can fail)
    EXPECT_GE(checked, 30u);
}

TEST(GlRender, UniformSlabMatchesBeerLambert) {
    GL_OR_SKIP(gl);
    test::Slab slab(2.0);
    VisibilitySorter sorter;
    for (const Camera& persp : test::slab_views())
        for (const Camera& cam :
             {persp, Camera::orthographic(persp.eye, persp.target, persp.up, 2.6f, 96, 80)}) {
            const VisibilityOrder& o = sorter.sort(slab.shell, cam, SortMethod::Sxmpvo);
            Framebuffer fb;
            gl->render({slab.shell, slab.volume, cam, o.back_to_front, test::unlit_settings(slab.h / 8, 10)},
                       fb);
            EXPECT_GT(test::expect_beer_lambert(fb, cam, slab.h, slab.sigma), 400u);
        }
    // At every mip level: each level's opacity corrected with its own unit length.
    const Camera cam = test::slab_views()[1];
    const VisibilityOrder& o = sorter.sort(slab.shell, cam, SortMethod::Sxmpvo);
    for (int level = 0; level < slab.volume.level_count(); ++level) {
        RenderSettings st = test::unlit_settings(slab.h / 8, 10);
        st.mip_level = level;
        Framebuffer fb;
        gl->render({slab.shell, slab.volume, cam, o.back_to_front, st}, fb);
        EXPECT_GT(test::expect_beer_lambert(fb, cam, slab.h, slab.sigma), 1000u) << "level " << level;
    }
}

TEST(GlRender, MatchesTheCpuRendererOnFurWithItsShadows) {
    GL_OR_SKIP(gl);
    bool shadowed = false;
    EXPECT_GE(gl_against_cpu(*gl, "fig1-fur", 128, -1.0f, &shadowed), 40.0);
    EXPECT_TRUE(shadowed);  // transmittance maps, read by the shaders
}

TEST(GlRender, MatchesTheCpuRendererOnCloudsOverTheEarth) {
    GL_OR_SKIP(gl);
    EXPECT_GE(gl_against_cpu(*gl, "fig1-clouds", 128), 40.0);
}

TEST(GlRender, MatchesTheCpuRendererOnTheUniformMediumAndTheGlow) {
    GL_OR_SKIP(gl);
    EXPECT_GE(gl_against_cpu(*gl, "fig1-green", 128), 40.0);
    EXPECT_GE(gl_against_cpu(*gl, "glow-sphere", 128), 40.0);
}

TEST(GlRender, MatchesTheCpuRendererOnOpaqueRocksAndStatues) {
    GL_OR_SKIP(gl);
    EXPECT_GE(gl_against_cpu(*gl, "table1-tube-rocks", 128), 40.0);
    EXPECT_GE(gl_against_cpu(*gl, "table1-vase-statue", 128), 40.0);
}

TEST(GlRender, MatchesTheCpuRendererOnAnAnimatedFrame) {
    GL_OR_SKIP(gl);
    EXPECT_GE(gl_against_cpu(*gl, "anim-tube-wave", 128, 0.7f), 40.0);
    EXPECT_GE(gl_against_cpu(*gl, "anim-clouds-earth", 128, 1.3f), 40.0);
}

TEST(GlRender, TakesTheSampleDensitysCeilingAsTheCpuRendererDoes) {
    // A ceiling of half a sample a voxel on Figure 1's fur: far fewer samples on its short segments, an
    // image that moves (against the CPU renderer without it); the GL renderer's stays with the CPU's.
    GL_OR_SKIP(gl);
    SceneDescription d;
    read_scene_file(std::string(MESO_SCENES_DIR) + "/fig1-fur.json", d);
    d.view.width = d.view.height = 128;
    d.render.shadows.mode = ShadowMode::None;
    Scene sc = build_scene(d);
    VisibilitySorter sorter;
    Framebuffer cpu_plain, cpu, gpu;
    render_frame(sc, sorter, *make_cpu_renderer(), cpu_plain);
    sc.settings.max_samples_per_voxel = 0.5f;
    render_frame(sc, sorter, *make_cpu_renderer(), cpu);
    render_frame(sc, sorter, *gl, gpu);
    const double moved = compare_images(cpu_plain, cpu).psnr, matched = compare_images(cpu, gpu).psnr;
    std::printf("ceiling 0.5: CPU against CPU without it %.1f dB, GL against CPU %.1f dB\n", moved, matched);
    EXPECT_GE(matched, 40.0);
    EXPECT_GT(matched, moved + 5.0);
}

TEST(GlRender, RefusesWhatTheCpuRendererRefuses) {
    GL_OR_SKIP(gl);
    test::Slab slab(2.0);
    const Camera cam = test::slab_views()[0];
    Framebuffer fb;
    RenderSettings st = test::unlit_settings(0.0f, 10);  // L0 not positive
    EXPECT_THROW(gl->render({slab.shell, slab.volume, cam, {}, st}, fb), Error);
    st.unit_length = 0.1f;
    const std::vector<uint32_t> short_order(3, 0);
    EXPECT_THROW(gl->render({slab.shell, slab.volume, cam, short_order, st}, fb), Error);  // wrong size
}

TEST(GlShadows, LightPassesMakeTheCpuRenderersMaps) {
    // The maps themselves, texel by texel: opaque stops (the base, an opaque texture's surface, depth
    // mode's threshold in a medium) and transmittance layers, against the CPU renderer's light passes.
    GL_OR_SKIP(gl);
    for (const char* name : {"fig1-fur", "table1-tube-rocks"})
        for (const ShadowMode mode : {ShadowMode::Depth, ShadowMode::Transmittance}) {
            SceneDescription d;
            read_scene_file(std::string(MESO_SCENES_DIR) + "/" + name + ".json", d);
            d.view.width = d.view.height = 96;
            d.render.shadows.mode = mode;
            // (The OpenGL renderer takes N samples everywhere, as its blending shows a fragment nothing of
            // the pixel's transmittance; the layers hold optical depth, whose error the CPU renderer's
            // fewer samples at low transmittance do not weigh by it as the visibility exp(-tau) does.)
            d.render.fewer_samples_below = 0.0f;
            const Scene sc = build_scene(d);
            if (sc.settings.opaque && mode == ShadowMode::Transmittance) continue;
            VisibilitySorter sorter;
            const FrameInput f{sc.shell, sc.volume, sc.camera, {}, sc.settings, {}, sc.objects, {}};
            const std::vector<ShadowMap> a = render_shadow_maps(f, 96, *make_cpu_renderer(), sorter),
                                         b = render_shadow_maps(f, 96, *gl, sorter);
            ASSERT_EQ(a.size(), b.size());
            ASSERT_FALSE(a.empty());
            const ShadowView &x = a[0].views[0], &y = b[0].views[0];
            ASSERT_EQ(x.texels.size(), y.texels.size());
            EXPECT_EQ(x.layers, y.layers);
            size_t stops = 0, same_stops = 0, media = 0, same_media = 0;
            double layer_error = 0.0;
            for (size_t k = 0; k < x.texels.size(); ++k) {
                const ShadowTexel &p = x.texels[k], &q = y.texels[k];
                if (std::isfinite(p.opaque) || std::isfinite(q.opaque)) {
                    ++stops;
                    same_stops += std::abs(p.opaque - q.opaque) <= 1e-3f * std::abs(p.opaque) ? 1 : 0;
                }
                if (p.record >= 0 || q.record >= 0) {
                    ++media;
                    if (p.record < 0 || q.record < 0) continue;
                    ++same_media;
                    for (int l = 0; l < x.layers; ++l)
                        layer_error +=
                            std::abs(x.layer_data[size_t(p.record + l)] - y.layer_data[size_t(q.record + l)]);
                }
            }
            EXPECT_GT(stops, 1000u) << name;
            EXPECT_GE(double(same_stops), 0.99 * double(stops)) << name << " " << to_string(mode);
            if (mode == ShadowMode::Transmittance) {
                EXPECT_GT(media, 1000u) << name;
                EXPECT_GE(double(same_media), 0.99 * double(media)) << name;
                // Optical depth: the CPU's march stops a pixel at opacity 0.999 (tau 6.9), the GL's a
                // segment, which moves the layers of the densest texels a little.
                EXPECT_LT(layer_error / double(same_media * size_t(x.layers)), 0.03) << name;
            }
        }
}

TEST(GlRender, MatchesTheCpuRendererFromInsideTheShell) {
    // The eye in the fur (a viewer zoomed in): on the sphere's pole, on the planes of tets around it,
    // and off the axis. (Drawing the faces rays enter by lost the tets whose entry face passes through
    // the eye: 31 dB here.)
    GL_OR_SKIP(gl);
    for (const glm::vec3 eye : {glm::vec3(0.0f, 0.0f, 1.05f), glm::vec3(0.3f, 0.2f, 0.95f)}) {
        SceneDescription d;
        d.view.width = d.view.height = 96;
        d.view.eye = eye;
        d.view.target = glm::vec3(0.0f);
        d.render.shadows.mode = ShadowMode::None;
        const Scene sc = build_scene(d);
        VisibilitySorter sorter;
        Framebuffer cpu, gpu;
        render_frame(sc, sorter, *make_cpu_renderer(), cpu);
        render_frame(sc, sorter, *gl, gpu);
        EXPECT_GE(compare_images(cpu, gpu).psnr, 40.0) << eye.x << "," << eye.y << "," << eye.z;
    }
}

TEST(GlRender, VisibilityCyclesAreDrawnInExactPerPixelOrder) {
    // The three cyclically overlapping sticks (test_util.h), each opaque and of its own colour: with the
    // cycle's tets (SortStats::cycle_tets) the GL image is the CPU renderer's exact one; without, the
    // cycle shows.
    GL_OR_SKIP(gl);
    Shell s = test::cyclic_sticks();
    Volume v = make_volume(3, 1, 1, "sticks");
    for (int i = 0; i < 3; ++i)
        v.levels[0].rgba[size_t(i)] = glm::vec4(glm::vec3(i == 0, i == 1, i == 2), 1.0f);
    build_mip_pyramid(v);
    const Camera cam = Camera::look_at({0.1f, 0.05f, 8}, {0, 0, 0}, {0, 1, 0}, 30.0f, 96, 96);
    VisibilitySorter sorter;
    const VisibilityOrder& o = sorter.sort(s, cam, SortMethod::Sxmpvo);
    ASSERT_GT(o.stats.cycles, 0u);
    RenderSettings st = test::unlit_settings(1.0f, 4);
    st.mip_level = 0;
    Framebuffer cpu, exact, plain;
    make_cpu_renderer()->render({s, v, cam, o.back_to_front, st, o.stats.cycle_tets}, cpu);
    gl->render({s, v, cam, o.back_to_front, st, o.stats.cycle_tets}, exact);
    gl->render({s, v, cam, o.back_to_front, st}, plain);
    EXPECT_GE(compare_images(cpu, exact).psnr, 40.0);
    EXPECT_LT(compare_images(cpu, plain).psnr, 30.0);  // (the test can fail)
}

TEST(GlRender, ItsPassesAreTheCpuRenderers) {
    // Depth (each renderer's own depth-mode light pass from the camera), normal, opacity and the shell
    // alone, on fur over a sphere with its shadows, against the CPU renderer's.
    GL_OR_SKIP(gl);
    SceneDescription d;
    read_scene_file(std::string(MESO_SCENES_DIR) + "/fig1-fur.json", d);
    d.view.width = d.view.height = 96;
    const Scene sc = build_scene(d);
    VisibilitySorter sorter;
    Framebuffer a, b;
    RenderPasses pa, pb;
    render_frame_passes(sc, sc.settings, sorter, *make_cpu_renderer(), a, pa);
    render_frame_passes(sc, sc.settings, sorter, *gl, b, pb);
    Framebuffer sa, sb;
    sa.resize(96, 96), sb.resize(96, 96);
    sa.pixels = pa.shell, sb.pixels = pb.shell;
    EXPECT_GE(compare_images(sa, sb).psnr, 40.0);
    size_t same_depth = 0, both = 0;
    for (size_t i = 0; i < pa.depth.size(); ++i) {
        EXPECT_NEAR(pa.opacity[i], pb.opacity[i], 0.02f) << i;
        if (!std::isfinite(pa.depth[i]) || !std::isfinite(pb.depth[i])) continue;
        ++both;
        same_depth += std::abs(pa.depth[i] - pb.depth[i]) < 0.01f * pa.depth[i];
    }
    EXPECT_GT(both, 2000u);
    EXPECT_GE(double(same_depth), 0.97 * double(both));  // (a crossing between two samples may differ)
}

TEST(GlRender, AMinifiedImageIsReadAtThePixelsFootprint) {
    // Surfaces.AMinifiedImageIsReadAtThePixelsFootprint through OpenGL: a checkerboard of single
    // texels, 768 x 768, on a 2 x 2 plane seen from above at some 9.6 texels a pixel, reads its mean
    // (half the lit white; the pyramid's coarser levels are 1/2 exactly) where the footprint comes from
    // the fragments' derivatives; forced to level 0 it aliases.
    GL_OR_SKIP(gl);
    test::TempDir dir;
    test::write_texel_checker(dir / "checker.exr", 768);
    SceneDescription d = test::plane_from_above("uniform:sigma=0", 0.1f);
    d.render.shadows.mode = ShadowMode::None;
    const test::CheckerRenders c =
        test::checker_renders(d, dir / "checker.exr", [&](const SceneDescription& s) {
            Scene sc = build_scene(s);
            VisibilitySorter sorter;
            Framebuffer fb;
            render_frame(sc, sorter, *gl, fb);
            return fb;
        });
    const Framebuffer &fb = c.filtered, &aliased = c.aliased, &white = c.white;
    double err = 0.0, err0 = 0.0;
    int n = 0;
    for (int y = 12; y < 84; ++y)
        for (int x = 12; x < 84; ++x) {  // the plane's middle, |x|, |z| < 0.9
            const float half = 0.5f * white.at(x, y).x;
            EXPECT_NEAR(fb.at(x, y).x, half, 2e-3f) << x << "," << y;
            err += std::abs(fb.at(x, y).x - half), err0 += std::abs(aliased.at(x, y).x - half), ++n;
        }
    EXPECT_GT(err0 / n, 20.0 * err / n);
    EXPECT_GT(err0 / n, 0.05);
}
