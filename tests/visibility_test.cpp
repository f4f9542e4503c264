#include <gtest/gtest.h>
#include <glm/geometric.hpp>
#include <glm/gtc/constants.hpp>

#include <algorithm>
#include <random>

#include "meso/camera.h"
#include "meso/error.h"
#include "meso/mesh.h"
#include "meso/shell.h"
#include "meso/visibility.h"
#include "test_util.h"

using namespace meso;

namespace {

Shell shell_of(const TriangleMesh& m, float h) {
    ShellOptions o;
    o.thickness = h;
    return build_shell(m, o);
}

glm::vec3 random_unit(std::mt19937& rng) {
    std::normal_distribution<float> n(0.0f, 1.0f);
    glm::vec3 v(n(rng), n(rng), n(rng));
    return glm::normalize(v);
}

// 50 views of a shell around the unit sphere or the torus: far, close-up, and from inside the shell.
std::vector<Camera> views(bool torus, float h, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    std::vector<Camera> cams;
    auto surface_point = [&](glm::vec3& normal) {
        if (!torus) {
            normal = random_unit(rng);
            return normal;
        }
        float a = glm::two_pi<float>() * u(rng), b = glm::two_pi<float>() * u(rng);
        glm::vec3 ring(std::cos(a), 0.0f, std::sin(a));
        normal = std::cos(b) * ring + glm::vec3(0, std::sin(b), 0);
        return ring + 0.35f * normal;
    };
    for (int i = 0; i < 50; ++i) {
        glm::vec3 n;
        glm::vec3 p = surface_point(n);
        glm::vec3 eye, target;
        switch (i % 3) {
            case 0:  // far
                eye = (2.0f + 3.0f * u(rng)) * random_unit(rng);
                target = 0.3f * random_unit(rng);
                break;
            case 1:  // close-up, just outside the shell, looking along the surface
                eye = p + (h * (1.2f + 3.0f * u(rng))) * n;
                target = p + 0.3f * random_unit(rng);
                break;
            default:  // inside the shell
                eye = p + (h * (0.1f + 0.8f * u(rng))) * n;
                target = eye + random_unit(rng);
                break;
        }
        glm::vec3 up = std::abs(glm::dot(glm::normalize(target - eye), glm::vec3(0, 1, 0))) > 0.95f
                           ? glm::vec3(1, 0, 0)
                           : glm::vec3(0, 1, 0);
        cams.push_back(Camera::look_at(eye, target, up, 40.0f + 30.0f * u(rng), 96, 80));
    }
    return cams;
}

// Orthographic views (a directional light's shadow map): from outside the object's bounds, of the
// whole object or a close-up of part of it, in any direction.
std::vector<Camera> ortho_views(unsigned seed, int count) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    std::vector<Camera> cams;
    for (int i = 0; i < count; ++i) {
        const glm::vec3 eye = (2.5f + 2.0f * u(rng)) * random_unit(rng), target = 0.5f * random_unit(rng);
        const glm::vec3 up = std::abs(glm::dot(glm::normalize(target - eye), glm::vec3(0, 1, 0))) > 0.95f
                                 ? glm::vec3(1, 0, 0)
                                 : glm::vec3(0, 1, 0);
        cams.push_back(Camera::orthographic(eye, target, up, i % 2 ? 3.2f : 0.3f + 1.2f * u(rng), 96, 80));
    }
    return cams;
}

