// The Utah teapot, tessellated from Martin Newell's 32 bicubic Bezier patches (1975, public domain;
// the 306 control points as distributed in Steve Baker's teaset). The data is z-up with the base at
// z = 0; the mesh is y-up, centred on its height.
//
// Two things are added to the plain tessellation, both so that a shell over it is sound:
// - The spout and the handle are cut where they enter the body (each column of their patches is
//   re-parametrised to start on the body surface, `clearance` above it), so the surface does not
//   pierce itself the way the raw patches do; a shell over the raw teapot interpenetrates and has
//   visibility cycles.
// - Grid sizes are chosen per group of patches (rings of the body, lid and bottom share their divisions
//   around; each tube its own, so there is no T-junction) from a target edge length for the rings and
//   one within 32% of it for the tubes, counting bends as length (kBendLength), searched so that the
//   triangle count comes as close as it can to the requested one (the paper's 2142 by default).
#include <glm/geometric.hpp>
#include <glm/gtc/constants.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <map>
#include <tuple>

#include "meso/error.h"
#include "meso/mesh.h"

namespace meso {

namespace {

// clang-format off
constexpr double kVertices[306][3] = {
    {1.4, 0, 2.4}, {1.4, -0.784, 2.4}, {0.784, -1.4, 2.4}, {0, -1.4, 2.4}, {1.3375, 0, 2.53125},
    {1.3375, -0.749, 2.53125}, {0.749, -1.3375, 2.53125}, {0, -1.3375, 2.53125}, {1.4375, 0, 2.53125},
    {1.4375, -0.805, 2.53125}, {0.805, -1.4375, 2.53125}, {0, -1.4375, 2.53125}, {1.5, 0, 2.4},
    {1.5, -0.84, 2.4}, {0.84, -1.5, 2.4}, {0, -1.5, 2.4}, {-0.784, -1.4, 2.4}, {-1.4, -0.784, 2.4},
    {-1.4, 0, 2.4}, {-0.749, -1.3375, 2.53125}, {-1.3375, -0.749, 2.53125}, {-1.3375, 0, 2.53125},
    {-0.805, -1.4375, 2.53125}, {-1.4375, -0.805, 2.53125}, {-1.4375, 0, 2.53125}, {-0.84, -1.5, 2.4},
    {-1.5, -0.84, 2.4}, {-1.5, 0, 2.4}, {-1.4, 0.784, 2.4}, {-0.784, 1.4, 2.4}, {0, 1.4, 2.4},
    {-1.3375, 0.749, 2.53125}, {-0.749, 1.3375, 2.53125}, {0, 1.3375, 2.53125}, {-1.4375, 0.805, 2.53125},
    {-0.805, 1.4375, 2.53125}, {0, 1.4375, 2.53125}, {-1.5, 0.84, 2.4}, {-0.84, 1.5, 2.4}, {0, 1.5, 2.4},
    {0.784, 1.4, 2.4}, {1.4, 0.784, 2.4}, {0.749, 1.3375, 2.53125}, {1.3375, 0.749, 2.53125},
    {0.805, 1.4375, 2.53125}, {1.4375, 0.805, 2.53125}, {0.84, 1.5, 2.4}, {1.5, 0.84, 2.4}, {1.75, 0, 1.875},
    {1.75, -0.98, 1.875}, {0.98, -1.75, 1.875}, {0, -1.75, 1.875}, {2, 0, 1.35}, {2, -1.12, 1.35},
    {1.12, -2, 1.35}, {0, -2, 1.35}, {2, 0, 0.9}, {2, -1.12, 0.9}, {1.12, -2, 0.9}, {0, -2, 0.9},
    {-0.98, -1.75, 1.875}, {-1.75, -0.98, 1.875}, {-1.75, 0, 1.875}, {-1.12, -2, 1.35}, {-2, -1.12, 1.35},
    {-2, 0, 1.35}, {-1.12, -2, 0.9}, {-2, -1.12, 0.9}, {-2, 0, 0.9}, {-1.75, 0.98, 1.875},
    {-0.98, 1.75, 1.875}, {0, 1.75, 1.875}, {-2, 1.12, 1.35}, {-1.12, 2, 1.35}, {0, 2, 1.35}, {-2, 1.12, 0.9},
    {-1.12, 2, 0.9}, {0, 2, 0.9}, {0.98, 1.75, 1.875}, {1.75, 0.98, 1.875}, {1.12, 2, 1.35}, {2, 1.12, 1.35},
    {1.12, 2, 0.9}, {2, 1.12, 0.9}, {2, 0, 0.45}, {2, -1.12, 0.45}, {1.12, -2, 0.45}, {0, -2, 0.45},
    {1.5, 0, 0.225}, {1.5, -0.84, 0.225}, {0.84, -1.5, 0.225}, {0, -1.5, 0.225}, {1.5, 0, 0.15},
    {1.5, -0.84, 0.15}, {0.84, -1.5, 0.15}, {0, -1.5, 0.15}, {-1.12, -2, 0.45}, {-2, -1.12, 0.45},
    {-2, 0, 0.45}, {-0.84, -1.5, 0.225}, {-1.5, -0.84, 0.225}, {-1.5, 0, 0.225}, {-0.84, -1.5, 0.15},
    {-1.5, -0.84, 0.15}, {-1.5, 0, 0.15}, {-2, 1.12, 0.45}, {-1.12, 2, 0.45}, {0, 2, 0.45},
    {-1.5, 0.84, 0.225}, {-0.84, 1.5, 0.225}, {0, 1.5, 0.225}, {-1.5, 0.84, 0.15}, {-0.84, 1.5, 0.15},
    {0, 1.5, 0.15}, {1.12, 2, 0.45}, {2, 1.12, 0.45}, {0.84, 1.5, 0.225}, {1.5, 0.84, 0.225},
    {0.84, 1.5, 0.15}, {1.5, 0.84, 0.15}, {-1.6, 0, 2.025}, {-1.6, -0.3, 2.025}, {-1.5, -0.3, 2.25},
    {-1.5, 0, 2.25}, {-2.3, 0, 2.025}, {-2.3, -0.3, 2.025}, {-2.5, -0.3, 2.25}, {-2.5, 0, 2.25},
    {-2.7, 0, 2.025}, {-2.7, -0.3, 2.025}, {-3, -0.3, 2.25}, {-3, 0, 2.25}, {-2.7, 0, 1.8}, {-2.7, -0.3, 1.8},
    {-3, -0.3, 1.8}, {-3, 0, 1.8}, {-1.5, 0.3, 2.25}, {-1.6, 0.3, 2.025}, {-2.5, 0.3, 2.25},
    {-2.3, 0.3, 2.025}, {-3, 0.3, 2.25}, {-2.7, 0.3, 2.025}, {-3, 0.3, 1.8}, {-2.7, 0.3, 1.8},
    {-2.7, 0, 1.575}, {-2.7, -0.3, 1.575}, {-3, -0.3, 1.35}, {-3, 0, 1.35}, {-2.5, 0, 1.125},
    {-2.5, -0.3, 1.125}, {-2.65, -0.3, 0.9375}, {-2.65, 0, 0.9375}, {-2, -0.3, 0.9}, {-1.9, -0.3, 0.6},
    {-1.9, 0, 0.6}, {-3, 0.3, 1.35}, {-2.7, 0.3, 1.575}, {-2.65, 0.3, 0.9375}, {-2.5, 0.3, 1.125},
    {-1.9, 0.3, 0.6}, {-2, 0.3, 0.9}, {1.7, 0, 1.425}, {1.7, -0.66, 1.425}, {1.7, -0.66, 0.6}, {1.7, 0, 0.6},
    {2.6, 0, 1.425}, {2.6, -0.66, 1.425}, {3.1, -0.66, 0.825}, {3.1, 0, 0.825}, {2.3, 0, 2.1},
    {2.3, -0.25, 2.1}, {2.4, -0.25, 2.025}, {2.4, 0, 2.025}, {2.7, 0, 2.4}, {2.7, -0.25, 2.4},
    {3.3, -0.25, 2.4}, {3.3, 0, 2.4}, {1.7, 0.66, 0.6}, {1.7, 0.66, 1.425}, {3.1, 0.66, 0.825},
    {2.6, 0.66, 1.425}, {2.4, 0.25, 2.025}, {2.3, 0.25, 2.1}, {3.3, 0.25, 2.4}, {2.7, 0.25, 2.4},
    {2.8, 0, 2.475}, {2.8, -0.25, 2.475}, {3.525, -0.25, 2.49375}, {3.525, 0, 2.49375}, {2.9, 0, 2.475},
    {2.9, -0.15, 2.475}, {3.45, -0.15, 2.5125}, {3.45, 0, 2.5125}, {2.8, 0, 2.4}, {2.8, -0.15, 2.4},
    {3.2, -0.15, 2.4}, {3.2, 0, 2.4}, {3.525, 0.25, 2.49375}, {2.8, 0.25, 2.475}, {3.45, 0.15, 2.5125},
    {2.9, 0.15, 2.475}, {3.2, 0.15, 2.4}, {2.8, 0.15, 2.4}, {0, 0, 3.15}, {0, -0.002, 3.15}, {0.002, 0, 3.15},
    {0.8, 0, 3.15}, {0.8, -0.45, 3.15}, {0.45, -0.8, 3.15}, {0, -0.8, 3.15}, {0, 0, 2.85}, {0.2, 0, 2.7},
    {0.2, -0.112, 2.7}, {0.112, -0.2, 2.7}, {0, -0.2, 2.7}, {-0.002, 0, 3.15}, {-0.45, -0.8, 3.15},
    {-0.8, -0.45, 3.15}, {-0.8, 0, 3.15}, {-0.112, -0.2, 2.7}, {-0.2, -0.112, 2.7}, {-0.2, 0, 2.7},
    {0, 0.002, 3.15}, {-0.8, 0.45, 3.15}, {-0.45, 0.8, 3.15}, {0, 0.8, 3.15}, {-0.2, 0.112, 2.7},
    {-0.112, 0.2, 2.7}, {0, 0.2, 2.7}, {0.45, 0.8, 3.15}, {0.8, 0.45, 3.15}, {0.112, 0.2, 2.7},
    {0.2, 0.112, 2.7}, {0.4, 0, 2.55}, {0.4, -0.224, 2.55}, {0.224, -0.4, 2.55}, {0, -0.4, 2.55},
    {1.3, 0, 2.55}, {1.3, -0.728, 2.55}, {0.728, -1.3, 2.55}, {0, -1.3, 2.55}, {1.3, 0, 2.4},
    {1.3, -0.728, 2.4}, {0.728, -1.3, 2.4}, {0, -1.3, 2.4}, {-0.224, -0.4, 2.55}, {-0.4, -0.224, 2.55},
    {-0.4, 0, 2.55}, {-0.728, -1.3, 2.55}, {-1.3, -0.728, 2.55}, {-1.3, 0, 2.55}, {-0.728, -1.3, 2.4},
    {-1.3, -0.728, 2.4}, {-1.3, 0, 2.4}, {-0.4, 0.224, 2.55}, {-0.224, 0.4, 2.55}, {0, 0.4, 2.55},
    {-1.3, 0.728, 2.55}, {-0.728, 1.3, 2.55}, {0, 1.3, 2.55}, {-1.3, 0.728, 2.4}, {-0.728, 1.3, 2.4},
    {0, 1.3, 2.4}, {0.224, 0.4, 2.55}, {0.4, 0.224, 2.55}, {0.728, 1.3, 2.55}, {1.3, 0.728, 2.55},
    {0.728, 1.3, 2.4}, {1.3, 0.728, 2.4}, {0, 0, 0}, {1.5, 0, 0.15}, {1.5, 0.84, 0.15}, {0.84, 1.5, 0.15},
    {0, 1.5, 0.15}, {1.5, 0, 0.075}, {1.5, 0.84, 0.075}, {0.84, 1.5, 0.075}, {0, 1.5, 0.075}, {1.425, 0, 0},
    {1.425, 0.798, 0}, {0.798, 1.425, 0}, {0, 1.425, 0}, {-0.84, 1.5, 0.15}, {-1.5, 0.84, 0.15},
    {-1.5, 0, 0.15}, {-0.84, 1.5, 0.075}, {-1.5, 0.84, 0.075}, {-1.5, 0, 0.075}, {-0.798, 1.425, 0},
    {-1.425, 0.798, 0}, {-1.425, 0, 0}, {-1.5, -0.84, 0.15}, {-0.84, -1.5, 0.15}, {0, -1.5, 0.15},
    {-1.5, -0.84, 0.075}, {-0.84, -1.5, 0.075}, {0, -1.5, 0.075}, {-1.425, -0.798, 0}, {-0.798, -1.425, 0},
    {0, -1.425, 0}, {0.84, -1.5, 0.15}, {1.5, -0.84, 0.15}, {0.84, -1.5, 0.075}, {1.5, -0.84, 0.075},
    {0.798, -1.425, 0}, {1.425, -0.798, 0},
};
constexpr uint16_t kPatches[32][16] = {
    {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15},
    {3, 16, 17, 18, 7, 19, 20, 21, 11, 22, 23, 24, 15, 25, 26, 27},
    {18, 28, 29, 30, 21, 31, 32, 33, 24, 34, 35, 36, 27, 37, 38, 39},
    {30, 40, 41, 0, 33, 42, 43, 4, 36, 44, 45, 8, 39, 46, 47, 12},
    {12, 13, 14, 15, 48, 49, 50, 51, 52, 53, 54, 55, 56, 57, 58, 59},
    {15, 25, 26, 27, 51, 60, 61, 62, 55, 63, 64, 65, 59, 66, 67, 68},
    {27, 37, 38, 39, 62, 69, 70, 71, 65, 72, 73, 74, 68, 75, 76, 77},
    {39, 46, 47, 12, 71, 78, 79, 48, 74, 80, 81, 52, 77, 82, 83, 56},
    {56, 57, 58, 59, 84, 85, 86, 87, 88, 89, 90, 91, 92, 93, 94, 95},
    {59, 66, 67, 68, 87, 96, 97, 98, 91, 99, 100, 101, 95, 102, 103, 104},
    {68, 75, 76, 77, 98, 105, 106, 107, 101, 108, 109, 110, 104, 111, 112, 113},
    {77, 82, 83, 56, 107, 114, 115, 84, 110, 116, 117, 88, 113, 118, 119, 92},
    {120, 121, 122, 123, 124, 125, 126, 127, 128, 129, 130, 131, 132, 133, 134, 135},
    {123, 136, 137, 120, 127, 138, 139, 124, 131, 140, 141, 128, 135, 142, 143, 132},
    {132, 133, 134, 135, 144, 145, 146, 147, 148, 149, 150, 151, 68, 152, 153, 154},
    {135, 142, 143, 132, 147, 155, 156, 144, 151, 157, 158, 148, 154, 159, 160, 68},
    {161, 162, 163, 164, 165, 166, 167, 168, 169, 170, 171, 172, 173, 174, 175, 176},
    {164, 177, 178, 161, 168, 179, 180, 165, 172, 181, 182, 169, 176, 183, 184, 173},
    {173, 174, 175, 176, 185, 186, 187, 188, 189, 190, 191, 192, 193, 194, 195, 196},
    {176, 183, 184, 173, 188, 197, 198, 185, 192, 199, 200, 189, 196, 201, 202, 193},
    {203, 203, 203, 203, 206, 207, 208, 209, 210, 210, 210, 210, 211, 212, 213, 214},
    {203, 203, 203, 203, 209, 216, 217, 218, 210, 210, 210, 210, 214, 219, 220, 221},
    {203, 203, 203, 203, 218, 223, 224, 225, 210, 210, 210, 210, 221, 226, 227, 228},
    {203, 203, 203, 203, 225, 229, 230, 206, 210, 210, 210, 210, 228, 231, 232, 211},
    {211, 212, 213, 214, 233, 234, 235, 236, 237, 238, 239, 240, 241, 242, 243, 244},
    {214, 219, 220, 221, 236, 245, 246, 247, 240, 248, 249, 250, 244, 251, 252, 253},
    {221, 226, 227, 228, 247, 254, 255, 256, 250, 257, 258, 259, 253, 260, 261, 262},
    {228, 231, 232, 211, 256, 263, 264, 233, 259, 265, 266, 237, 262, 267, 268, 241},
    {269, 269, 269, 269, 278, 279, 280, 281, 274, 275, 276, 277, 270, 271, 272, 273},
    {269, 269, 269, 269, 281, 288, 289, 290, 277, 285, 286, 287, 273, 282, 283, 284},
    {269, 269, 269, 269, 290, 297, 298, 299, 287, 294, 295, 296, 284, 291, 292, 293},
    {269, 269, 269, 269, 299, 304, 305, 278, 296, 302, 303, 274, 293, 300, 301, 270},
};
// clang-format on

constexpr double kHeight = 3.15;   // z extent of the data
constexpr double kCircleK = 0.56;  // the data's quarter circles: control points (1,0) (1,k) (k,1) (0,1)

using dvec3 = glm::dvec3;

dvec3 control(int patch, int i, int j) {
    const double* p = kVertices[kPatches[patch][4 * i + j]];
    return {p[0], p[1], p[2]};
}

void bernstein(double t, double b[4], double d[4]) {
    const double s = 1.0 - t;
    b[0] = s * s * s, b[1] = 3.0 * t * s * s, b[2] = 3.0 * t * t * s, b[3] = t * t * t;
    d[0] = -3.0 * s * s, d[1] = 3.0 * s * (s - 2.0 * t), d[2] = 3.0 * t * (2.0 * s - t), d[3] = 3.0 * t * t;
}

// True when row i (i = 0 or 3) of a patch is one repeated control point (the apex of the lid and of
// the bottom).
bool collapsed_row(int patch, int i) {
    for (int j = 1; j < 4; ++j)
        if (kPatches[patch][4 * i + j] != kPatches[patch][4 * i]) return false;
    return true;
}

// Point and the surface's outward normal at (u, v). Rows of control points run along u, columns along
// v; every patch of the data is wound so that dP/dv x dP/du points out of the teapot.
dvec3 evaluate(int patch, double u, double v, dvec3* normal = nullptr) {
    const int edge = u == 0.0 ? 0 : u == 1.0 ? 3 : -1;
    double bu[4], du[4], bv[4], dv[4];
    bernstein(u, bu, du);
    bernstein(v, bv, dv);
    dvec3 p(0.0), pu(0.0), pv(0.0);
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) {
            const dvec3 c = control(patch, i, j);
            p += bu[i] * bv[j] * c;
            pu += du[i] * bv[j] * c;
            pv += bu[i] * dv[j] * c;
        }
    if (edge >= 0 && collapsed_row(patch, edge)) p = control(patch, edge, 0);  // one point, bit for bit
    if (normal) {
        const dvec3 n = glm::cross(pv, pu);
        if (glm::length(n) > 1e-9)
            *normal = glm::normalize(n);
        else  // at an apex (dP/dv vanishes): the normal of the surface just off it
            evaluate(patch, edge == 3 ? 1.0 - 1e-4 : 1e-4, v, normal);
    }
    return p;
}

// Groups of patches meshed with one grid: a ring of four around the axis, or the two halves of a tube.
struct Group {
    int first, count;
    bool ring;
    int chain;     // groups of one chain are welded end to end and share their uv along the length
    bool reverse;  // u runs against the chain's direction
    bool mirror;   // v runs clockwise seen from above, against the other rings
};
// Chains: 0 bottom-body-rim, 1 knob-lid, 2 handle, 3 spout. Order within a chain is its uv direction.
constexpr Group kGroups[] = {
    {28, 4, true, 0, false, true},    // bottom, centre to edge
    {8, 4, true, 0, true, false},     // lower body, upwards
    {4, 4, true, 0, true, false},     // upper body
    {0, 4, true, 0, true, false},     // rim, outside to inside
    {20, 4, true, 1, false, false},   // knob, apex outwards and under
    {24, 4, true, 1, false, false},   // lid, to its edge
    {12, 2, false, 2, false, false},  // handle from the upper body outwards
    {14, 2, false, 2, false, false},  // and back down into the body
    {16, 2, false, 3, false, false},  // spout from the body
    {18, 2, false, 3, false, false},  // to its tip
};
constexpr int kGroupCount = int(sizeof(kGroups) / sizeof(kGroups[0]));

// Arc length of a u or v curve of a patch and how far its tangent turns (radians).
struct CurveSize {
    double length = 0.0, turn = 0.0;
};
CurveSize curve_size(int patch, bool along_u, double fixed) {
    CurveSize c;
    auto at = [&](double t) { return along_u ? evaluate(patch, t, fixed) : evaluate(patch, fixed, t); };
    dvec3 prev = at(0.0), prev_step(0.0);
    for (int k = 1; k <= 64; ++k) {
        const dvec3 q = at(k / 64.0), step = q - prev;
        c.length += glm::length(step);
        if (glm::length(step) > 0.0 && glm::length(prev_step) > 0.0)
            c.turn +=
                std::acos(std::clamp(glm::dot(glm::normalize(step), glm::normalize(prev_step)), -1.0, 1.0));
        if (glm::length(step) > 0.0) prev_step = step;
        prev = q;
    }
    return c;
}

// The body is exactly a surface of revolution of the data's circle approximation: row i of patches
// 4..11 is radius r_i times the unit quarter circle at height z_i. Its radius at height z and angle phi:
double unit_arc_radius(double phi) {
    phi = std::fmod(std::abs(phi), glm::half_pi<double>());
    double lo = 0.0, hi = 1.0, b[4], d[4];
    for (int it = 0; it < 50; ++it) {  // angle of the arc point grows with the parameter
        const double t = 0.5 * (lo + hi);
        bernstein(t, b, d);
        const double x = b[0] + b[1] + kCircleK * b[2], y = kCircleK * b[1] + b[2] + b[3];
        (std::atan2(y, x) < phi ? lo : hi) = t;
    }
    bernstein(0.5 * (lo + hi), b, d);
    return std::hypot(b[0] + b[1] + kCircleK * b[2], kCircleK * b[1] + b[2] + b[3]);
}

double body_radius(double z, double phi) {
    for (int patch : {4, 8}) {  // upper and lower body: z falls along u on each
        const double z0 = control(patch, 0, 0).z, z1 = control(patch, 3, 0).z;
        if (z > z0 || z < z1) continue;
        double lo = 0.0, hi = 1.0;
        for (int it = 0; it < 50; ++it) {
            const double t = 0.5 * (lo + hi);
            (evaluate(patch, t, 0.0).z > z ? lo : hi) = t;
        }
        return evaluate(patch, 0.5 * (lo + hi), 0.0).x * unit_arc_radius(phi);
    }
    return 0.0;  // above the rim or below the base: nothing to clear
}

// Signed radial distance of a point outside the body, less the clearance.
double outside_body(const dvec3& p, double clearance) {
    return std::hypot(p.x, p.y) - body_radius(p.z, std::atan2(p.y, p.x)) - clearance;
}

struct Grid {
    int along = 1;   // divisions along u
    int around = 1;  // divisions along v, per patch
};

// Lengths that decide the divisions count bends as well as length: a curve needs an edge per
// kBendLength of length per radian it turns, so the spout's curled tip and the handle's flat
// cross-section get the divisions that keep them from folding.
constexpr double kBendLength = 0.3;

struct Sizes {
    double along[kGroupCount];       // arc length of each group along u (the longest of its columns)
    double around[kGroupCount];      // longest v curve of one patch
    double tube_girth[kGroupCount];  // around a whole tube (both halves)
    double along_divide[kGroupCount], around_divide[kGroupCount];  // with the bends
};

Sizes measure() {
    Sizes s{};
    for (int g = 0; g < kGroupCount; ++g) {
        const Group& G = kGroups[g];
        for (int k = 0; k <= 4; ++k) {
            const double t = k / 4.0;
            const CurveSize u = curve_size(G.first, true, t), v = curve_size(G.first, false, t);
            s.along[g] = std::max(s.along[g], u.length);
            s.around[g] = std::max(s.around[g], v.length);
            s.along_divide[g] = std::max(s.along_divide[g], u.length + kBendLength * u.turn);
            s.around_divide[g] = std::max(s.around_divide[g], v.length + kBendLength * v.turn);
        }
        s.tube_girth[g] = 2.0 * s.around[g];
    }
    return s;
}

std::array<Grid, kGroupCount> grids_for(const Sizes& s, double ring_edge, double tube_scale) {
    std::array<Grid, kGroupCount> grid;
    const double tube_edge = ring_edge * tube_scale;
    double ring_around = 0.0;
    for (int g = 0; g < kGroupCount; ++g)
        if (kGroups[g].ring) ring_around = std::max(ring_around, s.around_divide[g]);
    const int ring_div = std::max(2, int(std::lround(ring_around / ring_edge)));
    for (int chain = 2; chain <= 3; ++chain) {  // a tube's groups share their divisions around
        double around = 0.0;
        for (int g = 0; g < kGroupCount; ++g)
            if (kGroups[g].chain == chain) around = std::max(around, s.around_divide[g]);
        for (int g = 0; g < kGroupCount; ++g)
            if (kGroups[g].chain == chain) grid[g].around = std::max(2, int(std::lround(around / tube_edge)));
    }
    for (int g = 0; g < kGroupCount; ++g) {
        if (kGroups[g].ring) grid[g].around = ring_div;
        const double edge = kGroups[g].ring ? ring_edge : tube_edge;
        grid[g].along = std::max(2, int(std::lround(s.along_divide[g] / edge)));  // 1 would flatten the rim
    }
    return grid;
}

size_t triangle_count(const std::array<Grid, kGroupCount>& grid) {
    size_t n = 0;
    for (int g = 0; g < kGroupCount; ++g) {
        const Group& G = kGroups[g];
        for (int p = G.first; p < G.first + G.count; ++p) {
            n += 2 * size_t(grid[g].along) * size_t(grid[g].around);
            for (int edge : {0, 3})
                if (collapsed_row(p, edge)) n -= size_t(grid[g].around);  // a fan, not a strip
        }
    }
    return n;
}

}  // namespace

