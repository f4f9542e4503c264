#include "meso/camera.h"

#include <glm/geometric.hpp>
#include <glm/gtc/constants.hpp>
#include <glm/trigonometric.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "meso/error.h"

namespace meso {

namespace {
bool finite(glm::vec3 v) {
    return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}
// The field of view and image size every camera needs, checked before anything is derived from them.
void check_image(float fov_degrees, int width, int height) {
    if (!(fov_degrees > 0.0f && fov_degrees < 180.0f))
        throw Error(
            "camera/fov", "must be in (0, 180) degrees, got " + [&] {
                char text[32];
                std::snprintf(text, sizeof text, "%g", double(fov_degrees));
                return std::string(text);
            }());
    if (width <= 0) throw Error("width", "must be a positive integer, got " + std::to_string(width));
    if (height <= 0) throw Error("height", "must be a positive integer, got " + std::to_string(height));
    if (width > kMaxImageSide || height > kMaxImageSide || long(width) * long(height) > kMaxImagePixels)
        throw Error("width/height", std::to_string(width) + "x" + std::to_string(height) +
                                        " is too large (at most " + std::to_string(kMaxImageSide) +
                                        " per side and " + std::to_string(kMaxImagePixels) + " pixels)");
}

}  // namespace

Camera Camera::look_at(glm::vec3 eye, glm::vec3 target, glm::vec3 up, float fov_degrees, int width,
                       int height) {
    if (!finite(eye)) throw Error("camera/eye", "must be finite");
    if (!finite(target)) throw Error("camera/target", "must be finite");
    if (!finite(up)) throw Error("camera/up", "must be finite");
    check_image(fov_degrees, width, height);
    Camera c;
    c.eye = eye, c.target = target, c.up = up, c.fov_degrees = fov_degrees, c.width = width,
    c.height = height;
    glm::vec3 fwd = target - eye;
    if (!(glm::length(fwd) > 0.0f)) throw Error("camera/eye", "coincides with the target");
    c.f = glm::normalize(fwd);
    glm::vec3 right = glm::cross(c.f, up);
    if (!(glm::length(right) > 1e-6f * glm::length(up)))
        throw Error("camera/up", "is parallel to the view direction");
    c.r = glm::normalize(right);
    c.u = glm::cross(c.r, c.f);
    c.aspect = float(width) / float(height);
    c.k = std::tan(glm::radians(fov_degrees) * 0.5f);
    return c;
}

Camera Camera::orthographic(glm::vec3 eye, glm::vec3 target, glm::vec3 up, float ortho_height, int width,
                            int height) {
    if (!(ortho_height > 0.0f && std::isfinite(ortho_height)))
        throw Error("camera/ortho_height", "must be positive");
    Camera c = look_at(eye, target, up, 40.0f, width, height);  // the basis and its checks
    c.ortho_height = ortho_height;
    c.fov_degrees = 0.0f, c.k = 0.0f;  // no field of view
    return c;
}

Camera frame_sphere(glm::vec3 centre, float radius, float fov_degrees, int width, int height) {
    check_image(fov_degrees, width, height);
    const glm::vec3 diagonal = glm::normalize(glm::vec3(0.55f, 0.45f, 1.0f));
    float half = glm::radians(fov_degrees) * 0.5f;
    // Fit in the narrower of the two fields of view.
    float aspect = float(width) / float(std::max(height, 1));
    float half_narrow = aspect < 1.0f ? std::atan(std::tan(half) * aspect) : half;
    float distance = std::max(radius, 1e-6f) / std::sin(half_narrow) * 1.02f;
    return Camera::look_at(centre + distance * diagonal, centre, glm::vec3(0.0f, 1.0f, 0.0f), fov_degrees,
                           width, height);
}

Camera turned_camera(const Camera& c, float degrees, float scale) {
    const glm::vec3 axis = glm::normalize(c.up), q = c.eye - c.target;
    const float a = glm::radians(degrees), ca = std::cos(a), sa = std::sin(a);
    // Rodrigues' rotation of the eye's offset from the target.
    const glm::vec3 eye =
        c.target + scale * (q * ca + glm::cross(axis, q) * sa + axis * glm::dot(axis, q) * (1.0f - ca));
    return c.is_orthographic()
               ? Camera::orthographic(eye, c.target, c.up, c.ortho_height * scale, c.width, c.height)
               : Camera::look_at(eye, c.target, c.up, c.fov_degrees, c.width, c.height);
}

bool pixel_rect(const Camera& c, const glm::vec3* points, int count, PixelRect& rect) {
    float zmax = -INFINITY, zmin = INFINITY;
    ScreenPoint s[8];
    for (int i = 0; i < count; ++i) {
        s[i] = project(c, points[i]);
        zmax = std::max(zmax, s[i].z), zmin = std::min(zmin, s[i].z);
    }
    if (!(zmax > 0.0f)) return false;  // wholly behind the eye('s plane): no ray with t > 0 reaches it
    float px0 = INFINITY, px1 = -INFINITY, py0 = INFINITY, py1 = -INFINITY;
    auto grow = [&](const ScreenPoint& q) {
        px0 = std::min(px0, q.x), px1 = std::max(px1, q.x), py0 = std::min(py0, q.y),
        py1 = std::max(py1, q.y);
    };
    if (!c.is_orthographic() && zmin <= 1e-4f * zmax) {
        // A perspective view of points near or behind the eye's plane: clipped at a near plane z_n, the
        // part beyond it projects onto the box of its corners and its edges' crossings of the plane. The
        // part between the eye's plane and z_n lies at least D from the eye (D: a lower bound of the
        // convex set's distance, from its centre and spread), so its points are at least sqrt(D^2 -
        // z_n^2) / z_n = 100 times their depth aside, far outside any field of view below 178 degrees:
        // with z_n = D / 100 the box holds every pixel the set may cover. Where D is not positive (the
        // eye in or at the set), or the view is wider, any pixel.
        glm::vec3 centre(0.0f);
        for (int i = 0; i < count; ++i) centre += points[i] / float(count);
        float spread = 0.0f;
        for (int i = 0; i < count; ++i) spread = std::max(spread, glm::length(points[i] - centre));
        const float D = glm::length(centre - c.eye) - spread * (1.0f + 1e-5f);
        if (!(D > 0.0f) || std::max(c.aspect, 1.0f) * c.k > 50.0f) {
            rect = {0, 0, c.width - 1, c.height - 1};
            return true;
        }
        const float zn = 0.01f * D;
        for (int i = 0; i < count; ++i) {
            if (s[i].z >= zn) grow(s[i]);
            for (int j = i + 1; j < count; ++j)
                if ((s[i].z < zn) != (s[j].z < zn)) {
                    const float f = (zn - s[i].z) / (s[j].z - s[i].z);
                    grow(project(c, points[i] + f * (points[j] - points[i])));
                }
        }
    } else {
        for (int i = 0; i < count; ++i) grow(s[i]);
    }
    // Pixel centres (integers in these coordinates) inside the projected box, with a margin of 1/64 pixel
    // for rounding; the exact test happens per pixel.
    if (px1 < -1.0f || py1 < -1.0f || px0 > float(c.width) || py0 > float(c.height)) return false;
    const float m = 1.0f / 64.0f;
    rect.x0 = std::max(0, int(std::ceil(px0 - m)));
    rect.y0 = std::max(0, int(std::ceil(py0 - m)));
    rect.x1 = std::min(c.width - 1, int(std::floor(px1 + m)));
    rect.y1 = std::min(c.height - 1, int(std::floor(py1 + m)));
    return rect.x0 <= rect.x1 && rect.y0 <= rect.y1;
}

}  // namespace meso
