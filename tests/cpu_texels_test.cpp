// The CPU renderer's caches of a texture (render/cpu/texels.h) against brute force over the public
// texels, and its fetches against the public sampling rule.
#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>

#include "meso/error.h"
#include "meso/volume.h"
#include "render/cpu/simd8.h"
#include "render/cpu/texels.h"

using namespace meso;
using namespace meso::cpu;

namespace {
Volume gen(const std::string& spec) {
    TextureContext ctx;
    ctx.thickness = 0.1f;
    return make_texture(spec, ctx);
}
}  // namespace

TEST(CpuTexels, TheRenderersFetchesFollowThePublicSamplingRule) {
    // The words' trilinear fetch (bytes lerped, then scaled) against trilinear() over what the packed
    // volume's words hold (unpacked_level): the same cell, the same weights, within the rounding of a
    // different order of operations; and the renderer reads the packed volume's own words.
    for (const char* spec : {"fur:res=32:depth=16", "clouds:res=32:depth=16", "glow:res=32:depth=16"}) {
        Volume v = gen(spec);
        pack_volume(v);
        const auto cache = build_volume_cache(v);
        std::mt19937 rng(9);
        std::uniform_real_distribution<float> u(-2.0f, 2.0f), w(-0.1f, 1.1f);
        for (size_t k = 0; k < v.levels.size(); ++k) {
            ASSERT_TRUE(v.levels[k].rgba.empty() && v.levels[k].normals.empty()) << spec;
            ASSERT_EQ(cache->levels[k].texel8.data(), v.levels[k].words.data()) << spec;
            ASSERT_TRUE(cache->levels[k].own_texel8.empty()) << spec;
            const VolumeLevel l = unpacked_level(v.levels[k]);
            for (int i = 0; i < 5000; ++i) {
                const TrilinearCell c = trilinear_cell(l, glm::vec3(u(rng), u(rng), w(rng)));
                glm::vec3 na;
                const glm::vec4 a = texel8_rgba(trilinear_bytes8(cache->levels[k], c), na),
                                b = trilinear(l.rgba, c);
                const glm::vec3 nb = trilinear(l.normals, c);
                for (int j = 0; j < 4; ++j) ASSERT_NEAR(a[j], b[j], 1e-6f) << spec << " level " << k;
                for (int j = 0; j < 3; ++j) ASSERT_NEAR(na[j], nb[j], 1e-6f) << spec << " level " << k;
            }
        }
    }
}

TEST(CpuTexels, APackedVolumeIsTheSameTexelsAsItsFloats) {
    // pack_volume keeps what the renderers read: the caches of the packed volume hold the same words,
    // bricks, tables and bits as the unpacked volume's (which packs a copy of its own).
    for (const char* spec : {"fur:res=16:depth=8", "trees:res=32:depth=16:count=2:fog=20",
                             "glow:res=16:depth=8", "rocks:res=16:depth=8"}) {
        Volume v = gen(spec);
        const auto a = build_volume_cache(v);
        const uint64_t before = v.revision;
        pack_volume(v);
        EXPECT_NE(v.revision, before) << spec;  // the caches are rebuilt on the words
        const auto b = build_volume_cache(v);
        for (size_t k = 0; k < v.levels.size(); ++k) {
            const CpuLevel &la = a->levels[k], &lb = b->levels[k];
            ASSERT_TRUE(std::equal(la.texel8.begin(), la.texel8.end(), lb.texel8.begin(), lb.texel8.end()))
                << spec << " level " << k;
            EXPECT_EQ(la.occupied, lb.occupied) << spec;
            EXPECT_EQ(la.alpha8, lb.alpha8) << spec;
            EXPECT_EQ(la.live_cells, lb.live_cells) << spec;
            EXPECT_EQ(la.dense_cells, lb.dense_cells) << spec;
            EXPECT_EQ(la.layer_rgba, lb.layer_rgba) << spec;
        }
        const size_t n = v.levels[0].words.size();
        pack_volume(v);  // packed already: nothing changes
        EXPECT_EQ(v.levels[0].words.size(), n);
    }
}