TriangleMesh make_teapot(float height, int triangles, float clearance) {
    if (!(height > 0.0f) || !(clearance >= 0.0f) || triangles < 1)
        throw Error("teapot", "height must be positive, clearance not negative, triangles at least 1");
    const double scale = double(height) / kHeight;
    const double gap = double(clearance) / scale;

    // The target edge lengths (one for the rings, one a little off it for the tubes) whose grids give
    // the triangle count closest to the one asked for; the tubes' edge stays as close to the rings' as
    // that allows. Every count is a multiple of 4 (the patches come in fours and twos).
    const Sizes sizes = measure();
    std::array<Grid, kGroupCount> best = grids_for(sizes, 1.0, 1.0);
    double best_error = 1e300;
    for (double edge = 4.0; edge > 1e-3; edge *= 0.995) {
        bool too_many = true;
        for (int k = -8; k <= 8; ++k) {
            const double tube = 1.0 + 0.04 * k;
            const auto grid = grids_for(sizes, edge, tube);
            const double n = double(triangle_count(grid));
            const double error = std::abs(n - triangles) + 1e-3 * std::abs(k);
            if (error < best_error) best_error = error, best = grid;
            too_many &= n > 4.0 * triangles;
        }
        if (too_many) break;
    }

    // uv: u goes once around each ring (quarter q of a ring covers [q/4, (q+1)/4]), a quarter of that
    // around each tube (seamless for a u tiling that is a multiple of 4; whole turns would make the
    // tubes' tiles five times narrower than the body's); v follows the grid along a chain. Rings use the
    // body chain's length as unit, so the texture keeps one density over body, lid and bottom; tubes
    // scale v by their girth so their tiles keep the aspect of the body's.
    double chain_length[4] = {0, 0, 0, 0}, start[kGroupCount];
    for (int g = 0; g < kGroupCount; ++g) {
        start[g] = chain_length[kGroups[g].chain];
        chain_length[kGroups[g].chain] += sizes.along[g];
    }
    double ring_girth = 0.0, chain_girth[4] = {0, 0, 0, 0};
    for (int g = 0; g < kGroupCount; ++g) {
        if (kGroups[g].ring) ring_girth = std::max(ring_girth, 4.0 * sizes.around[g]);
        chain_girth[kGroups[g].chain] = std::max(chain_girth[kGroups[g].chain], sizes.tube_girth[g]);
    }
    const double body_length = chain_length[0];

    // Patches meeting along an edge evaluate its points from different Bernstein weights (the bottom's
    // rings run the other way), so equal points can differ in the last bits: snap each new point to
    // one within a tolerance, found through a hash of cells twice the tolerance wide.
    const double tolerance = 1e-6 * kHeight;
    std::map<std::array<int64_t, 3>, std::vector<dvec3>> cells;
    auto snap = [&](dvec3 p) {
        const auto cell = [&](const dvec3& q) {
            return std::array<int64_t, 3>{int64_t(std::floor(q.x / (2 * tolerance))),
                                          int64_t(std::floor(q.y / (2 * tolerance))),
                                          int64_t(std::floor(q.z / (2 * tolerance)))};
        };
        const auto c = cell(p);
        for (int dx = -1; dx <= 1; ++dx)
            for (int dy = -1; dy <= 1; ++dy)
                for (int dz = -1; dz <= 1; ++dz) {
                    auto it = cells.find({c[0] + dx, c[1] + dy, c[2] + dz});
                    if (it == cells.end()) continue;
                    for (const dvec3& q : it->second)
                        if (glm::length(q - p) <= tolerance) return q;
                }
        cells[c].push_back(p);
        return p;
    };

    TriangleMesh m;
    std::map<std::tuple<float, float, float, float, float>, uint32_t> index;
    auto vertex = [&](dvec3 p, const dvec3& n, double tu, double tv) {
        p = snap(p);
        const glm::vec3 q{float(p.x * scale), float((p.z - 0.5 * kHeight) * scale), float(-p.y * scale)};
        const glm::vec2 uv{float(tu), float(tv)};
        auto [it, inserted] =
            index.emplace(std::make_tuple(q.x, q.y, q.z, uv.x, uv.y), uint32_t(m.positions.size()));
        if (inserted) {
            m.positions.push_back(q);
            m.normals.push_back(glm::normalize(glm::vec3(float(n.x), float(n.z), float(-n.y))));
            m.uvs.push_back(uv);
        }
        return it->second;
    };

    for (int g = 0; g < kGroupCount; ++g) {
        const Group& G = kGroups[g];
        const int nu = best[g].along, nv = best[g].around;
        const double v_unit = G.ring ? body_length : body_length * 4.0 * chain_girth[G.chain] / ring_girth;
        for (int p = G.first; p < G.first + G.count; ++p) {
            const int side = p - G.first;
            // Per column: the u interval kept (the part outside the body, for the handle and spout).
            std::vector<double> u0(size_t(nv) + 1, 0.0), u1(size_t(nv) + 1, 1.0);
            if (!G.ring)
                for (int j = 0; j <= nv; ++j) {
                    const double v = double(j) / nv;
                    auto f = [&](double u) { return outside_body(evaluate(p, u, v), gap); };
                    for (int end = 0; end < 2; ++end) {
                        const double inner = end == 0 ? 0.0 : 1.0;
                        if (f(inner) >= 0.0) continue;
                        double lo = inner, hi = 1.0 - inner;  // f(lo) < 0 <= f(hi)
                        if (f(hi) < 0.0) {
                            char text[96];
                            std::snprintf(text, sizeof text,
                                          "clearance %g leaves nothing of the spout or handle outside it",
                                          double(clearance));
                            throw Error("teapot", text);
                        }
                        for (int it = 0; it < 60; ++it) {
                            const double mid = 0.5 * (lo + hi);
                            (f(mid) < 0.0 ? lo : hi) = mid;
                        }
                        (end == 0 ? u0 : u1)[size_t(j)] = hi;
                    }
                }
            std::vector<uint32_t> id((size_t(nu) + 1) * (size_t(nv) + 1));
            for (int i = 0; i <= nu; ++i)
                for (int j = 0; j <= nv; ++j) {
                    const double v = double(j) / nv;
                    const double a = u0[size_t(j)], b = u1[size_t(j)];
                    // End points exact (0 and 1 stay 0 and 1), so neighbouring patches weld.
                    const double u = i == 0 ? a : i == nu ? b : a + (b - a) * double(i) / nu;
                    dvec3 n;
                    const dvec3 x = evaluate(p, u, v, &n);
                    const double along = G.reverse ? 1.0 - double(i) / nu : double(i) / nu;
                    const double tv = (start[g] + along * sizes.along[g]) / v_unit;
                    const double tu = !G.ring    ? (side + v) / 8.0
                                      : G.mirror ? (4.0 - side - v) / 4.0
                                                 : (side + v) / 4.0;
                    id[size_t(i) * (size_t(nv) + 1) + size_t(j)] = vertex(x, n, tu, tv);
                }
            for (int i = 0; i < nu; ++i)
                for (int j = 0; j < nv; ++j) {
                    auto at = [&](int a, int b) {
                        return id[size_t(i + a) * (size_t(nv) + 1) + size_t(j + b)];
                    };
                    // dP/dv x dP/du is outward: (00, 01, 11) and (00, 11, 10) wind counter-clockwise.
                    const uint32_t q00 = at(0, 0), q01 = at(0, 1), q11 = at(1, 1), q10 = at(1, 0);
                    for (auto t :
                         {std::array<uint32_t, 3>{q00, q01, q11}, std::array<uint32_t, 3>{q00, q11, q10}}) {
                        const glm::vec3 &A = m.positions[t[0]], &B = m.positions[t[1]],
                                        &C = m.positions[t[2]];
                        if (A == B || B == C || A == C) continue;  // the apex fans
                        m.indices.insert(m.indices.end(), t.begin(), t.end());
                    }
                }
        }
    }
    return m;
}

}  // namespace meso
