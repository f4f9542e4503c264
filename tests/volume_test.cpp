#include <gtest/gtest.h>
#include <tbb/global_control.h>
#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>

#include "meso/error.h"
#include "meso/volume.h"

using namespace meso;

namespace {
// A 2x2x2 block; (x, y) columns, z = 0 bottom, z = 1 top; its levels by the paper's filter.
Volume block(glm::vec4 bottom[4], glm::vec4 top[4]) {
    Volume v = make_volume(2, 2, 2, "block");
    v.filter = MipFilter::Paper;
    for (int c = 0; c < 4; ++c) {
        v.levels[0].rgba[v.levels[0].index(c % 2, c / 2, 0)] = bottom[c];
        v.levels[0].rgba[v.levels[0].index(c % 2, c / 2, 1)] = top[c];
    }
    build_mip_pyramid(v);
    return v;
}
void expect_vec4_near(glm::vec4 a, glm::vec4 b, float eps) {
    for (int i = 0; i < 4; ++i) EXPECT_NEAR(a[i], b[i], eps) << "component " << i;
}
}  // namespace

TEST(MipFilter, CombinesLayersTopOverBottomThenAveragesColumns) {
    glm::vec4 red(1, 0, 0, 0.5f), blue(0, 0, 1, 0.5f);
    glm::vec4 bottom[4] = {blue, blue, blue, blue}, top[4] = {red, red, red, red};
    Volume v = block(bottom, top);
    ASSERT_EQ(v.level_count(), 2);
    const VolumeLevel& l1 = v.levels[1];
    EXPECT_EQ(l1.nx * l1.ny * l1.nz, 1);
    EXPECT_FLOAT_EQ(l1.layer_length, 2.0f);
    // a = 1 - (1 - 0.5)(1 - 0.5); premultiplied colour 0.5 red + 0.5 * 0.5 blue, over a = 0.75.
    expect_vec4_near(l1.rgba[0], glm::vec4(0.5f / 0.75f, 0, 0.25f / 0.75f, 0.75f), 1e-6f);
}

TEST(MipFilter, EmissionOfTheBottomLayerIsSeenThroughTheTop) {
    Volume v = make_volume(2, 2, 2, "glow");
    v.filter = MipFilter::Paper;
    VolumeLevel& l = v.levels[0];
    l.emission.assign(8, glm::vec3(0.0f));
    for (int c = 0; c < 4; ++c) {
        l.rgba[l.index(c % 2, c / 2, 1)] = glm::vec4(1, 1, 1, 0.25f);  // top: a quarter opaque, emits 1
        l.emission[l.index(c % 2, c / 2, 1)] = glm::vec3(1.0f);
        l.emission[l.index(c % 2, c / 2, 0)] = glm::vec3(c == 0 ? 2.0f : 0.0f);  // one bottom voxel emits 2
    }
    build_mip_pyramid(v);
    // Per column: 1 + (1 - 0.25) * bottom; then the mean of the 4 columns.
    EXPECT_NEAR(v.levels[1].emission[0].x, (1.0 + 0.75 * 2.0 + 3 * 1.0) / 4.0, 1e-6);
}

TEST(MipFilter, AveragesOpaqueAndEmptyColumnsIntoSemiTransparency) {
    glm::vec4 empty(0.3f, 0.3f, 0.3f, 0), green(0, 1, 0, 1);
    glm::vec4 bottom[4] = {green, empty, empty, empty}, top[4] = {empty, empty, empty, empty};
    Volume v = block(bottom, top);
    // One opaque column of four: alpha 1/4, colour weighted by opacity is pure green.
    expect_vec4_near(v.levels[1].rgba[0], glm::vec4(0, 1, 0, 0.25f), 1e-6f);
    // A top layer that is opaque hides the bottom's colour.
    glm::vec4 white(1, 1, 1, 1);
    glm::vec4 b2[4] = {green, green, green, green}, t2[4] = {white, white, white, white};
    expect_vec4_near(block(b2, t2).levels[1].rgba[0], glm::vec4(1, 1, 1, 1), 1e-6f);
    // Nothing at all stays transparent.
    glm::vec4 b3[4] = {empty, empty, empty, empty};
    EXPECT_FLOAT_EQ(block(b3, b3).levels[1].rgba[0].w, 0.0f);
}