TEST(CpuTexels, OneBuildPerVolumeRevisionIsShared) {
    Volume v = gen("fur:res=16:depth=8");
    const auto a = volume_cache(v), b = volume_cache(v);
    EXPECT_EQ(a.get(), b.get());  // the same volume: the same caches while they are held
    EXPECT_EQ(&a->levels[0].texels, &v.levels[0]);
    const Volume copy = v;  // the same revision, texels of its own
    const auto c = volume_cache(copy);
    EXPECT_NE(c.get(), a.get());
    EXPECT_EQ(&c->levels[0].texels, &copy.levels[0]);
    const uint64_t before = v.revision;
    build_mip_pyramid(v);  // new texels: a new revision, new caches
    EXPECT_NE(v.revision, before);
    const auto d = volume_cache(v);
    EXPECT_NE(d.get(), a.get());
    EXPECT_EQ(d->revision, v.revision);
}

TEST(CpuTexels, LayeredBricksSampleTheLayerTableAsTheirWords) {
    // Against the trilinear cell's words: wherever a brick is layered, the table's sample (colour and
    // normal) must be the cell's, within float rounding (bytes lerped before they are scaled); fog, a uniform
    // medium and trees in fog must have layered bricks (on their coarser levels too), and trees without fog
    // none that are not empty.
    for (const char* spec : {"fog:res=16:depth=16", "uniform:size=16", "trees:res=32:depth=16:count=2:fog=20",
                             "trees:res=32:depth=16:count=2"}) {
        const Volume v = gen(spec);
        const auto cache = cpu::build_volume_cache(v);
        const bool fogless = std::string(spec) == "trees:res=32:depth=16:count=2";
        for (const cpu::CpuLevel& l : cache->levels) {
            std::mt19937 rng(7);
            std::uniform_real_distribution<float> u(-2.0f, 2.0f), w(-0.1f, 1.1f);
            size_t layered = 0;
            for (int i = 0; i < 20000; ++i) {
                const glm::vec3 p(u(rng), u(rng), w(rng));
                if (brick_at(l, p) != kBrickLayered) continue;
                ++layered;
                const TrilinearCell c = trilinear_cell(l, p);
                const LayerCell lc = layer_cell(l, p.z);
                glm::vec3 na;
                const glm::vec4 a = texel8_rgba(trilinear_bytes8(l, c), na), b = layer_rgba(l, lc);
                const glm::vec3 nb = layer_normal(l, lc);
                for (int j = 0; j < 4; ++j)
                    ASSERT_NEAR(a[j], b[j], 1e-6f) << spec << " at " << p.x << "," << p.y << "," << p.z;
                for (int j = 0; j < 3; ++j) ASSERT_NEAR(na[j], nb[j], 1e-6f) << spec;
            }
            if (&l == &cache->levels[0] || &l == &cache->levels[1]) {
                if (fogless)
                    EXPECT_EQ(layered, 0u) << spec;
                else
                    EXPECT_GT(layered, 1000u) << spec;
            }
        }
    }
}

TEST(CpuTexels, AFogOfOneColourIsFlaggedSo) {
    // Table 1's plane: its ground fog is one colour and too thin for an orientation, so level 0's layer
    // table says so (layered samples then read alpha alone); a denser fog has normals (its alpha falls
    // steeply enough with height), a textured one no single colour.
    TextureContext ctx;
    ctx.thickness = 0.3f;
    const Volume plane = make_texture("trees:res=64:depth=32:count=4:fog=0.6:inside=1", ctx);
    EXPECT_TRUE(cpu::build_volume_cache(plane)->levels[0].layer_one_colour);
    EXPECT_TRUE(cpu::build_volume_cache(plane)->levels[0].layer_no_normals);
    const Volume dense = make_texture("fog:res=8:depth=32:sigma=400", ctx);
    EXPECT_FALSE(cpu::build_volume_cache(dense)->levels[0].layer_no_normals);
    for (const bool tinted : {false, true}) {  // one colour, or a colour per layer
        Volume v = make_volume(4, 4, 8, "layers");
        VolumeLevel& l = v.levels[0];
        for (int z = 0; z < 8; ++z)
            for (int i = 0; i < 16; ++i)
                l.rgba[l.index(i % 4, i / 4, z)] =
                    glm::vec4(0.5f, tinted ? 0.1f * float(z) : 0.5f, 0.5f, 0.01f);
        build_mip_pyramid(v);
        EXPECT_EQ(cpu::build_volume_cache(v)->levels[0].layer_one_colour, !tinted);
    }
}

