#include <glm/geometric.hpp>
#include <glm/gtc/constants.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>

#include "meso/atomic_file.h"
#include "meso/error.h"
#include "meso/mesh.h"

namespace meso {

Bounds compute_bounds(const std::vector<glm::vec3>& positions) {
    Bounds b;
    if (positions.empty()) return b;
    b.lo = b.hi = positions[0];
    for (const auto& p : positions) {
        b.lo = glm::min(b.lo, p);
        b.hi = glm::max(b.hi, p);
    }
    b.centre = 0.5f * (b.lo + b.hi);
    float r2 = 0.0f;
    for (const auto& p : positions) r2 = std::max(r2, glm::dot(p - b.centre, p - b.centre));
    b.radius = std::sqrt(r2);
    return b;
}

std::vector<glm::vec3> angle_weighted_normals(std::span<const glm::vec3> positions,
                                              std::span<const uint32_t> indices) {
    std::vector<glm::dvec3> acc(positions.size(), glm::dvec3(0.0));
    for (size_t t = 0; t + 2 < indices.size(); t += 3) {
        const uint32_t* f = &indices[t];
        glm::dvec3 p[3] = {positions[f[0]], positions[f[1]], positions[f[2]]};
        glm::dvec3 n = glm::cross(p[1] - p[0], p[2] - p[0]);
        double len = glm::length(n);
        if (!(len > 0.0)) continue;
        n /= len;
        for (int c = 0; c < 3; ++c) {
            glm::dvec3 e1 = p[(c + 1) % 3] - p[c], e2 = p[(c + 2) % 3] - p[c];
            double l1 = glm::length(e1), l2 = glm::length(e2);
            if (!(l1 > 0.0 && l2 > 0.0)) continue;
            acc[f[c]] += std::acos(std::clamp(glm::dot(e1, e2) / (l1 * l2), -1.0, 1.0)) * n;
        }
    }
    std::vector<glm::vec3> out(positions.size(), glm::vec3(0.0f));
    for (size_t v = 0; v < acc.size(); ++v) {
        double len = glm::length(acc[v]);
        if (len > 0.0) out[v] = glm::vec3(acc[v] / len);
    }
    return out;
}

void compute_normals(TriangleMesh& mesh) {
    mesh.normals = angle_weighted_normals(mesh.positions, mesh.indices);
    for (auto& n : mesh.normals)
        if (n == glm::vec3(0.0f)) n = glm::vec3(0.0f, 1.0f, 0.0f);
}

UvMode parse_uv_mode(const std::string& text) {
    if (text == "spherical") return UvMode::Spherical;
    if (text == "cylindrical") return UvMode::Cylindrical;
    if (text == "planar") return UvMode::Planar;
    if (text == "auto") return UvMode::Auto;
    throw Error("uv", "unknown mode '" + text + "' (valid: auto, spherical, cylindrical, planar)");
}

const char* to_string(UvMode mode) {
    switch (mode) {
        case UvMode::Spherical:
            return "spherical";
        case UvMode::Cylindrical:
            return "cylindrical";
        case UvMode::Planar:
            return "planar";
        case UvMode::Auto:
            return "auto";
    }
    return "?";
}

double surface_area(const TriangleMesh& m) {
    double area = 0.0;
    for (size_t t = 0; t < m.triangle_count(); ++t) {
        const glm::dvec3 a(m.positions[m.indices[3 * t]]);
        area += 0.5 * glm::length(glm::cross(glm::dvec3(m.positions[m.indices[3 * t + 1]]) - a,
                                             glm::dvec3(m.positions[m.indices[3 * t + 2]]) - a));
    }
    return area;
}

void z_up_to_y_up(TriangleMesh& mesh) {
    for (auto& p : mesh.positions) p = glm::vec3(p.x, p.z, -p.y);
    for (auto& n : mesh.normals) n = glm::vec3(n.x, n.z, -n.y);
}

void generate_uv(TriangleMesh& mesh, UvMode mode) {
    if (mode == UvMode::Auto) {
        generate_uv_atlas(mesh);
        return;
    }
    const Bounds b = compute_bounds(mesh.positions);
    const glm::vec3 ext = b.hi - b.lo;
    const float two_pi = glm::two_pi<float>();
    TriangleMesh out;
    const size_t nt = mesh.triangle_count();
    out.positions.reserve(3 * nt);
    out.uvs.reserve(3 * nt);
    if (!mesh.normals.empty()) out.normals.reserve(3 * nt);
    // Planar: the two largest extents of the box span the plane; uv keeps the aspect ratio.
    int ax0 = 0, ax1 = 1, ax2 = 2;
    if (mode == UvMode::Planar) {
        int order[3] = {0, 1, 2};
        std::sort(order, order + 3, [&](int a, int c) { return ext[a] > ext[c]; });
        ax0 = std::min(order[0], order[1]);
        ax1 = std::max(order[0], order[1]);
        ax2 = order[2];
    }
    (void)ax2;
    const float plane_scale = std::max({ext[ax0], ext[ax1], 1e-30f});
    for (size_t t = 0; t < nt; ++t) {
        glm::vec2 uv[3];
        bool angular[3] = {false, false, false};  // false where the angle is undefined (on the axis)
        for (int c = 0; c < 3; ++c) {
            glm::vec3 p = mesh.positions[mesh.indices[3 * t + c]] - b.centre;
            switch (mode) {
                case UvMode::Spherical: {
                    float r = glm::length(p);
                    float rxz = std::sqrt(p.x * p.x + p.z * p.z);
                    angular[c] = rxz > 1e-6f * std::max(r, 1e-30f);
                    uv[c].x = angular[c] ? std::atan2(p.z, p.x) / two_pi + 0.5f : 0.0f;
                    uv[c].y =
                        r > 0.0f ? std::acos(std::clamp(p.y / r, -1.0f, 1.0f)) / glm::pi<float>() : 0.5f;
                    uv[c].y = 1.0f - uv[c].y;
                    break;
                }
                case UvMode::Cylindrical: {
                    float rxz = std::sqrt(p.x * p.x + p.z * p.z);
                    angular[c] = rxz > 1e-6f * std::max(b.radius, 1e-30f);
                    uv[c].x = angular[c] ? std::atan2(p.z, p.x) / two_pi + 0.5f : 0.0f;
                    uv[c].y = ext.y > 0.0f ? (p.y + b.centre.y - b.lo.y) / ext.y : 0.5f;
                    break;
                }
                case UvMode::Planar: {
                    glm::vec3 q = p + b.centre - b.lo;
                    uv[c] = glm::vec2(q[ax0], q[ax1]) / plane_scale;
                    angular[c] = true;
                    break;
                }
                case UvMode::Auto:
                    break;  // generate_uv_atlas, above
            }
        }
        if (mode != UvMode::Planar) {
            // Unwrap across the seam: bring all angular corners within half a turn of the first one.
            int ref = -1;
            for (int c = 0; c < 3; ++c)
                if (angular[c] && ref < 0) ref = c;
            if (ref >= 0) {
                for (int c = 0; c < 3; ++c) {
                    if (!angular[c]) continue;
                    float d = uv[c].x - uv[ref].x;
                    if (d > 0.5f) uv[c].x -= 1.0f;
                    if (d < -0.5f) uv[c].x += 1.0f;
                }
                // A corner on the axis (a pole) takes the mean angle of the others.
                float sum = 0.0f;
                int count = 0;
                for (int c = 0; c < 3; ++c)
                    if (angular[c]) sum += uv[c].x, ++count;
                for (int c = 0; c < 3; ++c)
                    if (!angular[c]) uv[c].x = sum / float(count);
            }
        }
        for (int c = 0; c < 3; ++c) {
            uint32_t v = mesh.indices[3 * t + c];
            out.positions.push_back(mesh.positions[v]);
            if (!mesh.normals.empty()) out.normals.push_back(mesh.normals[v]);
            out.uvs.push_back(uv[c]);
            out.indices.push_back(uint32_t(3 * t + c));
        }
    }
    mesh = std::move(out);
}

void validate(const TriangleMesh& mesh, const std::string& what) {
    for (size_t v = 0; v < mesh.positions.size(); ++v) {
        const glm::vec3& p = mesh.positions[v];
        if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
            throw Error(what, "vertex " + std::to_string(v) + " has a non-finite coordinate");
    }
    for (size_t v = 0; v < mesh.uvs.size(); ++v)
        if (!std::isfinite(mesh.uvs[v].x) || !std::isfinite(mesh.uvs[v].y))
            throw Error(what, "vertex " + std::to_string(v) + " has a non-finite texture coordinate");
    if (mesh.indices.size() % 3 != 0) throw Error(what, "index count is not a multiple of 3");
    for (uint32_t i : mesh.indices)
        if (i >= mesh.positions.size()) throw Error(what, "triangle index out of range");
    if (!mesh.uvs.empty() && mesh.uvs.size() != mesh.positions.size())
        throw Error(what, "uv count does not match vertex count");
    if (!mesh.normals.empty() && mesh.normals.size() != mesh.positions.size())
        throw Error(what, "normal count does not match vertex count");
}

void save_obj(const TriangleMesh& mesh, const std::string& path) {
    write_atomically(path, [&](const std::string& tmp) {
        std::ofstream out(tmp);
        if (!out) throw Error(path, "cannot open for writing");
        out.precision(9);
        for (const auto& p : mesh.positions) out << "v " << p.x << ' ' << p.y << ' ' << p.z << '\n';
        for (const auto& t : mesh.uvs) out << "vt " << t.x << ' ' << t.y << '\n';
        for (const auto& n : mesh.normals) out << "vn " << n.x << ' ' << n.y << ' ' << n.z << '\n';
        for (size_t t = 0; t < mesh.triangle_count(); ++t) {
            out << 'f';
            for (int c = 0; c < 3; ++c) {
                uint32_t i = mesh.indices[3 * t + c] + 1;
                out << ' ' << i;
                if (mesh.has_uv() || !mesh.normals.empty()) out << '/';
                if (mesh.has_uv()) out << i;
                if (!mesh.normals.empty()) out << '/' << i;
            }
            out << '\n';
        }
        out.flush();
        if (!out) throw Error(path, "write failed");
    });
}

}  // namespace meso