TEST(MipFilter, UniformMediumKeepsItsExtinctionAtEveryLevelWithEitherFilter) {
    for (const MipFilter filter : {MipFilter::Paper, MipFilter::Matched}) {
        TextureContext ctx;
        ctx.thickness = 0.4f;
        ctx.filter = filter;
        Volume v = make_texture("uniform:sigma=2:size=16", ctx);
        EXPECT_EQ(v.filter, filter);
        const double a0 = v.levels[0].rgba[0].w;
        EXPECT_NEAR(a0, 1.0 - std::exp(-2.0 * 0.4 / 16), 1e-7);
        ASSERT_EQ(v.level_count(), 5);
        for (int k = 0; k < v.level_count(); ++k) {
            const VolumeLevel& l = v.levels[size_t(k)];
            // L_k = 2^k L0: alpha at level k is 1 - (1 - a0)^(2^k).
            EXPECT_FLOAT_EQ(l.layer_length, float(1 << k));
            for (const auto& t : l.rgba) EXPECT_NEAR(t.w, 1.0 - std::pow(1.0 - a0, double(1 << k)), 1e-5);
        }
    }
}

namespace {
// 16x16x8: strands standing in every fourth column of x and y, opacity a in every layer, colour by
// height; clear elsewhere.
Volume strands(float a, MipFilter filter) {
    Volume v = make_volume(16, 16, 8, "strands");
    v.filter = filter;
    VolumeLevel& l = v.levels[0];
    for (int z = 0; z < 8; ++z)
        for (int y = 0; y < 16; y += 4)
            for (int x = 0; x < 16; x += 4)
                l.rgba[l.index(x, y, z)] = glm::vec4(float(z) / 8.0f, 0.5f, 0.2f, a);
    build_mip_pyramid(v);
    return v;
}
// What a ray straight down column (x, y) of level l lets through (the product of 1 - alpha).
double column_transmittance(const VolumeLevel& l, int x, int y) {
    double T = 1.0;
    for (int z = 0; z < l.nz; ++z) T *= 1.0 - double(l.rgba[l.index(x, y, z)].w);
    return T;
}
}  // namespace

TEST(MipFilter, MatchedLevelsLetThroughWhatTheColumnsTheyCoverLetThrough) {
    // Each column of a matched level lets through the mean of what the level-0 columns it covers let
    // through (computed here from level 0), and its top layer's colour is what the rays it stops see
    // first. The paper's filter spreads the strands' matter over the gaps between them, and lets
    // through far less.
    const float a = 0.6f;
    const Volume matched = strands(a, MipFilter::Matched), paper = strands(a, MipFilter::Paper);
    const VolumeLevel& l0 = matched.levels[0];
    ASSERT_EQ(matched.level_count(), 5);
    for (int k = 1; k < matched.level_count(); ++k) {
        const VolumeLevel& l = matched.levels[size_t(k)];
        const int f = l0.nx / l.nx, fz = l0.nz / l.nz;
        for (int y = 0; y < l.ny; ++y)
            for (int x = 0; x < l.nx; ++x) {
                double truth = 0.0, stopped = 0.0, seen = 0.0;
                for (int sy = y * f; sy < (y + 1) * f; ++sy)
                    for (int sx = x * f; sx < (x + 1) * f; ++sx) {
                        truth += column_transmittance(l0, sx, sy) / double(f * f);
                        double T = 1.0;  // the top layer of level k: level 0's top fz layers
                        for (int z = l0.nz - 1; z >= l0.nz - fz; --z) {
                            const glm::vec4 t = l0.rgba[l0.index(sx, sy, z)];
                            seen += T * double(t.w) * double(t.x), stopped += T * double(t.w), T *= 1.0 - t.w;
                        }
                    }
                EXPECT_NEAR(column_transmittance(l, x, y), truth, 1e-5) << "level " << k;
                if (stopped > 0.0) {
                    EXPECT_NEAR(l.rgba[l.index(x, y, l.nz - 1)].x, seen / stopped, 1e-5);
                }
            }
    }
    const double truth2 = 15.0 / 16.0 + std::pow(1.0 - a, 8.0) / 16.0;
    EXPECT_NEAR(column_transmittance(matched.levels[2], 0, 0), truth2, 1e-5);
    EXPECT_LT(column_transmittance(paper.levels[2], 0, 0), truth2 - 0.1);
}

