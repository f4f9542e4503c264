// The exact pinhole camera of DESIGN section 9, shared by the renderers, the A-buffer and the oracle so
// that all of them sample the same rays.
#pragma once
#include <cmath>
#include <glm/vec3.hpp>

#include "meso/mesh.h"
#include "meso/shading_math.h"

namespace meso {

struct Camera {
    glm::vec3 eye{0.0f, 0.0f, 3.0f}, target{0.0f}, up{0.0f, 1.0f, 0.0f};
    float fov_degrees = 40.0f;  // vertical
    int width = 512, height = 512;

    // Derived basis: f forward, r right, u up; aspect a = W / H, k = tan(fov / 2).
    glm::vec3 f{0.0f, 0.0f, -1.0f}, r{1.0f, 0.0f, 0.0f}, u{0.0f, 1.0f, 0.0f};
    float aspect = 1.0f, k = 0.0f;

    // Validates and derives the basis; throws Error on a degenerate set-up.
    static Camera look_at(glm::vec3 eye, glm::vec3 target, glm::vec3 up, float fov_degrees, int width,
                          int height);

    // Unit direction of the ray through the centre of pixel (i, j), j counted down from the top.
    glm::vec3 ray_dir(int i, int j) const { return shading::perspective_ray_dir(f, r, u, aspect, k, width, height, i, j); }
    // Angle subtended by one pixel at the image centre (for texture level of detail).
    float pixel_angle() const { return 2.0f * k / float(height); }
};

// Frames a bounding sphere (DESIGN section 15): target at its centre, eye on a fixed diagonal at the
// distance that fits the sphere in the field of view.
Camera frame_sphere(glm::vec3 centre, float radius, float fov_degrees, int width, int height);

// Largest image meso renders: to refuse absurd sizes before allocating.
constexpr int kMaxImageSide = 16384;
constexpr long kMaxImagePixels = 1L << 26;

// Conservative range of pixel indices whose centres a convex point set can cover; false when none.
// Points behind or very near the eye's plane make the range the whole image.
struct PixelRect {
    int x0, y0, x1, y1;  // inclusive
};
bool pixel_rect(const Camera& camera, const glm::vec3* points, int count, PixelRect& rect);

}  // namespace meso
