// The view (DESIGN section 9): a perspective pinhole or an orthographic camera, its rays through the
// pixel centres, its projection of points onto the pixel grid (written once, in project()), shared by
// the renderers, the A-buffer and the oracle so that all of them sample the same rays. A directional
// light's shadow map is an orthographic view.
#pragma once
#include <cmath>
#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include "meso/mesh.h"
#include "meso/shading_math.h"

namespace meso {

struct Camera {
    glm::vec3 eye{0.0f, 0.0f, 3.0f}, target{0.0f}, up{0.0f, 1.0f, 0.0f};
    float fov_degrees = 40.0f;  // vertical (perspective)
    int width = 512, height = 512;
    // Orthographic views: the image's height in object units (> 0); every ray has direction f and its
    // origin on the plane through the eye. 0: perspective.
    float ortho_height = 0.0f;

    // Derived basis: f forward, r right, u up; aspect a = W / H, k = tan(fov / 2).
    glm::vec3 f{0.0f, 0.0f, -1.0f}, r{1.0f, 0.0f, 0.0f}, u{0.0f, 1.0f, 0.0f};
    float aspect = 1.0f, k = 0.0f;

    // Validates and derives the basis; throws Error (naming camera/eye, camera/fov, width... as the
    // scene file's keys) on a degenerate set-up.
    static Camera look_at(glm::vec3 eye, glm::vec3 target, glm::vec3 up, float fov_degrees, int width,
                          int height);
    // The orthographic view from eye towards target whose image is ortho_height object units tall.
    static Camera orthographic(glm::vec3 eye, glm::vec3 target, glm::vec3 up, float ortho_height, int width,
                               int height);

    bool is_orthographic() const { return ortho_height > 0.0f; }
    // Unit direction of the ray through the centre of pixel (i, j), j counted down from the top.
    glm::vec3 ray_dir(int i, int j) const {
        return is_orthographic() ? f : shading::perspective_ray_dir(f, r, u, aspect, k, width, height, i, j);
    }
    // Origin of that ray: the eye (perspective), or its pixel's point of the eye's plane (orthographic).
    glm::vec3 ray_origin(int i, int j) const {
        return is_orthographic()
                   ? shading::orthographic_ray_origin(eye, r, u, aspect, ortho_height, width, height, i, j)
                   : eye;
    }
    // Angle subtended by one pixel at the image centre (perspective; for texture level of detail).
    float pixel_angle() const { return 2.0f * k / float(height); }
    // The object length a pixel spans at depth t along its ray (texture level of detail).
    float pixel_size(float t) const {
        return is_orthographic() ? ortho_height / float(height) : t * pixel_angle();
    }
};

// A point on the pixel grid: pixel coordinates with pixel centres at integers (the inverse of ray_dir
// and ray_origin), and its depth along the view axis f from the eye.
struct ScreenPoint {
    float x, y, z;
};
// Perspective: pixel centre i + 0.5 = (x / (z a k) + 1) W / 2, j + 0.5 = (1 - y / (z k)) H / 2 with x, y,
// z the point's coordinates along r, u, f from the eye (meaningful for z > 0); orthographic: the same
// with z a k and z k replaced by a h / 2 and h / 2.
inline ScreenPoint project(const Camera& c, glm::vec3 p) {
    const glm::vec3 q = p - c.eye;
    const float z = glm::dot(q, c.f);
    const float sx = c.is_orthographic() ? c.aspect * (0.5f * c.ortho_height) : z * c.aspect * c.k,
                sy = c.is_orthographic() ? 0.5f * c.ortho_height : z * c.k;
    return {(glm::dot(q, c.r) / sx + 1.0f) * 0.5f * float(c.width) - 0.5f,
            (1.0f - glm::dot(q, c.u) / sy) * 0.5f * float(c.height) - 0.5f, z};
}

// The view c turned by `degrees` about its up axis through its target, its eye `scale` times as far from
// the target (an orthographic view's height scaled alike): a turntable, an orbiting or receding camera.
Camera turned_camera(const Camera& c, float degrees, float scale = 1.0f);

// Frames a bounding sphere (DESIGN section 15): target at its centre, eye on a fixed diagonal at the
// distance that fits the sphere in the field of view.
Camera frame_sphere(glm::vec3 centre, float radius, float fov_degrees, int width, int height);

// Largest image meso renders: to refuse absurd sizes before allocating.
constexpr int kMaxImageSide = 16384;
constexpr long kMaxImagePixels = 1L << 26;

// Conservative range of pixel indices whose centres a convex point set can cover; false when none.
// A set reaching behind or very near a perspective eye's plane is clipped at a near plane a hundredth of
// its distance from the eye (what lies nearer projects far outside the view); one the eye is in or at
// covers the whole image.
struct PixelRect {
    int x0, y0, x1, y1;  // inclusive
};
bool pixel_rect(const Camera& camera, const glm::vec3* points, int count, PixelRect& rect);

}  // namespace meso