TEST(MipFilter, MatchedNormalsAreAsLongAsTheNormalsTheyStandForAgree) {
    // A slab (opaque below w = 1/2): every normal points up, so level 1's does, at unit length.
    Volume slab = make_volume(8, 8, 8, "slab");
    for (int z = 0; z < 4; ++z)
        for (int y = 0; y < 8; ++y)
            for (int x = 0; x < 8; ++x)
                slab.levels[0].rgba[slab.levels[0].index(x, y, z)] = glm::vec4(1, 1, 1, 1);
    build_mip_pyramid(slab);
    const VolumeLevel& s1 = slab.levels[1];
    const glm::vec3 up = s1.normals[s1.index(1, 1, 1)];
    EXPECT_NEAR(up.z, 1.0f, 1e-5f);
    EXPECT_NEAR(glm::length(up), 1.0f, 1e-5f);
    // Strands: level 0's normals point every way round each strand, so a voxel of level 2 holding a
    // whole strand has a short normal; the paper's (the filtered alpha's gradient) is unit or zero.
    const Volume matched = strands(0.6f, MipFilter::Matched), paper = strands(0.6f, MipFilter::Paper);
    const VolumeLevel& m2 = matched.levels[2];
    EXPECT_LT(glm::length(m2.normals[m2.index(1, 1, 1)]), 0.2f);
    for (const glm::vec3& n : m2.normals) EXPECT_LE(glm::length(n), 1.0f + 1e-6f);
    const glm::vec3 pn = paper.levels[2].normals[paper.levels[2].index(1, 1, 1)];
    EXPECT_TRUE(pn == glm::vec3(0.0f) || std::abs(glm::length(pn) - 1.0f) < 1e-5f);
}

TEST(MipFilter, MatchedNormalsAreThoseOfWhatTheRaysFromTheTopSee) {
    // A semi-transparent slab (w < 1/2, thinning upwards: its normals point up) under an opaque roof
    // over the columns x < 2. Level 2's voxel (0, 0, 0) covers the slab under the roof and in the open:
    // its normal is the open slab's, up, whatever lies under the roof, where no ray from the top reaches.
    // (Summed gradients, the rule before, turned and shortened it by the blob.)
    auto scene = [](bool hidden_blob) {
        Volume v = make_volume(8, 8, 8, "roof");
        VolumeLevel& l = v.levels[0];
        for (int z = 0; z < 8; ++z)
            for (int y = 0; y < 8; ++y)
                for (int x = 0; x < 8; ++x) {
                    float a = z < 4 ? 0.5f - 0.1f * float(z) : 0.0f;
                    if (z >= 6 && x < 2) a = 1.0f;                                       // the roof
                    if (hidden_blob && x == 0 && (z == 1 || z == 2) && y < 3) a = 1.0f;  // under it
                    l.rgba[l.index(x, y, z)] = glm::vec4(0.7f, 0.7f, 0.7f, a);
                }
        build_mip_pyramid(v);
        return v.levels[2].normals[v.levels[2].index(0, 0, 0)];
    };
    const glm::vec3 plain = scene(false), blob = scene(true);
    EXPECT_GT(plain.z, 0.9f);
    EXPECT_NEAR(blob.x, plain.x, 1e-6f);
    EXPECT_NEAR(blob.y, plain.y, 1e-6f);
    EXPECT_NEAR(blob.z, plain.z, 1e-6f);
}

TEST(MipFilter, ClearBlackVoxelsNextToMatterTakeItsColour) {
    // Trilinear sampling mixes straight colours: a clear neighbour left black would darken a surface.
    Volume v = make_volume(4, 4, 4, "bleed");
    VolumeLevel& l = v.levels[0];
    l.rgba[l.index(1, 1, 1)] = glm::vec4(0.8f, 0.6f, 0.4f, 0.5f);
    l.rgba[l.index(3, 3, 3)] = glm::vec4(0.0f, 0.0f, 1.0f, 0.0f);  // a clear voxel given a colour keeps it
    build_mip_pyramid(v);
    expect_vec4_near(v.levels[0].rgba[v.levels[0].index(2, 1, 1)], glm::vec4(0.8f, 0.6f, 0.4f, 0.0f), 1e-6f);
    expect_vec4_near(v.levels[0].rgba[v.levels[0].index(0, 0, 0)], glm::vec4(0.8f, 0.6f, 0.4f, 0.0f), 1e-6f);
    expect_vec4_near(v.levels[0].rgba[v.levels[0].index(3, 3, 3)], glm::vec4(0.0f, 0.0f, 1.0f, 0.0f), 1e-6f);
    expect_vec4_near(v.levels[0].rgba[v.levels[0].index(1, 3, 3)], glm::vec4(0.0f), 0.0f);  // far from matter
}

