// Render passes (render_frame_passes) against closed forms of a uniform slab over a plane (the depth
// where the opacity passes 1/2, the exact hit on the plane, its normal) and against a render without the
// base (the shell-alone layers); and through the command, the EXR's channels as OpenEXR reads them.
#include <ImfChannelList.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <string>

#include "meso/render.h"
#include "meso/scene.h"
#include "meso/visibility.h"
#include "slab.h"
#include "test_util.h"

using namespace meso;

namespace {

SceneDescription slab_scene(double sigma) {
    SceneDescription d;
    d.mesh = "plane:size=2:cells=4";
    d.texture = "uniform:color=1,1,1:size=8:sigma=" + std::to_string(sigma);
    d.thickness = 0.25f;
    d.tiling = glm::vec2(1.0f);
    d.view.width = 80, d.view.height = 64;
    d.view.eye = glm::vec3(0.9f, 2.6f, 1.7f);
    d.view.target = glm::vec3(0.05f, 0.0f, -0.03f);
    return d;
}

}  // namespace

TEST(RenderPasses, DepthIsWhereTheOpacityPassesOneHalfElseTheExactHitOnThePlane) {
    // sigma 8: the accumulated opacity 1 - exp(-sigma s) passes 1/2 at s = ln 2 / 8 into the slab,
    // before the base on every ray; sigma 1: never, so the depth is the ray's exact hit on the plane.
    VisibilitySorter sorter;
    auto renderer = make_cpu_renderer();
    for (const double sigma : {8.0, 1.0}) {
        const Scene sc = build_scene(slab_scene(sigma));
        Framebuffer fb;
        RenderPasses p;
        render_frame_passes(sc, sc.settings, sorter, *renderer, fb, p);
        ASSERT_EQ(p.depth.size(), fb.pixels.size());
        const Camera& cam = sc.camera;
        const float h = sc.shell_options.thickness;
        size_t checked = 0;
        for (int y = 0; y < cam.height; ++y)
            for (int x = 0; x < cam.width; ++x) {
                double length;
                if (!test::slab_path(cam, x, y, h, length)) continue;
                const glm::dvec3 d(cam.ray_dir(x, y)), e(cam.ray_origin(x, y));
                const double t_top = (h - e.y) / d.y, t_base = -e.y / d.y;
                const double s_half = std::log(2.0) / sigma;
                const bool inside = s_half < length;
                const double t = inside ? t_top + s_half * (t_base - t_top) / length : t_base;
                const double want = t * glm::dot(d, glm::dvec3(cam.f));
                const size_t i = size_t(y) * size_t(cam.width) + size_t(x);
                // (The march's samples are h / N apart along the slab: the crossing is found between two.)
                EXPECT_NEAR(p.depth[i], want, inside ? 0.5 * h / 10.0 * length / h + 1e-3 : 1e-4 * want)
                    << sigma << " pixel " << x << "," << y;
                EXPECT_NEAR(p.opacity[i], 1.0f, 1e-6f);  // (the base is under every such ray)
                if (!inside && x > 0 && y > 0 && x + 1 < cam.width && y + 1 < cam.height) {
                    EXPECT_NEAR(glm::length(p.normal[i] - glm::vec3(0, 1, 0)), 0.0f, 2e-3f) << x << "," << y;
                }
                ++checked;
            }
        EXPECT_GT(checked, 1000u) << sigma;
    }
}

TEST(RenderPasses, TheShellAloneIsTheRenderWithoutTheBase) {
    VisibilitySorter sorter;
    auto renderer = make_cpu_renderer();
    SceneDescription d = slab_scene(6.0);
    d.texture = "fur:res=32:depth=16";
    // (Fewer samples at low transmittance: a pixel that goes through a packet in one render and one by
    // one in the other, as the base's clipping moves, may round its T across a step of the sample
    // count, which moves it by more than the float rounding this test asks for.)
    d.render.fewer_samples_below = 0.0f;
    const Scene sc = build_scene(d);
    Framebuffer fb, bare;
    RenderPasses p;
    render_frame_passes(sc, sc.settings, sorter, *renderer, fb, p);
    RenderSettings no_base = sc.settings;
    no_base.draw_base = false;
    no_base.background = glm::vec4(0.0f);
    render_frame(sc, no_base, sorter, *renderer, bare);
    float worst = 0.0f;
    double covered = 0.0;
    for (size_t i = 0; i < bare.pixels.size(); ++i) {
        worst = std::max(worst, glm::length(p.shell[i] - bare.pixels[i]));
        covered += p.shell[i].w;
    }
    EXPECT_LT(worst, 1e-4f);
    EXPECT_GT(covered, 100.0);  // (fur was drawn)
    // The frame is the shell over the base, then the background.
    for (size_t i = 0; i < fb.pixels.size(); ++i) EXPECT_GE(p.opacity[i] + 1e-6f, p.shell[i].w);
    // spp 4: the layers averaged as the pixels are (the render without the base at 4 spp alike).
    RenderSettings fine = sc.settings;
    fine.spp = 4;
    render_frame_passes(sc, fine, sorter, *renderer, fb, p);
    no_base.spp = 4;
    render_frame(sc, no_base, sorter, *renderer, bare);
    worst = 0.0f;
    for (size_t i = 0; i < bare.pixels.size(); ++i)
        worst = std::max(worst, glm::length(p.shell[i] - bare.pixels[i]));
    EXPECT_LT(worst, 1e-4f);
}

TEST(RenderPasses, TheCommandWritesThemAsEXRChannels) {
    test::TempDir dir;
    const std::string out = dir / "p.exr";
    const std::string cmd = std::string(MESO_EXE) +
                            " render --mesh plane:size=2:cells=4 --texture fur:res=16:depth=8 --width 48 "
                            "--height 40 --passes -o " +
                            out + " > " + (dir / "log") + " 2>&1";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << test::slurp(dir / "log");
    Imf::InputFile file(out.c_str());
    std::set<std::string> names;
    for (auto c = file.header().channels().begin(); c != file.header().channels().end(); ++c)
        names.insert(c.name());
    EXPECT_EQ(names, (std::set<std::string>{"R", "G", "B", "A", "Z", "N.X", "N.Y", "N.Z", "opacity.A",
                                            "shell.R", "shell.G", "shell.B", "shell.A"}));
    // Refused: passes in a PNG; nothing written.
    const std::string bads[] = {" --passes -o " + (dir / "p.png")};
    for (const std::string& bad : bads) {
        const std::string c = std::string(MESO_EXE) +
                              " render --mesh plane:size=2:cells=4 --width 16 --height 16" + bad + " > " +
                              (dir / "log") + " 2>&1";
        EXPECT_NE(std::system(c.c_str()), 0) << bad;
        EXPECT_NE(test::slurp(dir / "log").find("--passes"), std::string::npos) << test::slurp(dir / "log");
    }
    EXPECT_FALSE(std::filesystem::exists(dir / "p.png"));
}