void expect_exact_on_all_views(const Shell& s, bool torus, float h, size_t min_covered = 50u * 96u * 80u / 4u,
                               bool orthographic = false) {
    VisibilitySorter sorter;
    size_t covered = 0, centroid_violations = 0, views_with_centroid_errors = 0, cycles = 0;
    int v = 0;
    for (const Camera& cam :
         orthographic ? ortho_views(torus ? 11u : 5u, 50) : views(torus, h, torus ? 7u : 3u)) {
        const VisibilityOrder& o = sorter.sort(s, cam, SortMethod::Sxmpvo);
        ASSERT_EQ(o.back_to_front.size(), s.tet_count());
        OrderCheck c = check_order(s, cam, o.back_to_front);
        // Where a real cycle is reported, no order is right at every pixel; the renderer draws the
        // pixels its tets may cover in exact per-pixel order, so those may violate, and no other.
        size_t outside_cycles = c.violating_pixels;
        if (o.stats.cycles > 0 && c.violating_pixels <= c.first_violations.size()) {
            outside_cycles = 0;
            for (const auto& px : c.first_violations) {
                bool covered_by_cycle = false;
                for (uint32_t t : o.stats.cycle_tets) {
                    glm::vec3 corners[4];
                    for (int k = 0; k < 4; ++k) corners[k] = s.vertex(t, k);
                    PixelRect r;
                    if (pixel_rect(cam, corners, 4, r) && px.x >= r.x0 && px.x <= r.x1 && px.y >= r.y0 &&
                        px.y <= r.y1)
                        covered_by_cycle = true;
                }
                outside_cycles += !covered_by_cycle;
            }
        }
        EXPECT_EQ(outside_cycles, 0u)
            << "view " << v << " eye " << cam.eye.x << "," << cam.eye.y << "," << cam.eye.z << ": "
            << c.violating_pixels << " violating, " << o.stats.cycles << " cycles";
        EXPECT_EQ(c.overlap_pixels, 0u) << "view " << v;
        // A thin non-convex shell can hold a real cycle (the fitted teapot does, in an orthographic view
        // where a pixel centre meets the 1e-4 wide gap of a grazing silhouette: 5597 -> 5618 there,
        // 5618 -> 5596 -> 5597 across shared faces): at most two over the 50 views, and only inside
        // the pixels of the cycle's tets may the order be wrong (above).
        if (orthographic)
            cycles += o.stats.cycles;
        else
            EXPECT_EQ(o.stats.cycles, 0u) << "view " << v;
        covered += c.covered_pixels;
        OrderCheck cc = check_order(s, cam, sorter.sort(s, cam, SortMethod::Centroid).back_to_front);
        centroid_violations += cc.violating_pixels;
        views_with_centroid_errors += cc.violating_pixels > 0;
        ++v;
    }
    EXPECT_LE(cycles, 2u);
    EXPECT_GT(covered, min_covered);
    // The oracle can fail: the centroid sort is wrong on thin shells.
    EXPECT_GT(views_with_centroid_errors, 25u);
    EXPECT_GT(centroid_violations, covered / 20);
}

}  // namespace

TEST(Sxmpvo, NoOrderViolationsOnTheTeapotShellFrom50Views) {
    // The Bezier teapot (cut where spout and handle meet the body) under a shell thinned where it would
    // run into another sheet: no interpenetration, so an exact order exists and SXMPVO finds it.
    ShellOptions o;
    o.thickness = 0.05f;
    o.fit_thickness = true;
    const Shell s = build_shell(make_teapot(1.2f, 2142, 0.1f), o);
    EXPECT_EQ(s.stats.intersecting_tet_pairs, 0u);
    expect_exact_on_all_views(s, false, 0.05f, 50u * 96u * 80u / 8u);
}

TEST(Sxmpvo, NoOrderViolationsOnSphereShellFrom50Views) {
    expect_exact_on_all_views(shell_of(make_uv_sphere(1.0f, 32, 16), 0.08f), false, 0.08f);
}

TEST(Sxmpvo, NoOrderViolationsOnTorusShellFrom50Views) {
    expect_exact_on_all_views(shell_of(make_torus(1.0f, 0.35f, 32, 16), 0.06f), true, 0.06f);
}

