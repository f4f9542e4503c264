// Shadows, other objects and animation, against independent oracles: Beer-Lambert through a slab, the
// projected area of an occluder, the silhouette of an object in front of a shell, the shadowless image
// where nothing occludes, and the same frame reached by two paths.
#include <gtest/gtest.h>

#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>

#include <cmath>
#include <filesystem>
#include <memory>
#include <random>

#include "checker.h"
#include "meso/error.h"
#include "meso/image.h"
#include "meso/scene.h"
#include "meso/shading_math.h"
#include "test_util.h"

namespace meso {
namespace {

Framebuffer render(const SceneDescription& d, FrameResult* result = nullptr) {
    Scene sc = build_scene(d);
    VisibilitySorter sorter;
    auto r = make_cpu_renderer();
    Framebuffer fb;
    const FrameResult f = render_frame(sc, sorter, *r, fb);
    if (result) *result = f;
    return fb;
}

// A fur sphere of `segments` seen from eye at the origin, side x side pixels.
SceneDescription fur_sphere(int segments, int side, glm::vec3 eye) {
    SceneDescription d;
    d.mesh = "sphere:segments=" + std::to_string(segments);
    d.texture = "fur:res=32:depth=16";
    d.view.width = d.view.height = side;
    d.view.eye = eye;
    d.view.target = glm::vec3(0.0f);
    return d;
}

// A 2 x 2 plane seen straight from above (orthographic), its shell the texture given, one directional
// light at `theta` degrees from the vertical in the x-y plane, no specular.
SceneDescription slab_scene(const std::string& texture, float thickness, float theta, ShadowMode mode,
                            glm::vec3 light_colour = glm::vec3(1.0f)) {
    SceneDescription d = test::plane_from_above(texture, thickness);
    RenderSettings& r = d.render;
    r.ambient = glm::vec3(0.2f);
    r.base_colour = glm::vec3(0.5f);
    const float t = glm::radians(theta);
    r.lights = {make_light(Light::Type::Directional, {std::sin(t), std::cos(t), 0.0f}, light_colour)};
    r.shadows.mode = mode;
    // A texel of 2.9 / 256 units: depth mode's bias (1 + 0.5 tan 60 texels at 60 degrees) stays below
    // the 0.05 between the slab's 0.5-opacity depth and the base (at the 96-texel default it would not).
    r.shadows.resolution = 256;
    return d;
}

// The plane coordinate (x across, z down) at the centre of pixel `pixel` of `size` in that view.
float plane_coord(int pixel, int size) {
    return ((float(pixel) + 0.5f) / float(size) - 0.5f) * 2.4f;
}

// Pixels of the image whose centres see the plane's middle, |x|, |z| < half (the view spans 2.4 units).
template <typename F>
void middle_pixels(const Framebuffer& fb, float half, F f) {
    for (int y = 0; y < fb.height; ++y)
        for (int x = 0; x < fb.width; ++x) {
            if (std::abs(plane_coord(x, fb.width)) < half && std::abs(plane_coord(y, fb.height)) < half)
                f(x, y);
        }
}

// A 64 x 4 image, `left` on its left half and `right` on its right, written to `path`.
void write_halves(const std::string& path, glm::vec4 left, glm::vec4 right) {
    Framebuffer img;
    img.resize(64, 4);
    for (int y = 0; y < 4; ++y)
        for (int x = 0; x < 64; ++x) img.at(x, y) = x < 32 ? left : right;
    write_image(img, path);
}

// Which way u runs across a generator plane of this size: its u at x = -size/2 and at +size/2.
glm::vec2 plane_u_at_ends(const std::string& spec, float size) {
    const TriangleMesh plane = make_mesh(spec);
    glm::vec2 u(0.0f);
    for (size_t i = 0; i < plane.positions.size(); ++i) {
        if (plane.positions[i].x < -0.49f * size) u.x = plane.uvs[i].x;
        if (plane.positions[i].x > 0.49f * size) u.y = plane.uvs[i].x;
    }
    return u;
}

TEST(Shadows, TransmittanceThroughASlabFollowsBeerLambert) {
    // A black absorbing slab (colour 0, sigma s, height H) over a grey base: the share of the light's
    // direct term that reaches the base is exp(-s H / cos theta); depth mode makes it 0 or 1.
    const float H = 0.2f;
    for (const float s : {2.0f, 6.0f})
        for (const float theta : {0.0f, 30.0f, 60.0f}) {
            const std::string tex = "uniform:color=0,0,0:sigma=" + std::to_string(s);
            const Framebuffer lit = render(slab_scene(tex, H, theta, ShadowMode::Transmittance));
            const Framebuffer none = render(slab_scene(tex, H, theta, ShadowMode::None));
            const Framebuffer ambient = render(slab_scene(tex, H, theta, ShadowMode::None, glm::vec3(0.0f)));
            const Framebuffer depth = render(slab_scene(tex, H, theta, ShadowMode::Depth));
            const double want = std::exp(-double(s) * H / std::cos(glm::radians(double(theta))));
            double sum = 0.0, worst = 0.0;
            int n = 0;
            // Away from the edges, where the light enters through the slab's side.
            middle_pixels(lit, 0.5f, [&](int x, int y) {
                const double direct = double(none.at(x, y).x - ambient.at(x, y).x);
                const double ratio = double(lit.at(x, y).x - ambient.at(x, y).x) / direct;
                const double d_ratio = double(depth.at(x, y).x - ambient.at(x, y).x) / direct;
                sum += ratio, ++n;
                worst = std::max(worst, std::abs(ratio - want) / want);
                EXPECT_NEAR(d_ratio, want < 0.5 ? 0.0 : 1.0, 1e-3)
                    << "depth mode, s " << s << ", theta " << theta;
            });
            ASSERT_GT(n, 500);
            EXPECT_LT(worst, 0.02) << "s " << s << ", theta " << theta << ": want " << want << ", mean "
                                   << sum / n;
        }
}

TEST(Shadows, ADepthMapStopsWhereTheOpacityFromTheLightReachesItsThreshold) {
    // A uniform slab (sigma s, height H) lit at theta: a depth map's texel over the slab's middle
    // holds the depth where the optical depth from the slab's top reaches -ln(1 - threshold), along
    // its ray: t_top + ln(1 / (1 - threshold)) / s. (The light pass stops its rays past that point.)
    const float H = 0.2f, s = 12.0f;
    for (const float theta : {0.0f, 30.0f})
        for (const float threshold : {0.5f, 0.8f}) {
            SceneDescription d = slab_scene("uniform:color=0,0,0:sigma=12", H, theta, ShadowMode::Depth);
            d.render.shadows.threshold = threshold;
            const Scene sc = build_scene(d);
            VisibilitySorter sorter;
            const FrameInput f{sc.shell, sc.volume, sc.camera, {}, sc.settings, {}, sc.objects, {}};
            const std::vector<ShadowMap> maps = render_shadow_maps(f, 96, *make_cpu_renderer(), sorter);
            ASSERT_EQ(maps.size(), 1u);
            const ShadowView& v = maps[0].views[0];
            const int W = v.camera.width, Hh = v.camera.height;
            for (int j = Hh / 2 - 4; j <= Hh / 2 + 4; ++j)
                for (int i = W / 2 - 4; i <= W / 2 + 4; ++i) {
                    const glm::vec3 o = v.camera.ray_origin(i, j), dir = v.camera.ray_dir(i, j);
                    const float t_top = (H - o.y) / dir.y;  // the slab's top, y = H
                    const float want = t_top + std::log(1.0f / (1.0f - threshold)) / s;
                    EXPECT_NEAR(v.texels[size_t(j) * size_t(W) + size_t(i)].opaque, want, 0.002f)
                        << "theta " << theta << ", threshold " << threshold << ", texel " << i << "," << j;
                }
        }
}

TEST(Shadows, AnOccludersShadowHasItsProjectedAreaAndChangesNothingElse) {
    // A 0.4 x 0.4 opaque square 1 unit over the plane, the light 30 degrees from the vertical (from +x):
    // its shadow is the square moved by tan 30 towards -x, of the same area, away from the square itself.
    const std::string empty = "uniform:sigma=0";
    for (const ShadowMode mode : {ShadowMode::Depth, ShadowMode::Transmittance}) {
        SceneDescription d = slab_scene(empty, 0.1f, 30.0f, mode);
        d.view.width = d.view.height = 240;
        ObjectDescription square;
        square.mesh = "plane:size=0.4:cells=1";
        square.translate = glm::vec3(0.0f, 1.0f, 0.0f);
        d.objects = {square};
        const Framebuffer with = render(d);
        d.render.shadows.mode = ShadowMode::None;
        const Framebuffer without = render(d);
        const float pixel = 2.4f / 240.0f, shift = std::tan(glm::radians(30.0f));
        int shadowed = 0, changed_elsewhere = 0;
        for (int y = 0; y < 240; ++y)
            for (int x = 0; x < 240; ++x) {
                const float px = plane_coord(x, 240), pz = plane_coord(y, 240);
                const float dir = without.at(x, y).x, here = with.at(x, y).x;
                // Half of the light's direct term (0.5 x cos 30) gone: in the shadow.
                if (dir - here > 0.25f * std::cos(glm::radians(30.0f))) ++shadowed;
                // Far from the square and from its shadow's edges, nothing changes.
                const float margin = 4.0f * pixel;
                const bool near_square = std::abs(px) < 0.2f + margin && std::abs(pz) < 0.2f + margin;
                const bool near_shadow = std::abs(px + shift) < 0.2f + margin && std::abs(pz) < 0.2f + margin;
                if (!near_square && !near_shadow && std::abs(dir - here) > 1e-6f) ++changed_elsewhere;
            }
        const float area = float(shadowed) * pixel * pixel;
        EXPECT_NEAR(area, 0.16f, 0.16f * 0.03f) << to_string(mode);
        EXPECT_EQ(changed_elsewhere, 0) << to_string(mode);
    }
}

TEST(Shadows, ALitSurfaceDoesNotShadowItself) {
    // Shadow acne: where nothing occludes, a plane lit at any angle renders as without shadows.
    for (const float theta : {0.0f, 45.0f, 70.0f, 80.0f}) {
        SceneDescription d = slab_scene("uniform:sigma=0", 0.1f, theta, ShadowMode::Depth);
        d.view.orthographic = false;
        d.view.eye = glm::vec3(1.6f, 1.2f, 2.0f);
        d.view.up = glm::vec3(0.0f, 1.0f, 0.0f);
        d.render.specular = 0.2f;
        const Framebuffer on = render(d);
        d.render.shadows.mode = ShadowMode::Transmittance;
        const Framebuffer trans = render(d);
        d.render.shadows.mode = ShadowMode::None;
        const Framebuffer off = render(d);
        const ImageDifference a = compare_images(on, off), b = compare_images(trans, off);
        EXPECT_LT(a.max_error, 1e-5) << "depth, theta " << theta;
        EXPECT_LT(b.max_error, 1e-5) << "transmittance, theta " << theta;
    }
}

TEST(Shadows, AnObjectInFrontOfTheShellHidesExactlyWhatItCovers) {
    // Visual masking: a square between the camera and a fur sphere. Outside its silhouette the image
    // is the one without it; inside, the square's own flat colour, opaque.
    SceneDescription d = fur_sphere(48, 96, {0.0f, 0.0f, 4.0f});
    d.render.specular = 0.0f;
    d.render.shadows.mode = ShadowMode::None;
    const Framebuffer without = render(d);
    ObjectDescription square;
    square.mesh = "plane:size=0.6:cells=1";
    square.rotate = glm::vec3(90.0f, 0.0f, 0.0f);  // facing +z
    square.translate = glm::vec3(0.3f, 0.2f, 1.6f);
    d.objects = {square};
    const Scene sc = build_scene(d);
    Framebuffer with;
    {
        VisibilitySorter sorter;
        auto r = make_cpu_renderer();
        render_frame(sc, sorter, *r, with);
    }
    // The square's corners on the screen: the silhouette is the axis-aligned box between them.
    float x0 = 1e9f, x1 = -1e9f, y0 = 1e9f, y1 = -1e9f;
    for (const glm::vec3& p : sc.objects[0].positions) {
        const ScreenPoint s = project(sc.camera, p);
        x0 = std::min(x0, s.x), x1 = std::max(x1, s.x), y0 = std::min(y0, s.y), y1 = std::max(y1, s.y);
    }
    int inside = 0, outside = 0;
    glm::vec4 first(-1.0f);
    for (int y = 0; y < 96; ++y)
        for (int x = 0; x < 96; ++x) {
            const float fx = float(x), fy = float(y);
            if (fx > x0 + 1 && fx < x1 - 1 && fy > y0 + 1 && fy < y1 - 1) {
                ++inside;
                const glm::vec4 c = with.at(x, y);
                if (first.w < 0.0f) first = c;
                EXPECT_FLOAT_EQ(c.w, 1.0f);
                EXPECT_NEAR(c.x, first.x, 1e-5f);
            } else if (fx < x0 - 1 || fx > x1 + 1 || fy < y0 - 1 || fy > y1 + 1) {
                ++outside;
                EXPECT_LT(glm::length(with.at(x, y) - without.at(x, y)), 1e-5f) << x << "," << y;
            }
        }
    EXPECT_GT(inside, 200);
    EXPECT_GT(outside, 5000);
    // The square hides part of the fur (what it covers was not its colour).
    int hidden = 0;
    for (int y = int(y0) + 2; y < int(y1) - 1; ++y)
        for (int x = int(x0) + 2; x < int(x1) - 1; ++x)
            if (glm::length(without.at(x, y) - with.at(x, y)) > 1e-3f) ++hidden;
    EXPECT_GT(hidden, inside / 2);
}

TEST(Shadows, APointLightInsideTheSceneCastsThroughACube) {
    // A point light under an opaque square over the plane's middle: the cube map's downward face lights
    // the plane, with the square's shadow nowhere (the light is below it); above it, the square casts.
    SceneDescription d = slab_scene("uniform:sigma=0", 0.1f, 0.0f, ShadowMode::Depth);
    ObjectDescription square;
    square.mesh = "plane:size=0.4:cells=1";
    square.translate = glm::vec3(0.0f, 0.6f, 0.0f);
    d.objects = {square};
    d.render.lights = {make_light(Light::Type::Point, {0.0f, 0.3f, 0.0f}, glm::vec3(0.3f))};
    const Framebuffer below = render(d);
    d.render.shadows.mode = ShadowMode::None;
    const Framebuffer below_none = render(d);
    // The plane around the square (the camera sees the square in the middle): lit as without shadows.
    int n = 0;
    for (int y = 0; y < 96; ++y)
        for (int x = 0; x < 96; ++x) {
            const float px = plane_coord(x, 96), pz = plane_coord(y, 96);
            if (std::abs(px) < 0.3f && std::abs(pz) < 0.3f) continue;
            if (std::abs(px) > 0.95f || std::abs(pz) > 0.95f) continue;
            ++n;
            EXPECT_NEAR(below.at(x, y).x, below_none.at(x, y).x, 1e-5f) << x << "," << y;
        }
    EXPECT_GT(n, 3000);
    d.render.lights = {make_light(Light::Type::Point, {0.0f, 1.2f, 0.0f}, glm::vec3(1.0f))};
    d.render.shadows.mode = ShadowMode::Depth;
    const Framebuffer above = render(d);
    d.render.shadows.mode = ShadowMode::None;
    const Framebuffer above_none = render(d);
    // Under the square's shadow, seen at the edge of the square: x in 0.25 .. 0.35 of the plane (the
    // shadow spans 0.4 x 2 = 0.8 wide there), darker than without shadows.
    int dark = 0;
    middle_pixels(above, 0.38f, [&](int x, int y) {
        const float px = plane_coord(x, 96);
        if (std::abs(px) > 0.25f && above.at(x, y).x < above_none.at(x, y).x - 0.05f) ++dark;
    });
    EXPECT_GT(dark, 50);
}

TEST(Shadows, ModesAndBadValuesAreNamed) {
    EXPECT_EQ(parse_shadow_mode("depth"), ShadowMode::Depth);
    EXPECT_EQ(parse_shadow_mode("transmittance"), ShadowMode::Transmittance);
    EXPECT_THROW(parse_shadow_mode("soft"), Error);
    const Light l = parse_light("dir:0,1,0:1,1,1:none");
    ASSERT_TRUE(l.shadows.has_value());
    EXPECT_EQ(*l.shadows, ShadowMode::None);
    EXPECT_EQ(parse_light("point:0,2,0:depth").shadows, ShadowMode::Depth);
    EXPECT_FALSE(parse_light("dir:0,1,0").shadows.has_value());
    RenderSettings s;
    s.lights = {l, parse_light("dir:1,1,0")};
    EXPECT_EQ(shadow_mode(s, 0), ShadowMode::None);
    EXPECT_EQ(shadow_mode(s, 1), ShadowMode::Transmittance);
    s.opaque = true;
    EXPECT_EQ(shadow_mode(s, 1), ShadowMode::Depth);
    ShadowSettings bad;
    bad.layers = 1;
    try {
        check_shadow_settings(bad);
        FAIL();
    } catch (const Error& e) {
        EXPECT_EQ(e.input(), "shadows/layers");
    }
    for (float tolerance : {-0.01f, 0.2f, NAN}) {
        ShadowSettings t;
        t.medium_tolerance = tolerance;
        try {
            check_shadow_settings(t);
            FAIL() << tolerance;
        } catch (const Error& e) {
            EXPECT_EQ(e.input(), "shadows/medium_tolerance");
        }
    }
}

// --- Animation ---

SceneDescription tube_wave() {
    SceneDescription d;
    d.mesh = "cylinder:radius=0.5:height=3:segments=32:rings=24";
    d.texture = "fur:res=32:depth=16";
    d.thickness = 0.12f;
    d.tiling = glm::vec2(8.0f, 12.0f);
    d.view.width = d.view.height = 80;
    d.view.eye = glm::vec3(2.5f, 1.0f, 3.5f);
    d.view.target = glm::vec3(0.0f);
    d.animation.duration = 2.0f;
    d.animation.deform = AnimationDescription::Deform::Wave;
    d.animation.amplitude = 0.12f;
    d.animation.wavelength = 1.5f;
    d.animation.period = 1.0f;
    d.animation.sway = 0.2f;
    return d;
}

TEST(Animation, AFrameIsTheStillAtItsTimeAndTheDeformedMeshRendersTheSame) {
    const SceneDescription d = tube_wave();
    const float t = 0.4f;
    // Path 1: built at rest, posed at t.
    Scene posed = build_scene(d);
    pose_scene(posed, 0.9f);  // any pose before does not matter
    pose_scene(posed, t);
    Framebuffer a, b, c;
    VisibilitySorter sorter;
    auto r = make_cpu_renderer();
    render_frame(posed, sorter, *r, a);
    // Path 2: built at time t.
    SceneDescription at = d;
    at.time = t;
    const Scene still = build_scene(at);
    render_frame(still, sorter, *r, b);
    EXPECT_EQ(compare_images(a, b).max_error, 0.0f);
    // Path 3: a still scene whose mesh a program deforms through the library (deform_positions, then
    // update_scene_geometry), no animation of its own; the sway only shears the texture, so it is left
    // out of this comparison.
    SceneDescription swayless = d;
    swayless.animation.sway = 0.0f;
    Scene moving = build_scene(swayless);
    pose_scene(moving, t);
    render_frame(moving, sorter, *r, a);
    SceneDescription plain = swayless;
    plain.animation = AnimationDescription{};
    Scene program = build_scene(plain);
    program.mesh.positions = deform_positions(swayless.animation, program.mesh, t);
    update_scene_geometry(program);
    render_frame(program, sorter, *r, c);
    EXPECT_EQ(compare_images(a, c).max_error, 0.0f);
    // Path 4: the deformed mesh given as a mesh of its own. The shell numbers its welded vertices by
    // position and splits prisms by that numbering, so a mesh built deformed splits some prisms along
    // the other diagonal: the same surface, texture mapped a little differently inside those prisms.
    SceneDescription deformed = plain;
    auto mesh = std::make_shared<TriangleMesh>(make_mesh(d.mesh));
    mesh->positions = deform_positions(d.animation, *mesh, t);
    deformed.mesh_data = mesh;
    Framebuffer e;
    render_frame(build_scene(deformed), sorter, *r, e);
    EXPECT_GT(compare_images(a, e).psnr, 40.0);
    // And the frame moved: not the rest pose.
    Scene rest = build_scene(d);
    Framebuffer r0;
    pose_scene(rest, 0.0f);
    render_frame(rest, sorter, *r, r0);
    EXPECT_GT(compare_images(a, r0).rmse, 1e-3f);
}

TEST(Animation, AnOrbitingRecedingCameraIsTheStillSeenFromWhereItIs) {
    // The camera turning 30 degrees a second about the up axis and receding by half its distance a
    // second: at t = 1.5 s, the still view from the eye turned 45 degrees at 1.75 times the distance
    // (the light given, so that it does not follow the camera).
    SceneDescription d = fur_sphere(24, 64, {0.0f, 1.0f, 3.0f});
    d.render.lights = {make_light(Light::Type::Directional, {1.0f, 1.0f, 0.5f}, glm::vec3(1.0f))};
    d.animation.orbit = 30.0f, d.animation.recede = 0.5f;
    Scene moving = build_scene(d);
    pose_scene(moving, 1.5f);
    const float c = std::cos(glm::radians(45.0f)), s = std::sin(glm::radians(45.0f));
    SceneDescription still = d;
    still.animation = AnimationDescription{};
    still.view.eye = 1.75f * glm::vec3(3.0f * s, 1.0f, 3.0f * c);
    Framebuffer a, b;
    VisibilitySorter sorter;
    auto r = make_cpu_renderer();
    render_frame(moving, sorter, *r, a);
    render_frame(build_scene(still), sorter, *r, b);
    EXPECT_LT(glm::length(moving.camera.eye - *still.view.eye), 1e-5f);
    EXPECT_GT(compare_images(a, b).psnr, 60.0);
    // Receding into the eye's own place is refused, naming the key.
    d.animation.recede = -1.0f;
    Scene gone = build_scene(d);
    try {
        pose_scene(gone, 1.0f);
        ADD_FAILURE() << "no error";
    } catch (const Error& e) {
        EXPECT_EQ(e.input(), "animation/recede");
    }
}

TEST(Animation, DeformationsMoveTheMeshAsDescribed) {
    const TriangleMesh sphere = make_mesh("sphere:segments=16");
    AnimationDescription a;
    a.deform = AnimationDescription::Deform::Breathe;
    a.amplitude = 0.1f;
    a.period = 2.0f;
    const auto p = deform_positions(a, sphere, 0.5f);  // a quarter period: the largest
    for (size_t i = 0; i < p.size(); ++i) EXPECT_NEAR(glm::length(p[i]), 1.1f, 1e-5f);
    // A bend keeps the length along the bent extent (an arc of the same length) and the axis.
    const TriangleMesh plane = make_mesh("plane:size=2:cells=8");
    a.deform = AnimationDescription::Deform::Bend;
    a.axis = glm::vec3(0.0f, 0.0f, 1.0f);
    a.amplitude = 0.8f;
    const auto q = deform_positions(a, plane, 0.5f);
    for (size_t i = 0; i < q.size(); ++i) {
        EXPECT_NEAR(q[i].z, plane.positions[i].z, 1e-5f);
        // Every point lies on the circle of radius R about the bend's centre (0, R).
        const float R = 1.0f / 0.8f;
        EXPECT_NEAR(glm::length(glm::vec2(q[i].x, q[i].y - R)), R, 1e-4f);
    }
    a.deform = AnimationDescription::Deform::Wave;
    a.axis = glm::vec3(0.0f, 1.0f, 0.0f);
    a.amplitude = 0.1f;
    a.wavelength = 1.0f;
    a.period = 1.0f;
    const TriangleMesh tube = make_mesh("cylinder:radius=1:height=2:segments=16:rings=8");
    const auto w = deform_positions(a, tube, 0.25f);
    for (size_t i = 0; i < w.size(); ++i) {
        const float s = tube.positions[i].y;
        const float want = 1.0f + 0.1f * std::sin(6.2831853f * (s - 0.25f));
        EXPECT_NEAR(glm::length(glm::vec2(w[i].x, w[i].z)), want, 1e-4f);
    }
}

TEST(Animation, TextureKeysAndThicknessMoveAndBadKeysAreNamed) {
    SceneDescription d;
    d.mesh = "sphere:segments=24";
    d.texture = "clouds:res=32:depth=8";
    d.view.width = d.view.height = 48;
    d.animation.texture_keys = {{"phase", 2.0f, 0.0f, 0.0f, 2.0f}};
    d.animation.thickness_amplitude = 0.3f;
    d.animation.thickness_period = 4.0f;
    Scene sc = build_scene(d);
    const float h0 = sc.shell_options.thickness;
    pose_scene(sc, 1.0f);
    EXPECT_NEAR(sc.shell_options.thickness, h0 * 1.3f, 1e-5f);
    const Volume v1 = sc.volume;
    pose_scene(sc, 1.5f);
    EXPECT_NE(v1.levels[0].words, sc.volume.levels[0].words);  // evolved
    d.animation.texture_keys = {{"nonsense", 1.0f, 0.0f, 0.0f, 2.0f}};
    EXPECT_THROW(build_scene(d), Error);
    d.animation.texture_keys.clear();
    d.animation.thickness_amplitude = 1.5f;
    try {
        build_scene(d);
        FAIL();
    } catch (const Error& e) {
        EXPECT_EQ(e.input(), "animation/thickness_amplitude");
    }
}

TEST(Animation, TheAnimatedScenesOfTheProjectRenderFrames) {
    // Each animated scene of scenes/ renders a frame at its start and a quarter into it, and they
    // differ: something moves.
    int animated = 0;
    for (const auto& entry : std::filesystem::directory_iterator(MESO_SCENES_DIR)) {
        SceneDescription d;
        read_scene_file(entry.path().string(), d);
        if (!d.animation.animated()) continue;
        ++animated;
        EXPECT_GT(d.animation.duration, 0.0f) << entry.path();
        d.view.width = d.view.height = 32;
        Scene sc = build_scene(d);
        VisibilitySorter sorter;
        auto r = make_cpu_renderer();
        Framebuffer first, later;
        render_frame(sc, sorter, *r, first);
        pose_scene(sc, 0.25f * d.animation.duration);
        render_frame(sc, sorter, *r, later);
        EXPECT_GT(compare_images(first, later).rmse, 1e-4) << entry.path();
    }
    EXPECT_GE(animated, 3);
}

TEST(Surfaces, TheBaseTakesAnImageByItsUvAndTheEarthByDirection) {
    // A 64 x 4 image, red then green, on the plane's uv (one repeat): where u < 1/2 red, else green,
    // lit as the base colour would be (but within a texel of the halves' edges, where it is blended).
    test::TempDir dir;
    write_halves(dir / "rg.exr", glm::vec4(1, 0, 0, 1), glm::vec4(0, 1, 0, 1));
    SceneDescription d = slab_scene("uniform:sigma=0", 0.1f, 0.0f, ShadowMode::None);
    d.base_texture = dir / "rg.exr";
    const Framebuffer fb = render(d);
    d.base_texture.clear();
    d.render.base_colour = glm::vec3(1.0f);
    const Framebuffer white = render(d);
    int left = 0, right = 0;
    const glm::vec2 ends = plane_u_at_ends(d.mesh, 2.0f);  // the generator's uv, from the mesh itself
    ASSERT_NE(ends.x, ends.y);
    middle_pixels(fb, 0.8f, [&](int x, int y) {
        const float u = ends.x + (plane_coord(x, fb.width) + 1.0f) * 0.5f * (ends.y - ends.x);
        if (std::abs(u - 0.5f) < 0.04f || u < 0.04f || u > 0.96f) return;  // the bilinear blends
        const glm::vec4 c = fb.at(x, y), w = white.at(x, y);
        const bool red = u < 0.5f;
        EXPECT_NEAR(c.x, red ? w.x : 0.0f, 1e-3f) << x << "," << y;
        EXPECT_NEAR(c.y, red ? 0.0f : w.y, 1e-3f) << x << "," << y;
        (red ? left : right)++;
    });
    EXPECT_GT(left, 300);
    EXPECT_GT(right, 300);
    // The image is mapped once over the base whatever the texture's tiling (the shell's uvw are the
    // uv times the tiling; the lookup scales them back once: twice made the halves repeat).
    d.base_texture = dir / "rg.exr";
    d.tiling = glm::vec2(3.0f, 2.0f);
    EXPECT_GT(compare_images(render(d), fb).psnr, 60.0);
    d.base_texture.clear();
    // The Earth: by direction from the centre, so the same point of the sphere takes the same colour
    // whatever the mesh's resolution and uv.
    const SurfaceTexture earth = make_earth_texture(256, 1);
    EXPECT_EQ(earth.mapping, SurfaceTexture::Mapping::Spherical);
    EXPECT_EQ(earth.texels.size(), size_t(256 * 128));
    const glm::vec3 north = earth.lookup({}, {0.0f, 1.0f, 0.0f}),
                    pole2 = earth.lookup({}, {0.0f, 2.5f, 0.0f});
    EXPECT_EQ(north, pole2);
    EXPECT_GT(north.z, 0.8f);  // ice at the pole
    int blue = 0;
    for (int i = 0; i < 200; ++i) {
        const float a = 0.0314f * float(i);
        const glm::vec3 c = earth.lookup({}, {std::cos(a), 0.1f * std::sin(3.0f * a), std::sin(a)});
        blue += c.z > c.x && c.z > c.y;
    }
    EXPECT_GT(blue, 60);   // oceans ...
    EXPECT_LT(blue, 180);  // ... and continents along the equator
}

TEST(Surfaces, AnImagesPyramidKeepsItsMeanAtEveryLevel) {
    // Box-filtered levels, fractional at odd sides: every level's mean is level 0's, each side is
    // halved (at least 1) down to 1x1, and an even side's texel is the mean of its 2x2.
    SurfaceTexture t;
    t.width = 37, t.height = 13;
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    for (int i = 0; i < t.width * t.height; ++i) t.texels.push_back({u(rng), u(rng), u(rng)});
    t.build_mips();
    auto mean = [](const std::vector<glm::vec3>& v) {
        glm::dvec3 m(0.0);
        for (const glm::vec3& c : v) m += glm::dvec3(c);
        return m / double(v.size());
    };
    const glm::dvec3 m0 = mean(t.texels);
    int w = t.width, h = t.height;
    ASSERT_EQ(t.level_count(), 6);  // 37x13, 18x6, 9x3, 4x1, 2x1, 1x1
    for (const SurfaceTexture::Level& l : t.mips) {
        w = std::max(1, w / 2), h = std::max(1, h / 2);
        EXPECT_EQ(l.width, w);
        EXPECT_EQ(l.height, h);
        const glm::dvec3 m = mean(l.texels);
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(m[c], m0[c], 1e-5);
    }
    SurfaceTexture e;
    e.width = 4, e.height = 2;
    for (int i = 0; i < 8; ++i) e.texels.push_back(glm::vec3(float(i)));
    e.build_mips();
    EXPECT_NEAR(e.mips[0].texels[0].x, (0.0f + 1.0f + 4.0f + 5.0f) / 4.0f, 1e-6f);
    EXPECT_NEAR(e.mips[0].texels[1].x, (2.0f + 3.0f + 6.0f + 7.0f) / 4.0f, 1e-6f);
    // A look-up between two levels blends them; beyond the last, the last.
    EXPECT_NEAR(e.lookup({0.3f, 0.6f}, {}, 2.0f).x, 3.5f, 1e-5f);
    EXPECT_NEAR(e.lookup({0.3f, 0.6f}, {}, 9.0f).x, 3.5f, 1e-5f);
}

TEST(Surfaces, AMinifiedImageIsReadAtThePixelsFootprint) {
    // A checkerboard of single texels, 768 x 768, on the 2 x 2 plane seen from above: some 9.6 texels a
    // pixel. Read at the footprint, every pixel sees its mean, half the lit white (the closed form; the
    // pyramid's levels 1 and coarser are 1/2 exactly); read at level 0 (--mip-level 0), the pixel
    // centres alias it into a pattern far from 1/2. Perspective, from low over the plane, the far rows
    // too are grey: the footprint grows with the distance and the slant.
    test::TempDir dir;
    test::write_texel_checker(dir / "checker.exr", 768);
    SceneDescription d = slab_scene("uniform:sigma=0", 0.1f, 0.0f, ShadowMode::None);
    const test::CheckerRenders c =
        test::checker_renders(d, dir / "checker.exr", [](const SceneDescription& s) { return render(s); });
    const Framebuffer &fb = c.filtered, &aliased = c.aliased, &white = c.white;
    double err = 0.0, err0 = 0.0;
    int n = 0;
    middle_pixels(fb, 0.9f, [&](int x, int y) {
        const float half = 0.5f * white.at(x, y).x;
        EXPECT_NEAR(fb.at(x, y).x, half, 1e-3f) << x << "," << y;
        err += std::abs(fb.at(x, y).x - half), err0 += std::abs(aliased.at(x, y).x - half), ++n;
    });
    ASSERT_GT(n, 4000);
    EXPECT_GT(err0 / n, 50.0 * err / n);
    EXPECT_GT(err0 / n, 0.05);
    // From low over the plane: the texture under the middle of the image, near and far, reads grey.
    d.base_texture = dir / "checker.exr";
    d.render.base_colour = glm::vec3(1.0f);  // (low_white's, below)
    d.view.orthographic = false;
    d.view.eye = glm::vec3(0.0f, 0.6f, 1.6f);
    d.view.target = glm::vec3(0.0f, 0.0f, -0.3f);
    d.view.up = glm::vec3(0.0f, 1.0f, 0.0f);
    d.view.width = d.view.height = 64;
    const Framebuffer low = render(d);
    d.base_texture.clear();
    const Framebuffer low_white = render(d);
    int seen = 0;
    for (int y = 0; y < 64; ++y)
        for (int x = 24; x < 40; ++x) {
            const float w = low_white.at(x, y).x;
            if (!(low_white.at(x, y).w > 0.0f) || w < 0.1f) continue;  // (the background)
            EXPECT_NEAR(low.at(x, y).x / w, 0.5f, 0.03f) << x << "," << y;
            ++seen;
        }
    EXPECT_GT(seen, 300);
}

TEST(View, APixelRectHoldsEveryPixelATetNearTheEyesPlaneCovers) {
    // Tets around a perspective eye (a point light's cube face sees them so), many reaching behind its
    // plane: every pixel whose ray meets the tet (by the ray test on its planes, independent of the
    // projection) lies inside pixel_rect's range; and, over the tets that reach behind the plane, the
    // ranges cover much less than the whole image (what the near-plane clip is for: a tet beside the
    // eye covers the pixels from its own part of the view to the image's edge, not the rest).
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> u(-1.0f, 1.0f);
    int straddling = 0;
    double area = 0.0;
    for (int trial = 0; trial < 300; ++trial) {
        const float fov = trial % 3 == 0 ? 92.0f : 60.0f;
        const Camera cam =
            Camera::look_at(glm::vec3(0.0f), glm::vec3(0.0f, 0.0f, -1.0f), glm::vec3(0, 1, 0), fov, 48, 40);
        glm::vec3 p[4];
        const glm::vec3 centre(2.0f * u(rng), 2.0f * u(rng), 0.6f * u(rng));
        for (glm::vec3& q : p) q = centre + 0.5f * glm::vec3(u(rng), u(rng), u(rng));
        const Shell tet =
            make_tet_shell({p[0], p[1], p[2], p[3]}, {{0, 1, 2, 3}},
                           {{glm::vec3(0.0f), glm::vec3(0.0f), glm::vec3(0.0f), glm::vec3(0.0f)}});
        float zmin = INFINITY, zmax = -INFINITY;
        for (const glm::vec3& q : p) {
            const float z = glm::dot(q - cam.eye, cam.f);
            zmin = std::min(zmin, z), zmax = std::max(zmax, z);
        }
        PixelRect r;
        const bool any = pixel_rect(cam, p, 4, r);
        if (zmin <= 0.0f && zmax > 0.0f) {
            ++straddling;
            if (any) area += double((r.x1 - r.x0 + 1) * (r.y1 - r.y0 + 1)) / (48.0 * 40.0);
        }
        for (int y = 0; y < 40; ++y)
            for (int x = 0; x < 48; ++x) {
                const glm::vec3 d = cam.ray_dir(x, y);
                glm::vec3 n[4];
                float num[4];
                for (int f = 0; f < 4; ++f)
                    n[f] = tet.planes[0][f].n, num[f] = tet.planes[0][f].d - glm::dot(n[f], cam.eye);
                const glm::vec2 seg = shading::tet_segment(n, num, d, INFINITY);
                if (!(seg.x < seg.y)) continue;
                ASSERT_TRUE(any) << trial;
                EXPECT_TRUE(x >= r.x0 && x <= r.x1 && y >= r.y0 && y <= r.y1)
                    << trial << ": " << x << "," << y;
            }
    }
    EXPECT_GT(straddling, 30);
    EXPECT_LT(area / straddling, 0.6);
}

TEST(Surfaces, AnObjectTakesItsColourOrItsImageByUv) {
    // A square object over an empty shell, seen from above: its pixels are its colour (lit: times the
    // light's cos 0 + ambient), or with an image on it, the image's colour where its uv says.
    test::TempDir dir;
    write_halves(dir / "by.exr", glm::vec4(0, 0, 1, 1), glm::vec4(1, 1, 0, 1));
    SceneDescription d = slab_scene("uniform:sigma=0", 0.1f, 0.0f, ShadowMode::None);
    ObjectDescription sq;
    sq.mesh = "plane:size=1:cells=2";
    sq.translate = glm::vec3(0.0f, 0.5f, 0.0f);
    sq.colour = glm::vec3(0.25f, 0.5f, 0.75f);
    d.objects = {sq};
    const Framebuffer plain = render(d);
    d.objects[0].texture = dir / "by.exr";
    const Framebuffer textured = render(d);
    const glm::vec2 ends = plane_u_at_ends(sq.mesh, 1.0f);
    int n = 0;
    const float lit = 1.0f + 0.2f;  // the light straight down, cos 0, plus the ambient
    middle_pixels(plain, 0.45f, [&](int x, int y) {
        EXPECT_NEAR(plain.at(x, y).x, 0.25f * lit, 1e-4f);
        EXPECT_NEAR(plain.at(x, y).z, 0.75f * lit, 1e-4f);
        const float u = ends.x + (plane_coord(x, plain.width) + 0.5f) * (ends.y - ends.x);
        if (std::abs(u - 0.5f) < 0.04f || u < 0.04f || u > 0.96f) return;
        const glm::vec3 want = u < 0.5f ? glm::vec3(0, 0, 1) : glm::vec3(1, 1, 0);
        EXPECT_NEAR(textured.at(x, y).x, want.x * lit, 1e-3f) << x << "," << y;
        EXPECT_NEAR(textured.at(x, y).z, want.z * lit, 1e-3f) << x << "," << y;
        ++n;
    });
    EXPECT_GT(n, 400);
    // A mesh with no uv cannot take an image: said, naming the object.
    d.objects[0].mesh = "icosphere";
    try {
        build_scene(d);
        FAIL();
    } catch (const Error& e) {
        EXPECT_EQ(e.input(), "objects/0/texture");
    }
}

// Table 1's plane of trees in fog, smaller (64 voxels a tile), from its own eye, side x side pixels.
SceneDescription trees_plane(int side) {
    SceneDescription d;
    d.mesh = "plane:size=2:cells=4";
    d.texture = "trees:res=64:depth=16:count=4:fog=0.6:inside=1";
    d.thickness = 0.3f;
    d.tiling = glm::vec2(2.0f);
    d.view.width = d.view.height = side;
    d.view.eye = glm::vec3(1.5f, 0.9f, 1.9f);
    d.view.target = glm::vec3(0.0f, 0.05f, 0.0f);
    return d;
}

TEST(Shadows, AMediumReadsItsMapsAtKnotsWithinTheirStatedError) {
    // A medium's samples read the maps at knots every medium_stride samples and at most a texel of the
    // map apart, linearly between (ShadowSettings::medium_stride, medium_tolerance 0): the fur sphere
    // and the clouds with their transmittance maps against every sample reading them (stride 1), here
    // 55 and 53 dB (Figure 1's scenes at 512x512: 58-60 dB, docs/design-notes.md). The bound, 50 dB,
    // sees the texel limit: knots up to two texels apart measured 48 and 47 dB. The defaults (longer
    // blocks where their middle sample agrees) here 57 and 55 dB.
    for (const char* texture : {"fur", "clouds"}) {
        SceneDescription d = fur_sphere(32, 192, glm::vec3(0.0f, 1.0f, 3.0f));
        d.texture = std::string(texture) + ":res=64:depth=16";
        Scene sc = build_scene(d);
        VisibilitySorter sorter;
        auto r = make_cpu_renderer();
        RenderSettings s = sc.settings;
        s.shadows.mode = ShadowMode::Transmittance;
        Framebuffer every, knots, adaptive;
        s.shadows.medium_stride = 1;
        render_frame(sc, s, sorter, *r, every);
        s.shadows.medium_stride = 4, s.shadows.medium_tolerance = 0.0f;  // the texel rule alone
        render_frame(sc, s, sorter, *r, knots);
        s.shadows = ShadowSettings{};  // the defaults: longer blocks where their middle agrees
        s.shadows.mode = ShadowMode::Transmittance;
        render_frame(sc, s, sorter, *r, adaptive);
        const ImageDifference diff = compare_images(every, knots), dflt = compare_images(every, adaptive);
        EXPECT_GT(diff.psnr, 50.0) << texture;
        EXPECT_GT(dflt.psnr, 50.0) << texture;
#if defined(MESO_SIMD8)  // (the knots are the packets'; a build without AVX2 reads at every sample)
        EXPECT_GT(diff.max_error, 0.0) << texture << ": the knots were not used";
#endif
    }
}

TEST(Shadows, ALightPassMakesTheSameMapsInLanesAsOnePixelAtATime) {
    // A light pass's packets take each sample's optical depth straight from its texel's alpha and keep
    // the rays' opacity as optical depth (PacketComposite::add_depth); the one-pixel march composites
    // the corrected opacity and takes its logarithm. The plane's trees in fog, both modes: the same
    // opaque stops, and the same transmittance at every layer's depth and between.
    SceneDescription d = trees_plane(96);
    for (const ShadowMode mode : {ShadowMode::Depth, ShadowMode::Transmittance}) {
        d.render.shadows.mode = mode;
        const Scene sc = build_scene(d);
        VisibilitySorter sorter;
        RenderSettings one_pixel = sc.settings;
        one_pixel.packets = false;
        const FrameInput f{sc.shell, sc.volume, sc.camera, {}, sc.settings, {}, sc.objects, {}},
            g{sc.shell, sc.volume, sc.camera, {}, one_pixel, {}, sc.objects, {}};
        const std::vector<ShadowMap> a = render_shadow_maps(f, 128, *make_cpu_renderer(), sorter),
                                     b = render_shadow_maps(g, 128, *make_cpu_renderer(), sorter);
        ASSERT_EQ(a.size(), 1u);
        ASSERT_EQ(b.size(), 1u);
        const ShadowView &x = a[0].views[0], &y = b[0].views[0];
        ASSERT_EQ(x.texels.size(), y.texels.size());
        size_t stops = 0, media = 0;
        double worst = 0.0;
        for (size_t k = 0; k < x.texels.size(); ++k) {
            const ShadowTexel &p = x.texels[k], &q = y.texels[k];
            if (std::isfinite(p.opaque) || std::isfinite(q.opaque)) {
                ++stops;
                EXPECT_NEAR(p.opaque, q.opaque, 2e-3f * std::abs(q.opaque)) << "texel " << k;
            }
            if (mode != ShadowMode::Transmittance) continue;
            ASSERT_EQ(p.record >= 0, q.record >= 0) << "texel " << k;
            if (q.record < 0) continue;
            ++media;
            const float t0 = q.start, t1 = q.start + float(x.layers - 1) / q.inv_spacing;
            for (int j = -2; j <= 4 * x.layers; ++j) {  // before, along and past the layers
                const float t = t0 + (t1 - t0) * float(j) / float(4 * (x.layers - 1));
                float po, pt, qo, qt;
                x.texel_at(k, t, t, po, pt);
                y.texel_at(k, t, t, qo, qt);
                ASSERT_EQ(po, qo) << "texel " << k;
                worst = std::max(worst, std::abs(std::exp(-double(pt)) - std::exp(-double(qt))));
            }
        }
        EXPECT_GT(stops, 5000u);
        if (mode == ShadowMode::Transmittance) {
            EXPECT_GT(media, 5000u);
            EXPECT_LT(worst, 2e-3) << "the transmittance of the two maps";
        }
    }
}

TEST(Shadows, KnotsPastTheTexelRuleHoldOnlyWhereTheirMiddleSampleAgrees) {
    // Large tets (the plane's trees in fog) leave the texel rule at one knot a sample; the default
    // knots (blocks of medium_stride 8, halved until the middle sample lies within medium_tolerance
    // of the line, ShadowSettings) against every sample here 70 dB (Table 1's plane at 512x512: 67
    // dB). Without the middle sample's test (a tolerance nothing exceeds) the same blocks give 48 dB:
    // the test is what keeps the bound.
    SceneDescription d = trees_plane(160);
    Scene sc = build_scene(d);
    VisibilitySorter sorter;
    auto r = make_cpu_renderer();
    RenderSettings s = sc.settings;
    s.shadows.mode = ShadowMode::Transmittance;
    s.shadows.resolution = 256;
    Framebuffer every, knots;
    s.shadows.medium_stride = 1;
    render_frame(sc, s, sorter, *r, every);
    s.shadows.medium_stride = ShadowSettings{}.medium_stride;
    s.shadows.medium_tolerance = ShadowSettings{}.medium_tolerance;
    render_frame(sc, s, sorter, *r, knots);
    const ImageDifference kept = compare_images(every, knots);
    EXPECT_GT(kept.psnr, 60.0);
#if defined(MESO_SIMD8)  // (a build without AVX2 reads at every sample)
    EXPECT_GT(kept.max_error, 0.0) << "the knots were not used";
    Framebuffer blind;
    s.shadows.medium_tolerance = 0.1f;
    render_frame(sc, s, sorter, *r, blind);
    EXPECT_LT(compare_images(every, blind).psnr, 55.0) << "the middle sample's test decides nothing here";
#endif
    // The ground fog's runs (RenderSettings::fog_runs: the packets composite a run of fog samples as one,
    // lit by each light's visibility at the run's samples, from the knots, weighed by what each adds to
    // the run's opacity) against the same knots read sample by sample: 60 dB or more (Table 1's plane
    // at 512x512: 74.4 dB; weighed by extinction alone 69.6, the plain mean 56.8). A dense medium's
    // weights: Scene.MoreRaysPerPixelConvergeToASixteenRayReference (by extinction alone its 16 rays
    // fell from 65 to 37 dB against the reference).
    s.shadows.medium_tolerance = ShadowSettings{}.medium_tolerance;
    s.fog_runs = false;
    Framebuffer sampled;
    render_frame(sc, s, sorter, *r, sampled);
    const ImageDifference runs = compare_images(sampled, knots);
    EXPECT_GT(runs.psnr, 60.0);
#if defined(MESO_SIMD8)  // (the packets' runs; a build without AVX2 reads every sample under maps)
    EXPECT_GT(runs.max_error, 0.0) << "no run was lit by the maps";
#endif
}

TEST(Shadows, MapsKeptFromFrameToFrameAreTheMapsOfThatFrame) {
    // A viewer's cache (render_frame's ShadowCache): reused while the camera alone moves, made again
    // when the light, the sampling or the shell changes; each frame the image of a fresh render.
    Scene sc = build_scene(fur_sphere(16, 48, glm::vec3(0.0f, 1.0f, 3.0f)));
    VisibilitySorter sorter;
    auto r = make_cpu_renderer();
    ShadowCache cache;
    RenderSettings s = sc.settings;
    auto check = [&](bool reused, const char* what) {
        Framebuffer kept, fresh;
        const FrameResult a = render_frame(sc, s, sorter, *r, kept, &cache);
        render_frame(sc, s, sorter, *r, fresh);
        EXPECT_GT(a.shadow_maps, 0u) << what;
        EXPECT_EQ(a.shadow_ms == 0.0, reused) << what;
        EXPECT_EQ(compare_images(kept, fresh).max_error, 0.0) << what;
    };
    check(false, "first frame");
    sc.camera = turned_camera(sc.camera, 30.0f);
    check(true, "camera turned");
    s.lights[0] = make_light(Light::Type::Directional, {1.0f, 0.2f, 0.1f}, glm::vec3(1.0f));
    check(false, "light moved");
    s.samples = 4;
    check(false, "samples");
    sc.shell_options.thickness *= 0.7f;
    update_scene_geometry(sc);
    check(false, "shell updated");
    check(true, "again");
}

}  // namespace
}  // namespace meso
