// The mip filter against the truth it stands for: scenes seen minified, rendered from their filtered
// levels, against a supersampled reference of level 0 that the test renders (issue 12's bound, at a
// small size), and the shading of spread normals against its limits.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "meso/image.h"
#include "meso/scene.h"
#include "meso/shading_math.h"

using namespace meso;

namespace {

struct Errors {
    double psnr = 0, low = 0;  // PSNR, and PSNR after a 4x4 box filter (bias, not noise)
};

// `file` from (7, 5, 8) times `distance`, 128x128 (as minified as 256x256 from twice as far), over a
// clear background.
class Minified {
  public:
    Minified(const std::string& file, float distance) {
        SceneDescription d;
        read_scene_file(std::string(MESO_SCENES_DIR) + "/" + file, d);
        d.view.width = d.view.height = 128;
        d.view.target = glm::vec3(0.0f);
        d.view.eye = distance * glm::vec3(7.0f, 5.0f, 8.0f);
        d.render.background = glm::vec4(0.0f);
        scene_ = build_scene(d);
        // Every render gets the maps a 128x128 frame gets, so that only the texture's levels differ.
        scene_.settings.shadows.resolution = shadow_map_resolution(scene_.settings.shadows, 128);
        RenderSettings ref = scene_.settings;
        ref.mip_level = 0, ref.spp = 16, ref.min_samples_per_voxel = 2.0f;
        reference_ = render(ref, MipFilter::Matched);
        rect_ = covered_rect(reference_);
    }
    Errors errors(MipFilter filter, int mip_level) {
        RenderSettings s = scene_.settings;
        s.mip_level = mip_level;
        const Framebuffer img = render(s, filter);
        const ImageRect low{rect_.x0 / 4, rect_.y0 / 4, (rect_.x1 + 3) / 4, (rect_.y1 + 3) / 4};
        return {psnr_in(img, reference_, rect_),
                psnr_in(box_downsample(img, 4), box_downsample(reference_, 4), low)};
    }
    ImageRect rect() const { return rect_; }

  private:
    Framebuffer render(const RenderSettings& settings, MipFilter filter) {
        if (scene_.volume.filter != filter) {
            scene_.volume.filter = filter;
            build_mip_pyramid(scene_.volume);
        }
        Framebuffer fb;
        render_frame(scene_, settings, sorter_, *renderer_, fb);
        return fb;
    }
    Scene scene_;
    VisibilitySorter sorter_;
    std::unique_ptr<Renderer> renderer_ = make_cpu_renderer();
    Framebuffer reference_;
    ImageRect rect_;
};

void expect_the_bound(const std::string& file) {
    Minified m(file, 1.0f);
    ASSERT_FALSE(m.rect().empty());
    ASSERT_GT((m.rect().x1 - m.rect().x0) * (m.rect().y1 - m.rect().y0), 400);
    const Errors matched = m.errors(MipFilter::Matched, -1), level0 = m.errors(MipFilter::Matched, 0),
                 paper = m.errors(MipFilter::Paper, -1);
    std::printf("%s: matched %.1f / %.1f dB, level 0 %.1f / %.1f, paper %.1f / %.1f\n", file.c_str(),
                matched.psnr, matched.low, level0.psnr, level0.low, paper.psnr, paper.low);
    // Less noise than point sampling level 0, and no more bias than its residual noise.
    EXPECT_GE(matched.psnr, level0.psnr + 2.0);
    EXPECT_GE(matched.low, level0.low - 1.0);
    // The paper's filter brightens these (averaged strands hide the gaps between them).
    EXPECT_LT(paper.psnr, matched.psnr - 3.0);
}

}  // namespace

TEST(Filter, MinifiedFurApproachesTheSupersampledImage) {
    expect_the_bound("fig1-fur.json");
}

TEST(Filter, MinifiedCreaseApproachesTheSupersampledImage) {
    expect_the_bound("fig5-crease.json");
}

TEST(Filter, MinifiedSmoothMatterKeepsLevel0sLowFrequencies) {
    // The ellipsoids in their medium: level 0 barely aliases there, so the matched filter must not blur
    // them (their pyramid's bottom levels are smooth: read finer, smooth_levels). Before that rule its
    // low-frequency PSNR was 5.7 dB below level 0's at this distance.
    Minified m("fig1-ellipsoids.json", 1.0f);
    ASSERT_FALSE(m.rect().empty());
    const Errors matched = m.errors(MipFilter::Matched, -1), level0 = m.errors(MipFilter::Matched, 0);
    std::printf("ellipsoids: matched %.1f / %.1f dB, level 0 %.1f / %.1f\n", matched.psnr, matched.low,
                level0.psnr, level0.low);
    EXPECT_GE(matched.psnr, level0.psnr - 0.1);
    EXPECT_GE(matched.low, level0.low - 1.0);
}

TEST(Filter, SpreadNormalsAreLitAsTheMeanOfTheirLambertTerms) {
    // One normal: Lambert's max(0, n . l), and nothing beyond the horizon.
    for (float m_l : {-1.0f, -0.3f, 0.0f, 0.4f, 1.0f})
        EXPECT_NEAR(shading::spread_diffuse(m_l, 1.0f), std::max(m_l, 0.0f), 1e-6f) << m_l;
    // Normals spread evenly over the sphere: the mean of max(0, cos) over it, 1/4.
    EXPECT_NEAR(shading::spread_diffuse(0.0f, 0.0f), 0.25f, 1e-6f);
    // Normals spread evenly over a cone of half-angle c about the light (mean length (1 + cos c) / 2,
    // all lit, so their mean Lambert term is their mean cosine, which is that length): within 5% up to
    // 57 degrees (the error docs/design-notes.md states).
    for (float c : {0.3f, 0.6f, 1.0f}) {
        const float r = 0.5f * (1.0f + std::cos(c));
        EXPECT_NEAR(shading::spread_diffuse(r, r), r, 0.05f * r) << c;
    }
    // More spread, more light beyond the mean's horizon, less towards it: never negative.
    float last = 0.0f;
    for (float r = 1.0f; r >= 0.0f; r -= 0.125f) {
        const float behind = shading::spread_diffuse(-0.2f * r, r);
        EXPECT_GE(behind, last - 1e-6f);
        EXPECT_GE(behind, 0.0f);
        last = behind;
    }
}