TEST(VolumeSampling, WrapsInUvAndClampsInW) {
    Volume v = make_volume(4, 2, 2, "t");
    VolumeLevel& l = v.levels[0];
    for (int z = 0; z < 2; ++z)
        for (int y = 0; y < 2; ++y)
            for (int x = 0; x < 4; ++x) l.rgba[l.index(x, y, z)] = glm::vec4(float(x), float(y), float(z), 1);
    // Halfway between the last and first columns (u = 0): the mean of x = 3 and x = 0.
    EXPECT_NEAR(sample_rgba(l, {0.0f, 0.25f, 0.25f}).x, 1.5f, 1e-6f);
    EXPECT_NEAR(sample_rgba(l, {1.0f, 0.25f, 0.25f}).x, 1.5f, 1e-6f);
    EXPECT_NEAR(sample_rgba(l, {-3.0f, 0.25f, 0.25f}).x, 1.5f, 1e-6f);
    EXPECT_NEAR(sample_rgba(l, {0.375f, 0.25f, 0.25f}).x, 1.0f, 1e-6f);  // a voxel centre
    // w clamps: below the first centre and above the last there is no blending with the other side.
    EXPECT_NEAR(sample_rgba(l, {0.375f, 0.25f, 0.0f}).z, 0.0f, 1e-6f);
    EXPECT_NEAR(sample_rgba(l, {0.375f, 0.25f, 1.0f}).z, 1.0f, 1e-6f);
    EXPECT_NEAR(sample_rgba(l, {0.375f, 0.25f, 0.5f}).z, 0.5f, 1e-6f);
}

TEST(VolumeNormals, PointOutOfDenseMatter) {
    Volume v = make_volume(4, 4, 8, "slab");
    VolumeLevel& l = v.levels[0];
    for (int z = 0; z < 4; ++z)  // dense below w = 0.5
        for (int y = 0; y < 4; ++y)
            for (int x = 0; x < 4; ++x) l.rgba[l.index(x, y, z)] = glm::vec4(1, 1, 1, 1);
    compute_alpha_normals(l);
    EXPECT_NEAR(glm::dot(l.normals[l.index(1, 2, 3)], glm::vec3(0, 0, 1)), 1.0f, 1e-6f);
    EXPECT_EQ(l.normals[l.index(1, 2, 0)], glm::vec3(0.0f));  // flat inside: no orientation
}

TEST(VolumeNormals, MatterJustInsideItsSurfaceTakesTheSurfacesOrientation) {
    // Dense below w = 0.5 (layers 0..7 of 16): layers 6 and 5 are flat to the central difference but
    // within 3 voxels of the surface, so they face up like it; layer 3 is deep inside and has none; an
    // empty layer far above stays without orientation too.
    Volume v = make_volume(4, 4, 16, "slab");
    VolumeLevel& l = v.levels[0];
    for (int z = 0; z < 8; ++z)
        for (int y = 0; y < 4; ++y)
            for (int x = 0; x < 4; ++x) l.rgba[l.index(x, y, z)] = glm::vec4(1, 1, 1, 1);
    compute_alpha_normals(l);
    for (int z : {7, 6, 5})
        EXPECT_NEAR(glm::dot(l.normals[l.index(2, 1, z)], glm::vec3(0, 0, 1)), 1.0f, 1e-6f) << z;
    EXPECT_EQ(l.normals[l.index(2, 1, 3)], glm::vec3(0.0f));
    EXPECT_EQ(l.normals[l.index(2, 1, 12)], glm::vec3(0.0f));
}