TEST(CpuTexels, EmptyBoxesHoldOnlyEmptyBricks) {
    // Against brute force over random boxes (u and v across tile edges and several tiles): a box said
    // empty has no point whose cell is in a non-empty brick; one around a non-empty point is not empty;
    // and some boxes are empty, or the test skips nothing. The same for dense cells (box_maybe_dense).
    for (const char* spec : {"rocks:res=64:depth=16:count=6", "fur:res=32:depth=16:density=0.05"}) {
        const Volume v = gen(spec);
        const auto cache = cpu::build_volume_cache(v);
        for (const cpu::CpuLevel& l : cache->levels) {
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
            if (&l == &cache->levels[0]) {
                EXPECT_GT(empty, 100u) << spec;
                EXPECT_GT(undense, 10u) << spec;  // boxes with matter but no surface
            }
        }
    }
}

TEST(CpuTexels, DenseCellsAreTheCellsWithACornerOfHalfAlphaOrMore) {
    // Against brute force over random points (u and v across tile edges, w past both ends): a cell's bit
    // is set exactly when one of its 8 corners (wrapped in u and v, clamped in w, as the cell reads them)
    // has alpha8 128 or more; so a clear bit never hides a sample of 0.5 or more; and both kinds occur.
    for (const char* spec :
         {"rocks:res=64:depth=16:count=6", "chain:res=32:depth=16", "statue:res=32:depth=16"}) {
        const Volume v = gen(spec);
        const auto cache = cpu::build_volume_cache(v);
        for (const cpu::CpuLevel& l : cache->levels) {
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
            if (&l == &cache->levels[0]) {
                EXPECT_GT(dense, 100u) << spec;
                EXPECT_GT(clear, 100u) << spec;
            }
        }
    }
}

TEST(CpuTexels, WordTexelsAreTheFloatTexelsIn8And16Bits) {
    // Against the float texels at random points of every level: colour within half a step of 8 bits,
    // alpha within half a step of 16, the normal within half a step of its 127, a texel without
    // orientation exactly without one, and no alpha exactly none.
    for (const char* spec : {"rocks:res=32:depth=16:count=6", "chain:res=32:depth=16", "fur:res=16:depth=8",
                             "clouds:res=32:depth=8"}) {
        const Volume v = gen(spec);
        const auto cache = cpu::build_volume_cache(v);
        for (const cpu::CpuLevel& l : cache->levels) {
            ASSERT_EQ(l.texel8.size(), l.voxel_count()) << spec;
            std::mt19937 rng(7);
            std::uniform_real_distribution<float> u(-2.0f, 2.0f), w(-0.1f, 1.1f);
            for (int i = 0; i < 5000; ++i) {
                const TrilinearCell c = trilinear_cell(l, glm::vec3(u(rng), u(rng), w(rng)));
                const cpu::Bytes8 b = trilinear_bytes8(l, c);
                const glm::vec4 c8 = cpu::texel8_rgba(b), cf = trilinear(l.texels.rgba, c);
                const glm::vec3 n8 = cpu::texel8_normal(b), nf = trilinear(l.texels.normals, c);
                for (int k = 0; k < 3; ++k) {
                    ASSERT_NEAR(c8[k], cf[k], 0.5f / 255.0f + 1e-5f) << spec;
                    ASSERT_NEAR(n8[k], nf[k], 0.5f / 127.0f + 1e-5f) << spec;
                }
                ASSERT_NEAR(c8.w, cf.w, 0.5f / 65535.0f + 1e-6f) << spec;
                if (nf == glm::vec3(0.0f)) {
                    ASSERT_EQ(n8, glm::vec3(0.0f)) << spec;
                }
                if (cf.w == 0.0f) {
                    ASSERT_EQ(c8.w, 0.0f) << spec;
                }
            }
        }
    }
}