TEST(Sxmpvo, NoOrderViolationsInOrthographicViewsOfSphereTorusAndTeapot) {
    // The view direction replaces the eye in the MPVO relations and the A-buffer's rays are parallel
    // (DESIGN section 9); the oracle intersects the same parallel rays. Centroid sort (by depth along
    // the view axis) must still fail there, or the oracle would not be seeing the orthographic rays.
    expect_exact_on_all_views(shell_of(make_uv_sphere(1.0f, 32, 16), 0.08f), false, 0.08f,
                              50u * 96u * 80u / 4u, true);
    expect_exact_on_all_views(shell_of(make_torus(1.0f, 0.35f, 32, 16), 0.06f), true, 0.06f,
                              50u * 96u * 80u / 8u, true);
    ShellOptions o;
    o.thickness = 0.05f;
    o.fit_thickness = true;
    expect_exact_on_all_views(build_shell(make_teapot(1.2f, 2142, 0.1f), o), false, 0.05f,
                              50u * 96u * 80u / 8u, true);
}

TEST(Camera, OrthographicRaysAreParallelAndProjectBackOntoTheirPixels) {
    const Camera c = Camera::orthographic({1, 2, 5}, {0, 0, 0}, {0, 1, 0}, 2.0f, 64, 48);
    for (int j : {0, 17, 47})
        for (int i : {0, 31, 63}) {
            EXPECT_EQ(c.ray_dir(i, j), c.f);
            const glm::vec3 o = c.ray_origin(i, j);
            EXPECT_NEAR(glm::dot(o - c.eye, c.f), 0.0f, 1e-5f);  // on the eye's plane
            const ScreenPoint p = project(c, o + 3.0f * c.f);    // any depth projects onto the pixel
            EXPECT_NEAR(p.x, float(i), 1e-3f);
            EXPECT_NEAR(p.y, float(j), 1e-3f);
            EXPECT_NEAR(p.z, 3.0f, 1e-4f);
        }
    // The image spans ortho_height vertically and aspect times that across.
    EXPECT_NEAR(glm::length(c.ray_origin(0, 0) - c.ray_origin(0, 47)), 2.0f * 47.0f / 48.0f, 1e-4f);
    EXPECT_NEAR(glm::length(c.ray_origin(0, 0) - c.ray_origin(63, 0)), 2.0f * (64.0f / 48.0f) * 63.0f / 64.0f,
                1e-4f);
    const Camera p = Camera::look_at({1, 2, 5}, {0, 0, 0}, {0, 1, 0}, 40.0f, 64, 48);
    const ScreenPoint q = project(p, p.eye + 4.0f * p.ray_dir(10, 20));
    EXPECT_NEAR(q.x, 10.0f, 1e-3f);
    EXPECT_NEAR(q.y, 20.0f, 1e-3f);
    EXPECT_THROW(Camera::orthographic({0, 0, 5}, {0, 0, 0}, {0, 1, 0}, 0.0f, 64, 48), Error);
}

TEST(Sxmpvo, MpvoncIsBetterThanCentroidButNotExact) {
    Shell s = shell_of(make_uv_sphere(1.0f, 48, 24), 0.05f);
    Camera cam = Camera::look_at({0.4f, 0.9f, 2.6f}, {0, 0, 0}, {0, 1, 0}, 40.0f, 256, 256);
    VisibilitySorter sorter;
    size_t sx = check_order(s, cam, sorter.sort(s, cam, SortMethod::Sxmpvo).back_to_front).violating_pixels;
    size_t nc = check_order(s, cam, sorter.sort(s, cam, SortMethod::Mpvonc).back_to_front).violating_pixels;
    size_t ce = check_order(s, cam, sorter.sort(s, cam, SortMethod::Centroid).back_to_front).violating_pixels;
    EXPECT_EQ(sx, 0u);
    EXPECT_LT(nc, ce);
    EXPECT_GT(ce, 0u);
}