TEST(TextureGenerators, TreesStayBelowTheTopLayerAndInsideTheTileWhenAsked) {
    TextureContext ctx;
    const Volume v = make_texture("trees:res=64:depth=16:count=6:inside=1:crown=0.2", ctx);
    const VolumeLevel& l = v.base();
    double top = 0, rim = 0, crowns = 0;
    for (int y = 0; y < l.ny; ++y)
        for (int x = 0; x < l.nx; ++x) {
            top += l.rgba[l.index(x, y, l.nz - 1)].w;
            for (int z = 0; z < l.nz; ++z) {
                const float a = l.rgba[l.index(x, y, z)].w;
                crowns += a;
                if (x == 0 || y == 0 || x == l.nx - 1 || y == l.ny - 1) rim += a;
            }
        }
    EXPECT_GT(crowns, 100.0);
    EXPECT_EQ(top, 0.0);  // the crowns end below the top layer: none is cut flat there
    EXPECT_EQ(rim, 0.0);  // nor at the tile's edges
    // Foliage is a medium: in one tree no voxel is more opaque than `density` but the trunk's bark.
    const Volume one = make_texture("trees:res=64:depth=16:count=1:density=0.4", ctx);
    size_t denser = 0, foliage = 0;
    for (const auto& t : one.base().rgba) denser += t.w > 0.4f + 1e-6f, foliage += t.w > 0.2f;
    EXPECT_GT(foliage, 500u);
    EXPECT_LT(denser, 300u);
}

TEST(TextureGenerators, DeterministicForASpecAndSeedSensitive) {
    TextureContext ctx;
    Volume a = make_texture("fur:res=32:depth=16:density=0.3:seed=3", ctx),
           b = make_texture("fur:res=32:depth=16:density=0.3:seed=3", ctx);
    Volume c = make_texture("fur:res=32:depth=16:density=0.3:seed=4", ctx);
    EXPECT_EQ(a.base().nx, 32);
    EXPECT_EQ(a.base().nz, 16);
    EXPECT_TRUE(a.base().rgba == b.base().rgba);
    EXPECT_FALSE(a.base().rgba == c.base().rgba);
    double covered = 0;
    for (int y = 0; y < 32; ++y)
        for (int x = 0; x < 32; ++x) covered += a.base().rgba[a.base().index(x, y, 0)].w > 0;
    for (const auto& t : a.base().rgba)
        for (int i = 0; i < 4; ++i) ASSERT_TRUE(t[i] >= 0.0f && t[i] <= 1.0f);
    // Roots cover roughly `density` (0.3) of the base layer.
    EXPECT_GT(covered / 1024.0, 0.15);
    EXPECT_LT(covered / 1024.0, 0.6);
}

TEST(TextureGenerators, RefuseAbsurdSizesAndUnknownNames) {
    TextureContext ctx;
    EXPECT_THROW(make_texture("fur:res=100000:depth=100000", ctx), Error);
    EXPECT_THROW(make_volume(100000, 100000, 100000, "x"), Error);
    EXPECT_THROW(make_texture("nebula", ctx), Error);
    EXPECT_THROW(make_texture("fur:hair=2", ctx), Error);
}

namespace {
Volume gen(const std::string& spec) {
    TextureContext ctx;
    ctx.thickness = 0.1f;
    return make_texture(spec, ctx);
}
const glm::vec4& texel(const Volume& v, int x, int y, int z) {
    return v.base().rgba[v.base().index(x, y, z)];
}
}  // namespace

TEST(TextureGenerators, EveryGeneratorIsDeterministicSizedAndInRange) {
    for (const std::string& name : texture_generator_names()) {
        const std::string spec = name == "uniform" ? name : name + ":res=32:depth=16";
        Volume a = gen(spec), b = gen(spec);
        EXPECT_TRUE(a.base().rgba == b.base().rgba) << name;
        if (name != "uniform") {
            EXPECT_EQ(a.base().nx, 32) << name;
            EXPECT_EQ(a.base().nz, 16) << name;
        }
        size_t empty = 0, solid = 0;
        for (const auto& t : a.base().rgba) {
            for (int c = 0; c < 4; ++c) ASSERT_TRUE(t[c] >= 0.0f && t[c] <= 1.0f) << name;
            empty += t.w<0.01f, solid += t.w> 0.99f;
        }
        const size_t n = a.base().voxel_count();
        EXPECT_LT(empty, n) << name << " is empty";
        if (a.opaque_hint) {
            EXPECT_GT(double(empty + solid), 0.8 * double(n)) << name << " is not mostly opaque/empty";
        }
        EXPECT_GT(a.level_count(), 1) << name;
        auto params = texture_generator_params(name);
        if (std::any_of(params.begin(), params.end(), [](const ParamInfo& p) { return p.key == "seed"; })) {
            EXPECT_FALSE(gen(spec + ":seed=9").base().rgba == a.base().rgba) << name << " ignores its seed";
        }
    }
}