TEST(CpuTexels, LiveCellsAreTheCellsWhoseWordsSampleAnyAlpha) {
    // Against brute force over every cell of every level: the bit is set exactly where a corner of the
    // cell (trilinear_cell's corners: u, v wrapped, w clamped) has alpha in its word; where it is
    // clear, samples in the cell read no alpha. Fur leaves clear cells inside occupied bricks.
    for (const char* spec : {"fur:res=16:depth=8", "clouds:res=16:depth=8", "rocks:res=16:depth=8"}) {
        const Volume v = gen(spec);
        const auto cache = cpu::build_volume_cache(v);
        for (const cpu::CpuLevel& l : cache->levels) {
            ASSERT_GE(l.live_cells.size() * 32, l.voxel_count()) << spec;
            size_t clear_in_occupied = 0;
            for (int z = 0; z < l.nz; ++z)
                for (int y = 0; y < l.ny; ++y)
                    for (int x = 0; x < l.nx; ++x) {
                        const glm::vec3 centre((float(x) + 0.5f) / float(l.nx),
                                               (float(y) + 0.5f) / float(l.ny),
                                               (float(z) + 0.5f) / float(l.nz));
                        const TrilinearCell c = trilinear_cell(
                            l, centre + glm::vec3(0.25f / float(l.nx), 0.25f / float(l.ny), 0.0f));
                        ASSERT_EQ(c.i000, l.index(x, y, z)) << spec;
                        bool any = false;
                        for (ptrdiff_t o : {ptrdiff_t(0), c.dx1, c.dy, c.dy + c.dx1, c.dz, c.dz + c.dx1,
                                            c.dz + c.dy, c.dz + c.dy + c.dx1})
                            any = any || (l.texel8[size_t(ptrdiff_t(c.i000) + o)] & cpu::kTexel8Alpha) != 0;
                        ASSERT_EQ(cpu::live_cell(l, c.i000), any)
                            << spec << " at " << x << "," << y << "," << z;
                        if (!any) {
                            ASSERT_EQ(cpu::texel8_rgba(trilinear_bytes8(l, c)).w, 0.0f) << spec;
                            clear_in_occupied += maybe_occupied(l, c);
                        }
                    }
            if (&l == &cache->levels[0] && std::string(spec).rfind("fur", 0) == 0) {
                EXPECT_GT(clear_in_occupied, 0u) << spec;
            }
        }
    }
}

TEST(CpuTexels, EmptyBricksSkipOnlySamplesThatAreExactlyZero) {
    // Against brute force: wherever the occupancy says "empty", the trilinear sample must be zero; and it
    // must say "empty" somewhere, or it skips nothing.
    for (const char* spec : {"fur:res=32:depth=16", "rocks:res=32:depth=16", "glow:res=32:depth=16"}) {
        const Volume v = gen(spec);
        const auto cache = cpu::build_volume_cache(v);
        for (const cpu::CpuLevel& l : cache->levels) {
            std::mt19937 rng(5);
            std::uniform_real_distribution<float> u(-2.0f, 2.0f), w(0.0f, 1.0f);
            size_t skipped = 0;
            for (int i = 0; i < 20000; ++i) {
                glm::vec3 p(u(rng), u(rng), w(rng));
                TrilinearCell c = trilinear_cell(l, p);
                if (maybe_occupied(l, c)) continue;
                ++skipped;
                ASSERT_EQ(trilinear(l.texels.rgba, c).w, 0.0f)
                    << spec << " at " << p.x << "," << p.y << "," << p.z;
                if (!l.emission.empty()) {
                    ASSERT_EQ(trilinear(l.texels.emission, c), glm::vec3(0.0f)) << spec;
                }
            }
            if (&l == &cache->levels[0]) {
                EXPECT_GT(skipped, 0u) << spec;
            }
        }
    }
}

