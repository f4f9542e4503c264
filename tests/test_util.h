// Helpers shared by the tests.
#pragma once
#include <unistd.h>
#include <glm/geometric.hpp>
#include <glm/gtc/constants.hpp>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "meso/error.h"
#include "meso/shell.h"
#include "meso/volume.h"

namespace meso::test {

// A file's bytes ("" where it cannot be read).
inline std::string slurp(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// The error a texture spec meets ("" where none).
inline std::string texture_error(const std::string& spec) {
    try {
        make_texture(spec, TextureContext{});
    } catch (const Error& e) {
        return e.what();
    }
    return "";
}

// A fresh directory under the system temp dir, removed at scope exit.
struct TempDir {
    std::filesystem::path path;
    TempDir() {
        char tmpl[] = "/tmp/meso-test-XXXXXX";
        path = ::mkdtemp(tmpl);
    }
    ~TempDir() {
        std::error_code ec;
        std::filesystem::remove_all(path, ec);
    }
    std::string operator/(const std::string& name) const { return (path / name).string(); }
};

inline const char* models() {
    return MESO_ASSIMP_MODELS;
}

// Three sticks (one tet each) on the edges of a triangle in z = 0..1, each rising from its start to its
// end, so that each lies over the next where they cross: seen from +z, 0 over 1 over 2 over 0, a
// visibility cycle no order satisfies. Stick i maps to u = (i + 0.5) / 3, so a 3-voxel texture gives
// each stick a colour of its own.
inline Shell cyclic_sticks() {
    std::vector<glm::vec3> v;
    std::vector<std::array<uint32_t, 4>> tets;
    std::vector<std::array<glm::vec3, 4>> uvw;
    glm::vec3 P[3];
    for (int i = 0; i < 3; ++i) {
        float a = glm::two_pi<float>() * float(i) / 3.0f;
        P[i] = glm::vec3(std::cos(a), std::sin(a), 0.0f);
    }
    for (int i = 0; i < 3; ++i) {
        glm::vec3 dir = P[(i + 1) % 3] - P[i];
        glm::vec3 start = P[i] - 0.35f * dir, end = P[(i + 1) % 3] + 0.35f * dir;
        glm::vec3 perp = 0.12f * glm::normalize(glm::vec3(-dir.y, dir.x, 0.0f));
        uint32_t b = uint32_t(v.size());
        v.insert(v.end(), {start + perp, start - perp, end + perp + glm::vec3(0, 0, 1.05f),
                           end - perp + glm::vec3(0, 0, 0.95f)});
        tets.push_back({b, b + 1, b + 2, b + 3});
        const glm::vec3 t((float(i) + 0.5f) / 3.0f, 0.5f, 0.5f);
        uvw.push_back({t, t, t, t});
    }
    return make_tet_shell(v, tets, uvw);
}

}  // namespace meso::test