TEST(TextureGenerators, EveryLevelIsTheSameWhateverTheThreadCount) {
    // Same inputs, same volume: every generator at 1 and 2 threads, all levels (the mip filter's sums
    // too), texels and normals to the bit.
    auto same = [](const auto& a, const auto& b) {
        return a.size() == b.size() &&
               (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(a[0])) == 0);
    };
    std::vector<std::string> specs{"clouds:res=128:depth=32:coverage=0.35"};  // Figure 1's
    for (const std::string& name : texture_generator_names())
        specs.push_back(name == "uniform" ? name : name + ":res=64:depth=32");
    for (const std::string& spec : specs) {
        const std::string& name = spec;
        Volume one, two;
        {
            tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
            one = gen(spec);
        }
        {
            tbb::global_control c(tbb::global_control::max_allowed_parallelism, 2);
            two = gen(spec);
        }
        ASSERT_EQ(one.levels.size(), two.levels.size()) << name;
        for (size_t k = 0; k < one.levels.size(); ++k) {
            EXPECT_TRUE(same(one.levels[k].rgba, two.levels[k].rgba)) << name << " level " << k;
            EXPECT_TRUE(same(one.levels[k].normals, two.levels[k].normals)) << name << " level " << k;
            EXPECT_TRUE(same(one.levels[k].emission, two.levels[k].emission)) << name << " level " << k;
        }
    }
}

TEST(TextureGenerators, ChainLinksInterlock) {
    // Flat link centred at x = 16, standing link at x = 48 (res 64), both on the line y = 32, z = 16.
    // Walking from either link's centre towards the other, the first metal met is the *other* link,
    // whose end passes through this link's hole; only then this link's own wire.
    Volume v = gen("chain");
    ASSERT_TRUE(v.opaque_hint);
    auto first_two = [&](int from, int step) {
        std::vector<float> reds;
        for (int x = from;; x += step) {
            int wx = (x + 64) % 64;
            const glm::vec4& t = texel(v, wx, 32, 16);
            if (t.w > 0.5f && (reds.empty() || std::abs(reds.back() - t.x) > 1e-3f)) reds.push_back(t.x);
            if (reds.size() == 2 || std::abs(x - from) > 64) break;
        }
        return reds;
    };
    const float flat = 0.72f, standing = 0.72f * 0.92f;
    EXPECT_EQ(texel(v, 16, 32, 16).w, 0.0f);  // the flat link's hole
    auto from_flat = first_two(16, +1), from_standing = first_two(48, -1);
    ASSERT_EQ(from_flat.size(), 2u);
    ASSERT_EQ(from_standing.size(), 2u);
    EXPECT_NEAR(from_flat[0], standing, 1e-3f);
    EXPECT_NEAR(from_flat[1], flat, 1e-3f);
    EXPECT_NEAR(from_standing[0], flat, 1e-3f);
    EXPECT_NEAR(from_standing[1], standing, 1e-3f);
}

TEST(TextureGenerators, WeaveGoesOverAndUnder) {
    Volume v = gen("weave:res=64:depth=32:threads=4");
    const float spacing = 16.0f;
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) {
            int x = int((float(j) + 0.5f) * spacing), y = int((float(i) + 0.5f) * spacing);
            int top = 31;
            while (top > 0 && texel(v, x, y, top).w < 0.5f) --top;
            // Thread i along u is on top where i + j is even (red), thread j along v otherwise.
            const bool u_on_top = (i + j) % 2 == 0;
            EXPECT_NEAR(texel(v, x, y, top).x, u_on_top ? 0.75f : 0.9f, 0.05f) << i << "," << j;
        }
}

