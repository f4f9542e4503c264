// A minified image's oracle, shared by the CPU and OpenGL renderers' tests: a checkerboard of single
// texels, whose mean (1/2) every level of its pyramid above level 0 holds exactly.
#pragma once
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>
#include <glm/vec4.hpp>

#include <string>

#include "meso/image.h"
#include "meso/scene.h"

namespace meso::test {

// A 2 x 2 plane (its shell the texture given) seen straight from above by a 96 x 96 orthographic view
// 2.4 units across, no specular, an opaque black background.
inline SceneDescription plane_from_above(const std::string& texture, float thickness) {
    SceneDescription d;
    d.mesh = "plane:size=2:cells=8";
    d.texture = texture;
    d.thickness = thickness;
    d.tiling = glm::vec2(1.0f);
    d.view.width = d.view.height = 96;
    d.view.eye = glm::vec3(0.0f, 5.0f, 0.0f);
    d.view.target = glm::vec3(0.0f);
    d.view.up = glm::vec3(0.0f, 0.0f, -1.0f);
    d.view.orthographic = true;
    d.view.ortho_height = 2.4f;
    d.render.specular = 0.0f;
    d.render.background = glm::vec4(0.0f, 0.0f, 0.0f, 1.0f);
    return d;
}

// side x side texels, black and white alternating, written to path.
inline void write_texel_checker(const std::string& path, int side) {
    Framebuffer img;
    img.resize(side, side);
    for (int y = 0; y < side; ++y)
        for (int x = 0; x < side; ++x) img.at(x, y) = glm::vec4(glm::vec3(float((x + y) % 2)), 1.0f);
    write_image(img, path);
}

// The scene with `image` as its base's texture, read at the footprint and forced to level 0, and with
// a plain white base (the lit white whose half the checker's mean is), each drawn by render(d).
struct CheckerRenders {
    Framebuffer filtered, aliased, white;
};
template <typename F>
CheckerRenders checker_renders(SceneDescription d, const std::string& image, F render) {
    CheckerRenders r;
    d.base_texture = image;
    r.filtered = render(d);
    d.render.mip_level = 0;
    r.aliased = render(d);
    d.render.mip_level = -1;
    d.base_texture.clear();
    d.render.base_colour = glm::vec3(1.0f);
    r.white = render(d);
    return r;
}

}  // namespace meso::test