TEST(Sxmpvo, CyclicConfigurationIsReportedAndEveryTetEmittedOnce) {
    Shell s = test::cyclic_sticks();
    EXPECT_EQ(s.boundary.size(), 12u);
    Camera cam = Camera::look_at({0, 0, 8}, {0, 0, 0}, {0, 1, 0}, 30.0f, 128, 128);
    VisibilitySorter sorter;
    const VisibilityOrder& o = sorter.sort(s, cam, SortMethod::Sxmpvo);
    EXPECT_EQ(o.stats.abuffer_edges, 3u);
    EXPECT_EQ(o.stats.cycles, 1u);
    EXPECT_EQ(o.stats.cycle_tets, (std::vector<uint32_t>{0, 1, 2}));
    std::vector<uint32_t> sorted = o.back_to_front;
    std::sort(sorted.begin(), sorted.end());
    EXPECT_EQ(sorted, (std::vector<uint32_t>{0, 1, 2}));
    // No order can be right here, and the oracle sees it.
    EXPECT_GT(check_order(s, cam, o.back_to_front).violating_pixels, 0u);
}

TEST(Traversal, EmitsEachNodeAfterEverythingBehindIt) {
    // Edges u -> v (v behind u): 0->1, 0->2, 1->3, 2->3, 4->0.
    std::vector<uint32_t> offsets = {0, 2, 3, 4, 4, 5}, targets = {1, 2, 3, 3, 0};
    TraversalResult r = traverse_back_to_front(5, offsets, targets, std::vector<uint32_t>{4});
    ASSERT_EQ(r.order.size(), 5u);
    std::vector<size_t> pos(5);
    for (size_t i = 0; i < 5; ++i) pos[r.order[i]] = i;
    for (uint32_t u = 0; u < 5; ++u)
        for (uint32_t e = offsets[u]; e < offsets[u + 1]; ++e) EXPECT_LT(pos[targets[e]], pos[u]);
    EXPECT_EQ(r.cycles, 0u);
}

TEST(Traversal, CycleIsCountedAndEveryNodeStillEmittedOnce) {
    // 0->1->2->0, and 3 unconnected: no node is free of predecessors in the cycle.
    std::vector<uint32_t> offsets = {0, 1, 2, 3, 3}, targets = {1, 2, 0};
    TraversalResult r = traverse_back_to_front(4, offsets, targets, {});
    std::vector<uint32_t> sorted = r.order;
    std::sort(sorted.begin(), sorted.end());
    EXPECT_EQ(sorted, (std::vector<uint32_t>{0, 1, 2, 3}));
    EXPECT_EQ(r.cycles, 1u);
    EXPECT_EQ(r.cycle_nodes, (std::vector<uint32_t>{0, 1, 2}));
}

namespace {

// Views of the slab over make_plane(2, cells) (y in [0, h]): from around and above and below it,
// close to it, from inside it, perspective and orthographic.
std::vector<Camera> slab_views(float h, unsigned seed, int count) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    std::vector<Camera> cams;
    for (int i = 0; i < count; ++i) {
        glm::vec3 eye;
        switch (i % 4) {
            case 0:
                eye = (1.5f + 2.5f * u(rng)) * random_unit(rng);
                break;  // around it
            case 1:
                eye = glm::vec3(2.0f * u(rng) - 1.0f, h * (1.1f + u(rng)), 2.0f * u(rng) - 1.0f);
                break;
            case 2:
                eye = glm::vec3(1.8f * u(rng) - 0.9f, h * (0.1f + 0.8f * u(rng)), 1.8f * u(rng) - 0.9f);
                break;
            default:
                eye = glm::vec3(3.0f * u(rng) - 1.5f, -0.2f - u(rng), 3.0f * u(rng) - 1.5f);
                break;
        }
        const glm::vec3 target = glm::vec3(0.8f * u(rng) - 0.4f, 0.5f * h, 0.8f * u(rng) - 0.4f);
        const glm::vec3 up = std::abs(glm::dot(glm::normalize(target - eye), glm::vec3(0, 1, 0))) > 0.95f
                                 ? glm::vec3(1, 0, 0)
                                 : glm::vec3(0, 1, 0);
        if (i % 5 == 4 && i % 4 != 2)
            cams.push_back(Camera::orthographic(eye, target, up, 0.5f + 2.5f * u(rng), 96, 80));
        else
            cams.push_back(Camera::look_at(eye, target, up, 40.0f + 40.0f * u(rng), 96, 80));
    }
    return cams;
}

}  // namespace