TEST(TextureGenerators, CloudsAreSemiTransparentAndCoverAboutTheirFraction) {
    for (double cover : {0.3, 0.7}) {
        Volume v = gen("clouds:res=64:depth=16:coverage=" + std::to_string(cover));
        size_t cloudy = 0, partial = 0, total = 0;
        float max_alpha = 0;
        for (int y = 0; y < 64; ++y)
            for (int x = 0; x < 64; ++x) {
                cloudy += texel(v, x, y, 8).w > 0.0f;  // the middle of the layer
                for (int z = 0; z < 16; ++z) {
                    float a = texel(v, x, y, z).w;
                    max_alpha = std::max(max_alpha, a);
                    partial += a > 0.0f && a < 0.35f;
                    total += a > 0.0f;
                }
            }
        EXPECT_LE(max_alpha, 0.35f + 1e-6f);
        EXPECT_GT(double(partial), 0.5 * double(total));
        EXPECT_NEAR(double(cloudy) / (64.0 * 64.0), cover, 0.05);
        // Nothing below the layer's bottom (0.15) or above its top (0.85).
        for (int y = 0; y < 64; ++y)
            for (int x = 0; x < 64; ++x) EXPECT_EQ(texel(v, x, y, 0).w + texel(v, x, y, 15).w, 0.0f);
    }
}

TEST(TextureGenerators, FogAndTheRedMediumFollowTheirClosedForms) {
    TextureContext ctx;
    ctx.thickness = 0.2f;
    Volume fog = make_texture("fog:res=4:depth=16:sigma=5:falloff=0.25", ctx);
    for (int z = 0; z < 16; ++z) {
        double w = (z + 0.5) / 16.0;
        EXPECT_NEAR(texel(fog, 1, 2, z).w, 1.0 - std::exp(-5.0 * std::exp(-w / 0.25) * 0.2 / 16.0), 1e-6);
    }
    Volume red = make_texture("ellipsoids:res=32:depth=16:sigma=3:count=2", ctx);
    size_t medium = 0, solid = 0;
    for (const auto& t : red.base().rgba) {
        medium += std::abs(t.w - (1.0 - std::exp(-3.0 * 0.2 / 16.0))) < 1e-6;
        solid += t.w > 0.99f;
    }
    EXPECT_GT(medium, red.base().voxel_count() / 2);
    EXPECT_GT(solid, 0u);
}

TEST(VolumePacking, RGB9E5KeepsEmissionWithinHalfAStepOfItsLargestChannel) {
    // Values of the form m 2^(e - 24) with m <= 511 are exact in RGB9_E5 (GL's layout: mantissas in
    // bits 0-8, 9-17, 18-26, the exponent biased by 15 in 27-31); any other within half a step of the
    // largest channel's exponent; zero, negative and NaN channels are zero; too large clamps to 65408.
    EXPECT_EQ(pack_rgb9e5({1.0f, 0.0f, 0.0f}), 256u | 16u << 27);
    EXPECT_EQ(unpack_rgb9e5(256u | 16u << 27), glm::vec3(1.0f, 0.0f, 0.0f));
    EXPECT_EQ(unpack_rgb9e5(pack_rgb9e5({0.75f, 0.5f, 0.125f})), glm::vec3(0.75f, 0.5f, 0.125f));
    EXPECT_EQ(pack_rgb9e5(glm::vec3(0.0f)), 0u);
    EXPECT_EQ(unpack_rgb9e5(pack_rgb9e5({-1.0f, NAN, 2.0f})), glm::vec3(0.0f, 0.0f, 2.0f));
    EXPECT_EQ(unpack_rgb9e5(pack_rgb9e5(glm::vec3(1e9f))), glm::vec3(65408.0f));
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(0.0f, 1.0f), scale(-12.0f, 12.0f);
    for (int i = 0; i < 20000; ++i) {
        const glm::vec3 e = glm::vec3(u(rng), u(rng), u(rng)) * std::exp2(scale(rng));
        const glm::vec3 d = unpack_rgb9e5(pack_rgb9e5(e));
        const float m = std::max({e.x, e.y, e.z});
        for (int c = 0; c < 3; ++c)
            ASSERT_LE(std::abs(d[c] - e[c]), m / 512.0f) << e.x << " " << e.y << " " << e.z;
    }
}