TEST(CpuTexels, AVolumeWithoutItsPyramidIsRefusedNotRead) {
    Volume v = make_volume(4, 4, 4, "bare");  // texels, but no normals: build_mip_pyramid was not called
    try {
        build_volume_cache(v);
        FAIL() << "no error";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("no normals"), std::string::npos) << e.what();
    }
    v.levels[0].rgba.pop_back();  // fewer texels than the size says
    EXPECT_THROW(build_volume_cache(v), Error);
    build_mip_pyramid(v = make_volume(4, 4, 4, "built"));
    EXPECT_NO_THROW(build_volume_cache(v));
}

#if defined(MESO_SIMD8)
TEST(CpuTexels, EightLaneLookUpsMatchTheScalarOnesLaneByLane) {
    // cells8, bricks8, dense8 and alpha8_8 (gathers, and byte loads for few lanes) against
    // trilinear_cell, brick_at, layer_cell, dense_cell and trilinear_alpha8 on each lane, at points across
    // tile edges and past both ends of w, with some lanes off.
    for (const char* spec : {"rocks:res=64:depth=16:count=6", "trees:res=32:depth=16:count=2:fog=20"}) {
        const Volume v = gen(spec);
        const auto cache = build_volume_cache(v);
        std::mt19937 rng(13);
        std::uniform_real_distribution<float> u(-3.0f, 3.0f), w(-0.2f, 1.2f);
        std::uniform_int_distribution<unsigned> bits(1, 255);
        for (const CpuLevel& l : cache->levels) {
            for (int round = 0; round < 400; ++round) {
                alignas(32) float px[8], py[8], pz[8];
                for (int k = 0; k < 8; ++k) px[k] = u(rng), py[k] = u(rng), pz[k] = w(rng);
                const unsigned on = round % 3 ? bits(rng) : 0xffu;
                Cells8 cells;
                cells8(l, px, py, pz, cells);
                Bricks8 b;
                bricks8(l, cells, b);
                const unsigned dense = dense8(l, px, py, pz, on);
                alignas(32) float a[8];
                _mm256_store_ps(a, alpha8_8(l, px, py, pz, on));
                for (int k = 0; k < 8; ++k) {
                    const glm::vec3 p(px[k], py[k], pz[k]);
                    const uint8_t kind = brick_at(l, p);
                    ASSERT_EQ((b.empty >> k) & 1u, kind == kBrickEmpty ? 1u : 0u) << spec;
                    ASSERT_EQ((b.layered >> k) & 1u, kind == kBrickLayered ? 1u : 0u) << spec;
                    const TrilinearCell tc = trilinear_cell(l, p);
                    ASSERT_EQ(size_t(cells.i000[k]), tc.i000) << spec;
                    ASSERT_EQ(cells.dx1[k], tc.dx1) << spec;
                    ASSERT_EQ(cells.dy[k], tc.dy) << spec;
                    ASSERT_EQ(cells.dz[k], tc.dz) << spec;
                    ASSERT_EQ(cells.tx[k], tc.tx) << spec;
                    ASSERT_EQ(cells.ty[k], tc.ty) << spec;
                    ASSERT_EQ(cells.tz[k], tc.tz) << spec;
                    if (kind == kBrickLayered) {
                        const LayerCell lc = layer_cell(l, p.z);
                        ASSERT_EQ(cells.iz[k], lc.iz);
                        ASSERT_EQ(cells.iz1[k], lc.iz1);
                        ASSERT_EQ(cells.tz[k], lc.tz);
                    }
                    if (!((on >> k) & 1u)) {
                        ASSERT_EQ((dense >> k) & 1u, 0u);
                        ASSERT_EQ(a[k], 0.0f);
                        continue;
                    }
                    const TrilinearCell c = trilinear_cell(l, p);
                    ASSERT_EQ((dense >> k) & 1u, dense_cell(l, c.i000) ? 1u : 0u) << spec;
                    ASSERT_NEAR(a[k], trilinear_alpha8(l, c), 1e-6f) << spec;
                }
            }
        }
    }
}
#endif
