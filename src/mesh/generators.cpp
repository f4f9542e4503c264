// Parametric base meshes. All are wound counter-clockwise seen from outside (outward normals), y up.
#include <glm/geometric.hpp>
#include <glm/gtc/constants.hpp>

#include <algorithm>
#include <cmath>
#include <map>

#include "meso/error.h"
#include "meso/mesh.h"

namespace meso {

namespace {

// A (rows+1) x (cols+1) grid of vertices; `cell_ok(r)` tells whether row r's quads are split in two
// triangles (false on a pole row, which gets one triangle per cell).
template <typename Pos>
TriangleMesh grid_mesh(int rows, int cols, Pos pos, bool poles) {
    TriangleMesh m;
    for (int r = 0; r <= rows; ++r)
        for (int c = 0; c <= cols; ++c) {
            m.positions.push_back(pos(r, c));
            m.uvs.push_back(glm::vec2(float(c) / float(cols), 1.0f - float(r) / float(rows)));
        }
    auto id = [&](int r, int c) { return uint32_t(r * (cols + 1) + c); };
    for (int r = 0; r < rows; ++r)
        for (int c = 0; c < cols; ++c) {
            uint32_t a = id(r, c), b = id(r + 1, c), cc = id(r + 1, c + 1), d = id(r, c + 1);
            if (!(poles && r == rows - 1)) m.indices.insert(m.indices.end(), {a, cc, b});
            if (!(poles && r == 0)) m.indices.insert(m.indices.end(), {a, d, cc});
        }
    compute_normals(m);
    return m;
}

}  // namespace

TriangleMesh make_uv_sphere(float radius, int segments, int rings) {
    const float pi = glm::pi<float>();
    return grid_mesh(
        rings, segments,
        [&](int r, int c) {
            float theta = pi * float(r) / float(rings),
                  phi = 2.0f * pi * float(c % segments) / float(segments);
            if (r == 0) return glm::vec3(0.0f, radius, 0.0f);
            if (r == rings) return glm::vec3(0.0f, -radius, 0.0f);
            return radius * glm::vec3(std::sin(theta) * std::cos(phi), std::cos(theta),
                                      std::sin(theta) * std::sin(phi));
        },
        true);
}

TriangleMesh make_cylinder(float radius, float height, int segments, int rings) {
    const float pi = glm::pi<float>();
    return grid_mesh(
        rings, segments,
        [&](int r, int c) {
            float phi = 2.0f * pi * float(c % segments) / float(segments);
            return glm::vec3(radius * std::cos(phi), 0.5f * height - height * float(r) / float(rings),
                             radius * std::sin(phi));
        },
        false);
}

// A surface of revolution about y, open at both ends: radius(y) = profile(s), s in [0, 1] bottom to top.
template <typename Profile>
TriangleMesh make_revolution(float height, int segments, int rings, Profile profile) {
    const float pi = glm::pi<float>();
    return grid_mesh(
        rings, segments,
        [&](int r, int c) {
            float s = 1.0f - float(r) / float(rings);  // rows run top to bottom
            float phi = 2.0f * pi * float(c % segments) / float(segments);
            float radius = profile(s);
            return glm::vec3(radius * std::cos(phi), height * (s - 0.5f), radius * std::sin(phi));
        },
        false);
}

TriangleMesh make_vase(float height, int segments, int rings) {
    return make_revolution(height, segments, rings, [&](float s) {
        // A bulb low down, a narrow neck, a lip that flares out again; smooth everywhere.
        float bulb = std::exp(-((s - 0.32f) / 0.24f) * ((s - 0.32f) / 0.24f));
        float lip = std::clamp((s - 0.72f) / 0.28f, 0.0f, 1.0f);
        return height * (0.1f + 0.2f * bulb + 0.09f * lip * lip * (3.0f - 2.0f * lip));
    });
}

TriangleMesh make_creased_cylinder(float radius, float height, float depth, int segments, int rings) {
    if (rings % 2) ++rings;  // a row of vertices exactly on the crease
    return make_revolution(height, segments, rings, [&](float s) {
        return radius * (1.0f - depth * (1.0f - std::abs(2.0f * s - 1.0f)));
    });
}

TriangleMesh make_torus(float major_radius, float minor_radius, int segments, int sides) {
    const float pi = glm::pi<float>();
    // Rows run around the tube (v), columns around the main axis (u).
    TriangleMesh m = grid_mesh(
        sides, segments,
        [&](int r, int c) {
            float u = 2.0f * pi * float(c % segments) / float(segments);
            float v = 2.0f * pi * float(r % sides) / float(sides);
            float w = major_radius + minor_radius * std::cos(v);
            return glm::vec3(w * std::cos(u), minor_radius * std::sin(v), w * std::sin(u));
        },
        false);
    // grid_mesh's winding assumes rows go against the second tangent; the torus' rows go with it.
    for (size_t t = 0; t < m.triangle_count(); ++t) std::swap(m.indices[3 * t + 1], m.indices[3 * t + 2]);
    compute_normals(m);
    return m;
}

TriangleMesh make_plane(float size, int cells) {
    TriangleMesh m;
    for (int j = 0; j <= cells; ++j)
        for (int i = 0; i <= cells; ++i) {
            float u = float(i) / float(cells), v = float(j) / float(cells);
            m.positions.push_back(glm::vec3((u - 0.5f) * size, 0.0f, (v - 0.5f) * size));
            m.uvs.push_back(glm::vec2(u, v));
        }
    auto id = [&](int i, int j) { return uint32_t(j * (cells + 1) + i); };
    for (int j = 0; j < cells; ++j)
        for (int i = 0; i < cells; ++i) {
            uint32_t a = id(i, j), b = id(i + 1, j), c = id(i + 1, j + 1), d = id(i, j + 1);
            m.indices.insert(m.indices.end(), {a, c, b, a, d, c});
        }
    compute_normals(m);
    return m;
}

TriangleMesh make_icosphere(float radius, int subdivisions) {
    const float t = (1.0f + std::sqrt(5.0f)) / 2.0f;
    std::vector<glm::vec3> p = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                                {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
    std::vector<uint32_t> f = {0, 11, 5,  0, 5,  1, 0, 1, 7, 0, 7,  10, 0, 10, 11, 1, 5, 9, 5, 11,
                               4, 11, 10, 2, 10, 7, 6, 7, 1, 8, 3,  9,  4, 3,  4,  2, 3, 2, 6, 3,
                               6, 8,  3,  8, 9,  4, 9, 5, 2, 4, 11, 6,  2, 10, 8,  6, 7, 9, 8, 1};
    for (auto& v : p) v = glm::normalize(v);
    for (int s = 0; s < subdivisions; ++s) {
        std::map<std::pair<uint32_t, uint32_t>, uint32_t> mid;
        auto midpoint = [&](uint32_t a, uint32_t b) {
            auto key = std::minmax(a, b);
            auto it = mid.find(key);
            if (it != mid.end()) return it->second;
            p.push_back(glm::normalize(p[a] + p[b]));
            return mid[key] = uint32_t(p.size() - 1);
        };
        std::vector<uint32_t> g;
        for (size_t i = 0; i < f.size(); i += 3) {
            uint32_t a = f[i], b = f[i + 1], c = f[i + 2];
            const uint32_t ab = midpoint(a, b);
            const uint32_t bc = midpoint(b, c);
            const uint32_t ca = midpoint(c, a);
            g.insert(g.end(), {a, ab, ca, b, bc, ab, c, ca, bc, ab, bc, ca});
        }
        f.swap(g);
    }
    TriangleMesh m;
    for (auto& v : p) m.positions.push_back(radius * v);
    m.indices = f;
    compute_normals(m);
    return m;
}

std::vector<std::string> mesh_generator_names() {
    return {"sphere", "icosphere", "plane", "cylinder", "torus", "vase", "crease", "teapot"};
}

std::vector<ParamInfo> mesh_generator_params(const std::string& name) {
    if (name == "sphere")
        return {{"radius", "1", "sphere radius"},
                {"segments", "64", "divisions around the y axis"},
                {"rings", "segments/2", "divisions from pole to pole"}};
    if (name == "icosphere")
        return {{"radius", "1", "sphere radius"}, {"subdivisions", "3", "times each face is split in 4"}};
    if (name == "plane")
        return {{"size", "2", "side length (x and z)"},
                {"cells", "4", "grid cells per side (2 triangles each)"}};
    if (name == "cylinder")
        return {{"radius", "1", "tube radius"},
                {"height", "2", "tube length along y"},
                {"segments", "20", "divisions around y"},
                {"rings", "3", "divisions along y"}};
    if (name == "torus")
        return {{"major", "1", "distance from the centre to the tube's axis"},
                {"minor", "0.35", "tube radius"},
                {"segments", "48", "divisions around y"},
                {"sides", "24", "divisions around the tube"}};
    if (name == "vase")
        return {{"height", "2", "height along y"},
                {"segments", "72", "divisions around y"},
                {"rings", "60", "divisions along y (72 x 60 x 2 = the paper's 8640 triangles)"}};
    if (name == "crease")
        return {{"radius", "1", "cylinder radius"},
                {"height", "2", "length along y"},
                {"depth", "0.35", "depth of the V groove at mid-height, as a fraction of the radius"},
                {"segments", "48", "divisions around y"},
                {"rings", "16", "divisions along y"}};
    if (name == "teapot")
        return {{"height", "1.6", "height along y (the lid's knob to the base)"},
                {"triangles", "2142", "triangle count to come close to (the paper's teapot: 2142)"},
                {"clearance", "0.15",
                 "gap left between the body and where the spout and handle start (keep it above the shell "
                 "thickness)"}};
    return {};
}

std::vector<ParamDoc> mesh_generator_docs(const std::string& name) {
    const std::vector<ParamInfo> keys = mesh_generator_params(name);
    ParamRangeRecorder recorder;
    try {
        generate_mesh(Params::parse(name));  // at its defaults, to record what it checks
    } catch (const Error&) {
    }
    return recorder.document(keys);
}

TriangleMesh generate_mesh(const Params& p) {
    const std::string& n = p.name();
    auto known = mesh_generator_params(n);
    if (known.empty()) {
        std::string list;
        for (auto& g : mesh_generator_names()) list += (list.empty() ? "" : ", ") + g;
        throw Error(p.spec(), "no such file or mesh generator (generators: " + list + ")");
    }
    p.check_keys(known);
    const double big = 1e6;
    if (n == "sphere") {
        int seg = p.get_int("segments", 64, 3, 4096);
        return make_uv_sphere(float(p.get_double("radius", 1, 1e-6, big)), seg,
                              p.get_int("rings", std::max(2, seg / 2), 2, 4096));
    }
    if (n == "icosphere")
        return make_icosphere(float(p.get_double("radius", 1, 1e-6, big)),
                              p.get_int("subdivisions", 3, 0, 8));
    if (n == "plane")
        return make_plane(float(p.get_double("size", 2, 1e-6, big)), p.get_int("cells", 4, 1, 4096));
    if (n == "cylinder")
        return make_cylinder(float(p.get_double("radius", 1, 1e-6, big)),
                             float(p.get_double("height", 2, 1e-6, big)), p.get_int("segments", 20, 3, 4096),
                             p.get_int("rings", 3, 1, 4096));
    if (n == "vase")
        return make_vase(float(p.get_double("height", 2, 1e-6, big)), p.get_int("segments", 72, 3, 4096),
                         p.get_int("rings", 60, 1, 4096));
    if (n == "crease")
        return make_creased_cylinder(float(p.get_double("radius", 1, 1e-6, big)),
                                     float(p.get_double("height", 2, 1e-6, big)),
                                     float(p.get_double("depth", 0.35, 0.0, 0.95)),
                                     p.get_int("segments", 48, 3, 4096), p.get_int("rings", 16, 2, 4096));
    if (n == "teapot")
        return make_teapot(float(p.get_double("height", 1.6, 1e-6, big)),
                           p.get_int("triangles", 2142, 100, 4000000),
                           float(p.get_double("clearance", 0.15, 0.0, big)));
    double major = p.get_double("major", 1, 1e-6, big);
    double minor = p.get_double("minor", 0.35, 1e-6, big);
    if (minor >= major) throw Error(p.spec(), "minor radius must be smaller than the major radius");
    return make_torus(float(major), float(minor), p.get_int("segments", 48, 3, 4096),
                      p.get_int("sides", 24, 3, 4096));
}

}  // namespace meso
