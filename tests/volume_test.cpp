#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>

#include "meso/error.h"
#include "meso/volume.h"

using namespace meso;

namespace {
// A 2x2x2 block; (x, y) columns, z = 0 bottom, z = 1 top.
Volume block(glm::vec4 bottom[4], glm::vec4 top[4]) {
    Volume v = make_volume(2, 2, 2, "block");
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

TEST(MipFilter, UniformMediumKeepsItsExtinctionAtEveryLevel) {
    TextureContext ctx;
    ctx.thickness = 0.4f;
    Volume v = make_texture("uniform:sigma=2:size=16", ctx);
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

TEST(VolumeSampling, LayeredBricksSampleTheLayerTableBitForBit) {
    // Against the trilinear cell: wherever a brick is layered, the table's sample (colour and normal)
    // must be the cell's exactly; fog, a uniform medium and trees in fog must have layered bricks (on
    // their coarser levels too), and trees without fog none that are not empty.
    for (const char* spec : {"fog:res=16:depth=16", "uniform:size=16", "trees:res=32:depth=16:count=2:fog=20",
                             "trees:res=32:depth=16:count=2"}) {
        Volume v = gen(spec);
        const bool fogless = std::string(spec) == "trees:res=32:depth=16:count=2";
        for (const VolumeLevel& l : v.levels) {
            std::mt19937 rng(7);
            std::uniform_real_distribution<float> u(-2.0f, 2.0f), w(-0.1f, 1.1f);
            size_t layered = 0;
            for (int i = 0; i < 20000; ++i) {
                const glm::vec3 p(u(rng), u(rng), w(rng));
                if (brick_at(l, p) != kBrickLayered) continue;
                ++layered;
                const TrilinearCell c = trilinear_cell(l, p);
                const LayerCell lc = layer_cell(l, p.z);
                const glm::vec4 a = trilinear(l.rgba, c), b = layer_rgba(l, lc);
                const glm::vec3 na = trilinear_normals(l, c), nb = layer_normal(l, lc);
                ASSERT_EQ(std::memcmp(&a, &b, sizeof a), 0)
                    << spec << " at " << p.x << "," << p.y << "," << p.z;
                ASSERT_EQ(std::memcmp(&na, &nb, sizeof na), 0) << spec;
            }
            if (&l == &v.levels[0] || &l == &v.levels[1]) {
                if (fogless)
                    EXPECT_EQ(layered, 0u) << spec;
                else
                    EXPECT_GT(layered, 1000u) << spec;
            }
        }
    }
}

TEST(VolumeSampling, AFogOfOneColourIsFlaggedSo) {
    // Table 1's plane: its ground fog is one colour and too thin for an orientation, so level 0's layer
    // table says so (layered samples then read alpha alone); a denser fog has normals (its alpha falls
    // steeply enough with height), a textured one no single colour.
    TextureContext ctx;
    ctx.thickness = 0.3f;
    const Volume plane = make_texture("trees:res=64:depth=32:count=4:fog=0.6:inside=1", ctx);
    EXPECT_TRUE(plane.base().layer_one_colour);
    EXPECT_TRUE(plane.base().layer_no_normals);
    const Volume dense = make_texture("fog:res=8:depth=32:sigma=400", ctx);
    EXPECT_FALSE(dense.base().layer_no_normals);
    for (const bool tinted : {false, true}) {  // one colour, or a colour per layer
        Volume v = make_volume(4, 4, 8, "layers");
        VolumeLevel& l = v.levels[0];
        for (int z = 0; z < 8; ++z)
            for (int i = 0; i < 16; ++i)
                l.rgba[l.index(i % 4, i / 4, z)] =
                    glm::vec4(0.5f, tinted ? 0.1f * float(z) : 0.5f, 0.5f, 0.01f);
        build_mip_pyramid(v);
        EXPECT_EQ(v.base().layer_one_colour, !tinted);
    }
}

TEST(VolumeSampling, EmptyBoxesHoldOnlyEmptyBricks) {
    // Against brute force over random boxes (u and v across tile edges and several tiles): a box said
    // empty has no point whose cell is in a non-empty brick; one around a non-empty point is not empty;
    // and some boxes are empty, or the test skips nothing. The same for dense cells (box_maybe_dense).
    for (const char* spec : {"rocks:res=64:depth=16:count=6", "fur:res=32:depth=16:density=0.05"}) {
        Volume v = gen(spec);
        for (const VolumeLevel& l : v.levels) {
            std::mt19937 rng(11);
            std::uniform_real_distribution<float> c(-3.0f, 3.0f), w(-0.2f, 1.2f), e(0.0f, 0.3f);
            size_t empty = 0, undense = 0;
            for (int i = 0; i < 3000; ++i) {
                const glm::vec3 a(c(rng), c(rng), w(rng)), size(e(rng), e(rng), e(rng) * 3.0f);
                const glm::vec3 lo = a, hi = a + size;
                std::uniform_real_distribution<float> fx(lo.x, hi.x), fy(lo.y, hi.y), fz(lo.z, hi.z);
                const bool maybe = box_maybe_occupied(l, lo, hi), dense = box_maybe_dense(l, lo, hi);
                for (int k = 0; k < 200; ++k) {
                    const glm::vec3 p(fx(rng), fy(rng), fz(rng));
                    if (dense_cell(l, trilinear_cell(l, p).i000)) {
                        ASSERT_TRUE(dense) << spec << " box at " << lo.x << "," << lo.y << "," << lo.z;
                    }
                    if (brick_at(l, p) != kBrickEmpty) {
                        ASSERT_TRUE(maybe) << spec << " box at " << lo.x << "," << lo.y << "," << lo.z;
                        break;
                    }
                }
                for (const glm::vec3 p : {lo, hi}) {
                    if (brick_at(l, p) != kBrickEmpty) {
                        ASSERT_TRUE(maybe) << spec;
                    }
                    if (dense_cell(l, trilinear_cell(l, p).i000)) {
                        ASSERT_TRUE(dense) << spec;
                    }
                }
                empty += !maybe;
                undense += !dense && maybe;
            }
            if (&l == &v.levels[0]) {
                EXPECT_GT(empty, 100u) << spec;
                EXPECT_GT(undense, 10u) << spec;  // boxes with matter but no surface
            }
        }
    }
}

TEST(VolumeSampling, DenseCellsAreTheCellsWithACornerOfHalfAlphaOrMore) {
    // Against brute force over random points (u and v across tile edges, w past both ends): a cell's bit
    // is set exactly when one of its 8 corners (wrapped in u and v, clamped in w, as the cell reads them)
    // has alpha8 128 or more; so a clear bit never hides a sample of 0.5 or more; and both kinds occur.
    for (const char* spec :
         {"rocks:res=64:depth=16:count=6", "chain:res=32:depth=16", "statue:res=32:depth=16"}) {
        Volume v = gen(spec);
        for (const VolumeLevel& l : v.levels) {
            ASSERT_EQ(l.dense_cells.size(), (l.voxel_count() + 31) / 32) << spec;
            std::mt19937 rng(3);
            std::uniform_real_distribution<float> u(-2.0f, 2.0f), w(-0.1f, 1.1f);
            size_t dense = 0, clear = 0;
            for (int i = 0; i < 20000; ++i) {
                const glm::vec3 p(u(rng), u(rng), w(rng));
                const TrilinearCell c = trilinear_cell(l, p);
                uint8_t most = 0;
                for (int dz = 0; dz < 2; ++dz)
                    for (int dy = 0; dy < 2; ++dy)
                        for (int dx = 0; dx < 2; ++dx) {
                            const int x = (c.ix + dx) % l.nx, y = (c.iy + dy) % l.ny,
                                      z = std::min(c.iz + dz, l.nz - 1);
                            most = std::max(most, l.alpha8[l.index(x, y, z)]);
                        }
                const bool bit = dense_cell(l, c.i000);
                ASSERT_EQ(bit, most >= kDenseAlpha8) << spec << " at " << p.x << "," << p.y << "," << p.z;
                if (!bit) {
                    ASSERT_LT(trilinear_alpha8(l, c), 0.5f) << spec;
                }
                dense += bit, clear += !bit;
            }
            if (&l == &v.levels[0]) {
                EXPECT_GT(dense, 100u) << spec;
                EXPECT_GT(clear, 100u) << spec;
            }
        }
    }
}

TEST(VolumeSampling, SurfaceTexelsAreTheFloatTexelsIn8Bits) {
    // Against the float texels at random points of every level: colour within half a step of 8 bits,
    // the normal within half a step of its 127, a texel without orientation exactly without one.
    for (const char* spec :
         {"rocks:res=32:depth=16:count=6", "chain:res=32:depth=16", "fur:res=16:depth=8"}) {
        Volume v = gen(spec);
        for (const VolumeLevel& l : v.levels) {
            ASSERT_EQ(l.surface8.size(), l.voxel_count()) << spec;
            std::mt19937 rng(7);
            std::uniform_real_distribution<float> u(-2.0f, 2.0f), w(-0.1f, 1.1f);
            for (int i = 0; i < 5000; ++i) {
                const TrilinearCell c = trilinear_cell(l, glm::vec3(u(rng), u(rng), w(rng)));
                glm::vec3 n8;
                const glm::vec3 c8 = trilinear_surface8(l, c, &n8);
                const glm::vec3 cf = glm::vec3(trilinear(l.rgba, c)), nf = trilinear(l.normals, c);
                for (int k = 0; k < 3; ++k) {
                    ASSERT_NEAR(c8[k], cf[k], 0.5f / 255.0f + 1e-5f) << spec;
                    ASSERT_NEAR(n8[k], nf[k], 0.5f / 127.0f + 1e-5f) << spec;
                }
                if (nf == glm::vec3(0.0f)) {
                    ASSERT_EQ(n8, glm::vec3(0.0f)) << spec;
                }
                EXPECT_EQ(trilinear_surface8(l, c, nullptr), c8);
            }
        }
    }
}

TEST(VolumeSampling, EmptyBricksSkipOnlySamplesThatAreExactlyZero) {
    // Against brute force: wherever the occupancy says "empty", the trilinear sample must be zero; and it
    // must say "empty" somewhere, or it skips nothing.
    for (const char* spec : {"fur:res=32:depth=16", "rocks:res=32:depth=16", "glow:res=32:depth=16"}) {
        Volume v = gen(spec);
        for (const VolumeLevel& l : v.levels) {
            std::mt19937 rng(5);
            std::uniform_real_distribution<float> u(-2.0f, 2.0f), w(0.0f, 1.0f);
            size_t skipped = 0;
            for (int i = 0; i < 20000; ++i) {
                glm::vec3 p(u(rng), u(rng), w(rng));
                TrilinearCell c = trilinear_cell(l, p);
                if (maybe_occupied(l, c)) continue;
                ++skipped;
                ASSERT_EQ(trilinear(l.rgba, c).w, 0.0f) << spec << " at " << p.x << "," << p.y << "," << p.z;
                if (!l.emission.empty()) {
                    ASSERT_EQ(trilinear(l.emission, c), glm::vec3(0.0f)) << spec;
                }
            }
            if (&l == &v.levels[0]) {
                EXPECT_GT(skipped, 0u) << spec;
            }
        }
    }
}