TEST(VolumePacking, APackedLevelHoldsItsTexelsIn8And16Bits) {
    // pack_volume frees the floats; what the words hold is the float texel to half a step: colour of 8
    // bits, alpha of 16, the normal of 127 (its length kept: the matched filter's coherence).
    TextureContext ctx;
    ctx.thickness = 0.1f;
    Volume v = make_texture("clouds:res=16:depth=8", ctx);
    const Volume floats = v;
    pack_volume(v);
    ASSERT_EQ(v.level_count(), floats.level_count());
    EXPECT_NE(v.revision, floats.revision);
    for (int k = 0; k < v.level_count(); ++k) {
        const VolumeLevel &p = v.levels[size_t(k)], &f = floats.levels[size_t(k)];
        ASSERT_TRUE(p.packed() && p.rgba.empty() && p.normals.empty());
        ASSERT_EQ(p.words.size(), f.voxel_count());
        for (size_t i = 0; i < f.voxel_count(); ++i) {
            const glm::vec4 c = texel_rgba(p.words[i]);
            const glm::vec3 n = texel_normal(p.words[i]);
            for (int j = 0; j < 3; ++j) {
                ASSERT_NEAR(c[j], f.rgba[i][j], 0.5f / 255.0f + 1e-6f);
                ASSERT_NEAR(n[j], f.normals[i][j], 0.5f / 127.0f + 1e-6f);
            }
            ASSERT_NEAR(c.w, f.rgba[i].w, 0.5f / 65535.0f + 1e-7f);
        }
    }
    EXPECT_LE(volume_bytes(v) * 3, volume_bytes(floats));  // 8 bytes a voxel against 28
    // The pyramid rebuilt from a packed volume (another filter, as meso filter-check does) comes back
    // packed, from level 0's words.
    v.filter = MipFilter::Paper;
    build_mip_pyramid(v);
    EXPECT_TRUE(v.levels[0].packed() && v.levels.back().packed());
    EXPECT_EQ(v.level_count(), floats.level_count());
    // Nothing to pack without normals: a clear error, the volume untouched.
    Volume bare = make_volume(4, 4, 4, "bare");
    EXPECT_THROW(pack_volume(bare), Error);
    EXPECT_FALSE(bare.levels[0].packed());
    EXPECT_EQ(bare.levels[0].rgba.size(), 64u);
}

TEST(VolumeMip, SmoothLevelsCountTheLevelsThatLoseNoDetail) {
    // A uniform medium loses nothing at any level (1 - (1 - a)^2 per halving, exactly what a level
    // holds); fur's strands of a voxel or two are gone at level 1; a checkerboard of single voxels too;
    // large smooth blobs keep their opacity for a few levels. The matched filter reads that many levels
    // finer (finer_levels), the paper's filter none.
    TextureContext ctx;
    ctx.thickness = 0.1f;
    const Volume uniform = make_texture("uniform:sigma=20:size=16", ctx);
    EXPECT_EQ(smooth_levels(uniform), uniform.level_count() - 1);
    EXPECT_EQ(uniform.finer_levels, 1.0f + float(uniform.level_count() - 1));
    const Volume fur = make_texture("fur:res=32:depth=16", ctx);
    EXPECT_EQ(smooth_levels(fur), 0);
    EXPECT_EQ(fur.finer_levels, 1.0f);
    Volume packed = uniform;
    pack_volume(packed);  // the same from the words
    EXPECT_EQ(smooth_levels(packed), uniform.level_count() - 1);
    Volume checker = make_volume(16, 16, 16, "checker");
    for (int z = 0; z < 16; ++z)
        for (int y = 0; y < 16; ++y)
            for (int x = 0; x < 16; ++x)
                checker.levels[0].rgba[checker.levels[0].index(x, y, z)] =
                    glm::vec4(0.5f, 0.5f, 0.5f, (x + y + z) % 2 ? 0.8f : 0.0f);
    build_mip_pyramid(checker);
    EXPECT_EQ(smooth_levels(checker), 0);
    Volume blobs = make_volume(32, 32, 32, "blobs");  // one ball 12 voxels across, soft-edged
    for (int z = 0; z < 32; ++z)
        for (int y = 0; y < 32; ++y)
            for (int x = 0; x < 32; ++x) {
                const float r = glm::length(glm::vec3(x, y, z) - glm::vec3(15.5f)) / 6.0f;
                blobs.levels[0].rgba[blobs.levels[0].index(x, y, z)] =
                    glm::vec4(0.5f, 0.5f, 0.5f, 0.3f * std::exp(-r * r));
            }
    build_mip_pyramid(blobs);
    EXPECT_GE(smooth_levels(blobs), 2);
    blobs.filter = MipFilter::Paper;
    build_mip_pyramid(blobs);
    EXPECT_EQ(blobs.finer_levels, 0.0f);
}
