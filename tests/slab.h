// The uniform slab over a plane and its closed form (Beer-Lambert), shared by the tests of every
// renderer.
#pragma once
#include <gtest/gtest.h>
#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>

#include <cmath>
#include <string>
#include <vector>

#include "meso/camera.h"
#include "meso/mesh.h"
#include "meso/render.h"
#include "meso/shell.h"
#include "meso/visibility.h"
#include "meso/volume.h"

namespace meso::test {

struct Slab {
    float h = 0.25f;
    double sigma = 2.0;
    Shell shell;
    Volume volume;
    Slab(double sigma_, const char* extra = "") : sigma(sigma_) {
        ShellOptions o;
        o.thickness = h;
        shell = build_shell(make_plane(2.0f, 4), o);
        TextureContext ctx;
        ctx.thickness = h;
        volume = make_texture("uniform:color=1,1,1:size=8:sigma=" + std::to_string(sigma) + extra, ctx);
    }
};

inline RenderSettings unlit_settings(float unit_length, int samples) {
    RenderSettings st;
    st.unlit = true;
    st.samples = samples;
    st.base_colour = glm::vec3(0.0f);
    st.background = glm::vec4(0, 0, 0, 1);
    st.unit_length = unit_length;
    return st;
}

// Views of the slab at angles from its normal; eye off every symmetry plane.
inline std::vector<Camera> slab_views() {
    std::vector<Camera> cams;
    for (float deg : {5.0f, 30.0f, 55.0f, 72.0f}) {
        float a = glm::radians(deg);
        glm::vec3 eye = 3.0f * glm::vec3(std::sin(a) * 0.8f, std::cos(a), std::sin(a) * 0.6f);
        cams.push_back(Camera::look_at(eye, {0.05f, 0, -0.03f}, {0, 1, 0}, 35.0f, 96, 96));
    }
    return cams;
}

// The path length of pixel (x, y)'s ray between the planes y = h and y = 0, when it enters and leaves
// through the slab's top and bottom well inside its edges (|x|, |z| < 0.9).
inline bool slab_path(const Camera& cam, int x, int y, double h, double& length) {
    glm::dvec3 d(cam.ray_dir(x, y)), e(cam.ray_origin(x, y));
    double t_top = (h - e.y) / d.y, t_base = -e.y / d.y;
    glm::dvec3 a = e + t_top * d, b = e + t_base * d;
    length = t_base - t_top;
    return std::abs(a.x) < 0.9 && std::abs(a.z) < 0.9 && std::abs(b.x) < 0.9 && std::abs(b.z) < 0.9;
}

// Beer-Lambert: the pixel's colour is 1 - exp(-sigma L), L the path between the planes y = h and y = 0.
inline size_t expect_beer_lambert(const Framebuffer& fb, const Camera& cam, float h, double sigma) {
    size_t checked = 0;
    for (int y = 0; y < fb.height; ++y)
        for (int x = 0; x < fb.width; ++x) {
            double length;
            if (!slab_path(cam, x, y, h, length)) continue;
            double expected = 1.0 - std::exp(-sigma * length);
            EXPECT_NEAR(fb.at(x, y).x, expected, 1.0 / 255.0) << "pixel " << x << "," << y;
            ++checked;
        }
    return checked;
}

// `volume` (a texture of extinction `sigma` per unit, made for the slab's thickness) rendered unlit over
// the slab from every slab view: Beer-Lambert on more than 1000 pixels of each.
inline void expect_slab_beer_lambert(const Slab& slab, const Volume& volume, double sigma) {
    VisibilitySorter sorter;
    for (const Camera& cam : slab_views()) {
        const VisibilityOrder& o = sorter.sort(slab.shell, cam, SortMethod::Sxmpvo);
        Framebuffer fb;
        make_cpu_renderer()->render(
            {slab.shell, volume, cam, o.back_to_front, unlit_settings(slab.h / float(volume.base().nz), 10)},
            fb);
        EXPECT_GT(expect_beer_lambert(fb, cam, slab.h, sigma), 1000u);
    }
}

}  // namespace meso::test