TEST(Sxmpvo, AConvexShellIsOrderedWithoutTheABufferAndStaysExact) {
    // The slab over a flat patch (Table 1's plane) is convex: a ray leaves it once, so the A-buffer
    // would add nothing; SXMPVO skips it and its order must still pass the oracle from every side.
    const float h = 0.3f;
    const Shell slab = shell_of(make_plane(2.0f, 4), h);
    EXPECT_TRUE(shell_is_convex(slab));
    VisibilitySorter sorter;
    size_t covered = 0, centroid_exact = 0;
    for (const Camera& cam : slab_views(h, 17u, 40)) {
        const VisibilityOrder& o = sorter.sort(slab, cam, SortMethod::Sxmpvo);
        EXPECT_TRUE(o.stats.convex);
        EXPECT_EQ(o.stats.abuffer_fragments, 0u);
        const OrderCheck c = check_order(slab, cam, o.back_to_front);
        EXPECT_EQ(c.violating_pixels, 0u) << "eye " << cam.eye.x << "," << cam.eye.y << "," << cam.eye.z;
        covered += c.covered_pixels;
        centroid_exact += check_order(slab, cam, sorter.sort(slab, cam, SortMethod::Centroid).back_to_front)
                              .violating_pixels == 0;
    }
    EXPECT_GT(covered, 40u * 96u * 80u / 4u);
    EXPECT_LT(centroid_exact, 40u);  // the oracle can fail here: depth order is wrong in some view

    // Not convex, so the A-buffer runs: a shell with an inner surface (the sphere's), a bump in the
    // patch, two patches apart (each convex, not their union), and a bent patch.
    EXPECT_FALSE(shell_is_convex(shell_of(make_uv_sphere(1.0f, 16, 8), 0.08f)));
    TriangleMesh bumped = make_plane(2.0f, 4);
    for (glm::vec3& p : bumped.positions)
        if (glm::length(glm::vec2(p.x, p.z)) < 1e-3f) p.y += 0.02f;
    const Shell bump = shell_of(bumped, h);
    EXPECT_FALSE(shell_is_convex(bump));
    const Camera cam = Camera::look_at({1.5f, 0.9f, 1.9f}, {0, 0.05f, 0}, {0, 1, 0}, 45.0f, 96, 80);
    const VisibilityOrder& o = sorter.sort(bump, cam, SortMethod::Sxmpvo);
    EXPECT_FALSE(o.stats.convex);
    EXPECT_GT(o.stats.abuffer_fragments, 0u);
    EXPECT_EQ(check_order(bump, cam, o.back_to_front).violating_pixels, 0u);
    TriangleMesh two = make_plane(1.0f, 2), other = make_plane(1.0f, 2);
    const uint32_t base = uint32_t(two.positions.size());
    for (glm::vec3 p : other.positions) two.positions.push_back(p + glm::vec3(3.0f, 0.0f, 0.0f));
    for (glm::vec3 n : other.normals) two.normals.push_back(n);
    for (glm::vec2 t : other.uvs) two.uvs.push_back(t);
    for (uint32_t i : other.indices) two.indices.push_back(base + i);
    EXPECT_FALSE(shell_is_convex(shell_of(two, h)));
    TriangleMesh bent = make_plane(2.0f, 4);
    for (glm::vec3& p : bent.positions) p.y += 0.2f * p.x * p.x;
    EXPECT_FALSE(shell_is_convex(shell_of(bent, 0.1f)));
}
