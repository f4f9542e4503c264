// What every texture read from a file shares (NRRD, PNG slices, OpenVDB, NanoVDB): the keys that say
// how samples become texels, and the axis that becomes w.
#pragma once
#include <algorithm>
#include <cctype>
#include <cmath>
#include <string>
#include <vector>

#include "meso/error.h"
#include "meso/params.h"
#include "meso/volume.h"

namespace meso::file_texture {

inline std::string lower(std::string s) {
    for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

// sigma, mode, color, up: the keys of every file texture (readers add their own).
inline const std::vector<ParamInfo>& keys() {
    static const std::vector<ParamInfo> k = {
        {"sigma", "1", "a density's extinction per object unit at 1 (integers read as [0, 1])"},
        {"mode", "density", "density (extinction, times sigma) or alpha (the alpha of a path of length L0)"},
        {"color", "1,1,1", "the albedo of a one-channel density"},
        {"up", "z", "the file's axis that becomes w, the shell's height"}};
    return k;
}

// The file's axis that becomes w (up=x|y|z; default z), and the two that become u and v in order.
inline int up_axis(const Params& p) {
    const std::string up = p.has("up") ? lower(p.get_string("up")) : "z";
    if (up == "x") return 0;
    if (up == "y") return 1;
    if (up == "z") return 2;
    throw Error(p.spec(), "up: expected x, y or z, got '" + up + "'");
}
inline int u_axis(int up) {
    return up == 0 ? 1 : 0;
}
inline int v_axis(int up) {
    return up == 2 ? 1 : 2;
}

// How a file's samples become texels.
struct Conversion {
    double sigma = 1.0;
    glm::vec3 colour{1.0f};
    bool alpha = false;  // mode=alpha
    float L0 = 0.0f;
    Conversion(const Params& p, const TextureContext& ctx, int nz) {
        sigma = p.get_double("sigma", 1.0, 0.0, 1e9);
        colour = p.get_vec3("color", glm::vec3(1.0f), 0.0f, 1.0f);
        const std::string mode = p.has("mode") ? lower(p.get_string("mode")) : "density";
        if (mode != "density" && mode != "alpha")
            throw Error(p.spec(), "mode: expected density or alpha, got '" + mode + "'");
        alpha = mode == "alpha";
        L0 = ctx.unit_length > 0.0f ? ctx.unit_length : ctx.thickness / float(nz);
    }
    // A density's alpha over a path of length L0 (or the value itself with mode=alpha).
    float alpha_of(float density) const {
        return alpha ? std::clamp(density, 0.0f, 1.0f)
                     : float(-std::expm1(-sigma * double(std::max(density, 0.0f)) * double(L0)));
    }
    // C channels (1: density, 2: grey and alpha, 3: colour of a density, 4: RGBA) to a texel.
    glm::vec4 texel(const float* c, size_t C) const {
        if (C == 4) return glm::vec4(c[0], c[1], c[2], std::clamp(c[3], 0.0f, 1.0f));
        if (C == 2) return glm::vec4(glm::vec3(c[0]), std::clamp(c[1], 0.0f, 1.0f));
        const float density = C == 3 ? std::max({c[0], c[1], c[2]}) : c[0];
        const glm::vec3 albedo = C == 3 && density > 0.0f ? glm::vec3(c[0], c[1], c[2]) / density : colour;
        return glm::vec4(glm::clamp(albedo, 0.0f, 1.0f), alpha_of(density));
    }
};

// The extinction per object unit whose path of length L0 has opacity `alpha` (what writers store as a
// density, and Conversion::alpha_of reads back); alpha 1 becomes the opacity float rounds to 1.
inline float density_of(float alpha, float L0) {
    const double a = std::clamp(double(alpha), 0.0, 1.0 - 0x1p-25);
    return float(-std::log1p(-a) / double(L0));
}

}  // namespace meso::file_texture
