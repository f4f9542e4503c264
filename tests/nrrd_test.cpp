// NRRD textures (src/volume/nrrd.cpp) against what wrote them: Beer-Lambert through a slab of constant
// density, the same texels from raw, gzip and either endianness, the axes, RGBA; every prefix of a file
// refused cleanly; errors naming the file and the problem.
#include <gtest/gtest.h>
#include <stb_image_write.h>
#include <zlib.h>

#include <filesystem>

#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "meso/error.h"
#include "meso/volume.h"
#include "slab.h"
#include "test_util.h"

using namespace meso;

namespace {

std::vector<uint8_t> gzip(const std::vector<uint8_t>& data) {
    z_stream z{};
    deflateInit2(&z, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY);  // (gzip, as NRRD writes it)
    std::vector<uint8_t> out(deflateBound(&z, uLong(data.size())) + 64);
    z.next_in = const_cast<uint8_t*>(data.data());
    z.avail_in = uInt(data.size());
    z.next_out = out.data();
    z.avail_out = uInt(out.size());
    deflate(&z, Z_FINISH);
    out.resize(out.size() - z.avail_out);
    deflateEnd(&z);
    return out;
}

// A NRRD file: `fields` (type, dimension, sizes, encoding, endian...) then the data.
void write_nrrd(const std::string& path, const std::string& fields, const std::vector<uint8_t>& data) {
    std::ofstream out(path, std::ios::binary);
    const std::string header = "NRRD0004\n# written by meso's tests\n" + fields + "\n";
    out.write(header.data(), std::streamsize(header.size()));
    out.write(reinterpret_cast<const char*>(data.data()), std::streamsize(data.size()));
}

std::vector<uint8_t> floats(const std::vector<float>& v) {
    std::vector<uint8_t> b(4 * v.size());
    std::memcpy(b.data(), v.data(), b.size());
    return b;
}

}  // namespace

TEST(NrrdTexture, ConstantDensityThroughASlabIsBeerLambert) {
    // A float density of 0.5 everywhere, sigma 4: extinction 2 per object unit, as the uniform slab's.
    test::TempDir dir;
    write_nrrd(dir / "d.nrrd", "type: float\ndimension: 3\nsizes: 8 8 8\nencoding: raw\nendian: little\n",
               floats(std::vector<float>(512, 0.5f)));
    test::Slab slab(2.0);
    TextureContext ctx;
    ctx.thickness = slab.h;
    const Volume v = make_texture(dir / "d.nrrd" + ":sigma=4", ctx);
    test::expect_slab_beer_lambert(slab, v, 2.0);
}

TEST(NrrdTexture, RawGzipAndEitherEndianGiveTheSameTexels) {
    test::TempDir dir;
    const int nx = 5, ny = 4, nz = 3;
    std::vector<uint8_t> little, big;
    for (int i = 0; i < nx * ny * nz; ++i) {
        const uint16_t v = uint16_t((i * 2477) % 65536);
        little.push_back(uint8_t(v & 255)), little.push_back(uint8_t(v >> 8));
        big.push_back(uint8_t(v >> 8)), big.push_back(uint8_t(v & 255));
    }
    const std::string f = "type: uint16\ndimension: 3\nsizes: 5 4 3\n";
    write_nrrd(dir / "l.nrrd", f + "encoding: raw\nendian: little\n", little);
    write_nrrd(dir / "b.nrrd", f + "encoding: gzip\nendian: big\n", gzip(big));
    // A detached header and its data file.
    {
        std::ofstream(dir / "h.nhdr") << "NRRD0004\n"
                                      << f << "encoding: raw\nendian: little\ndata file: h.raw\n";
        std::ofstream(dir / "h.raw", std::ios::binary)
            .write(reinterpret_cast<const char*>(little.data()), std::streamsize(little.size()));
    }
    TextureContext ctx;
    const Volume a = make_texture(dir / "l.nrrd" + ":mode=alpha", ctx),
                 b = make_texture(dir / "b.nrrd" + ":mode=alpha", ctx),
                 c = make_texture(dir / "h.nhdr" + ":mode=alpha", ctx);
    ASSERT_EQ(a.base().nx, nx);
    ASSERT_EQ(a.base().nz, nz);
    for (size_t i = 0; i < a.base().rgba.size(); ++i) {
        const float want = float((int(i) * 2477) % 65536) / 65535.0f;
        EXPECT_FLOAT_EQ(a.base().rgba[i].w, want) << i;
        EXPECT_EQ(a.base().rgba[i], b.base().rgba[i]) << i;
        EXPECT_EQ(a.base().rgba[i], c.base().rgba[i]) << i;
    }
    EXPECT_EQ(check_texture_spec(dir / "b.nrrd").nx, nx);  // the header alone
}

TEST(NrrdTexture, ChannelsAndTheUpAxis) {
    test::TempDir dir;
    // RGBA, channels first: voxel (x, y, z) = (x / 3, y / 2, z, 0.25 + 0.25 z) in uint8.
    std::vector<uint8_t> rgba;
    for (int z = 0; z < 2; ++z)
        for (int y = 0; y < 3; ++y)
            for (int x = 0; x < 4; ++x)
                for (const float c : {float(x) / 3.0f, float(y) / 2.0f, float(z), 0.25f + 0.25f * float(z)})
                    rgba.push_back(uint8_t(std::lround(c * 255.0f)));
    write_nrrd(dir / "c.nrrd", "type: uchar\ndimension: 4\nsizes: 4 4 3 2\nencoding: raw\n", rgba);
    const Volume v = make_texture(dir / "c.nrrd", TextureContext{});
    const VolumeLevel& l = v.base();
    ASSERT_EQ(l.nx * l.ny * l.nz, 24);
    EXPECT_NEAR(l.rgba[l.index(3, 2, 1)].x, 1.0f, 1e-6f);
    EXPECT_NEAR(l.rgba[l.index(3, 2, 1)].w, 0.5f, 1.0f / 255.0f);
    EXPECT_NEAR(l.rgba[l.index(0, 1, 0)].y, 0.5f, 1.0f / 255.0f);
    // up=x: the file's x becomes w; u and v are its y and z.
    const Volume w = make_texture(dir / "c.nrrd" + ":up=x", TextureContext{});
    EXPECT_EQ(w.base().nx, 3);
    EXPECT_EQ(w.base().ny, 2);
    EXPECT_EQ(w.base().nz, 4);
    EXPECT_EQ(w.base().rgba[w.base().index(2, 1, 3)], l.rgba[l.index(3, 2, 1)]);
}

TEST(NrrdTexture, EveryPrefixOfAFileIsRefusedCleanly) {
    test::TempDir dir;
    std::vector<uint8_t> data(2 * 3 * 4);
    for (size_t i = 0; i < data.size(); ++i) data[i] = uint8_t(i * 9);
    for (const bool gz : {false, true}) {
        const std::string path = dir / (gz ? "g.nrrd" : "r.nrrd");
        write_nrrd(
            path,
            std::string("type: uint8\ndimension: 3\nsizes: 2 3 4\nencoding: ") + (gz ? "gzip" : "raw") + "\n",
            gz ? gzip(data) : data);
        const std::string whole = test::slurp(path);
        ASSERT_NO_THROW(make_texture(path, TextureContext{}));
        for (size_t n = 0; n < whole.size(); ++n) {
            const std::string cut = dir / "cut.nrrd";
            std::ofstream(cut, std::ios::binary).write(whole.data(), std::streamsize(n));
            try {
                make_texture(cut, TextureContext{});
                ADD_FAILURE() << "a prefix of " << n << " of " << whole.size() << " bytes was read";
            } catch (const Error& e) {
                EXPECT_EQ(e.input().find("cut.nrrd") != std::string::npos, true) << e.what();
            }
        }
    }
}

TEST(NrrdTexture, ErrorsNameTheFileAndTheProblem) {
    test::TempDir dir;
    // (Found by fuzz_nrrd: a data file that is a folder was read as a file of SIZE_MAX bytes.)
    std::filesystem::create_directories(dir / "folder");
    std::ofstream(dir / "f.nhdr") << "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 1 1 1\nencoding: raw\n"
                                     "data file: folder\n";
    EXPECT_NE(test::texture_error(dir / "f.nhdr").find("is not a file"), std::string::npos)
        << test::texture_error(dir / "f.nhdr");
    EXPECT_NE(test::texture_error(dir / "none.nrrd").find("no such file"), std::string::npos);
    write_nrrd(dir / "t.nrrd", "type: int32\ndimension: 3\nsizes: 1 1 1\nencoding: raw\n", {0, 0, 0, 0});
    EXPECT_NE(test::texture_error(dir / "t.nrrd").find("sample type 'int32'"), std::string::npos);
    write_nrrd(dir / "c.nrrd", "type: uint8\ndimension: 4\nsizes: 5 1 1 1\nencoding: raw\n", {0, 0, 0, 0, 0});
    EXPECT_NE(test::texture_error(dir / "c.nrrd").find("5 channels"), std::string::npos);
    write_nrrd(dir / "e.nrrd", "type: uint8\ndimension: 3\nsizes: 1 1 1\nencoding: bzip2\n", {0});
    EXPECT_NE(test::texture_error(dir / "e.nrrd").find("encoding 'bzip2'"), std::string::npos);
    std::ofstream(dir / "h.nhdr")
        << "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 1 1 1\ndata file: gone.raw\n";
    EXPECT_NE(test::texture_error(dir / "h.nhdr").find("gone.raw: no such file"), std::string::npos);
    write_nrrd(dir / "n.nrrd", "type: float\ndimension: 3\nsizes: 1 1 1\nencoding: raw\n", floats({NAN}));
    EXPECT_NE(test::texture_error(dir / "n.nrrd").find("not finite"), std::string::npos);
    write_nrrd(dir / "k.nrrd", "type: uint8\ndimension: 3\nsizes: 1 1 1\nencoding: raw\n", {0});
    EXPECT_NE(test::texture_error(dir / "k.nrrd" + ":colour=1,0,0").find("colour"),
              std::string::npos);  // an unknown key
    EXPECT_NE(test::texture_error(dir / "k.nrrd" + ":up=w").find("up: expected x, y or z"),
              std::string::npos);
}

TEST(NrrdTexture, AWrittenTextureReadsBackToTheSameTexels) {
    // Any texture out (meso texture / write_nrrd_texture) and in again: level 0 the same to the bit, and
    // the pyramid built from it the same.
    test::TempDir dir;
    TextureContext ctx;
    ctx.thickness = 0.1f;
    for (const char* spec : {"fur:res=16:depth=8", "clouds:res=16:depth=8", "uniform:size=4:sigma=3"}) {
        const Volume a = make_texture(spec, ctx);
        write_nrrd_texture(a, dir / "t.nrrd", 0.1f / float(a.base().nz));
        const Volume b = make_texture(dir / "t.nrrd", ctx);
        ASSERT_EQ(a.level_count(), b.level_count()) << spec;
        for (int k = 0; k < a.level_count(); k += a.level_count() - 1) {
            ASSERT_EQ(a.levels[size_t(k)].rgba.size(), b.levels[size_t(k)].rgba.size());
            for (size_t i = 0; i < a.levels[size_t(k)].rgba.size(); ++i)
                ASSERT_EQ(a.levels[size_t(k)].rgba[i], b.levels[size_t(k)].rgba[i]) << spec << " level " << k;
        }
    }
    // Not over a file it cannot write: the folder must exist.
    EXPECT_THROW(write_nrrd_texture(make_texture("uniform:size=2", ctx), dir / "no/such/t.nrrd", 0.1f),
                 Error);
}

TEST(SliceTexture, GreySlicesOfAConstantDensityAreBeerLambert) {
    // Eight 8x8 grey PNG slices of 128 (a density of 128/255), sigma 4 * 255/128: extinction 4.
    test::TempDir dir;
    const std::vector<uint8_t> grey(64, 128);
    for (int k = 0; k < 8; ++k)
        stbi_write_png((dir / ("s_" + std::to_string(k) + ".png")).c_str(), 8, 8, 1, grey.data(), 8);
    test::Slab slab(4.0);
    TextureContext ctx;
    ctx.thickness = slab.h;
    const Volume v = make_texture(dir / "s_%d.png" + ":sigma=" + std::to_string(4.0 * 255.0 / 128.0), ctx);
    EXPECT_EQ(v.base().nz, 8);
    VisibilitySorter sorter;
    const Camera cam = test::slab_views()[1];
    const VisibilityOrder& o = sorter.sort(slab.shell, cam, SortMethod::Sxmpvo);
    Framebuffer fb;
    make_cpu_renderer()->render({slab.shell, v, cam, o.back_to_front, test::unlit_settings(slab.h / 8, 10)},
                                fb);
    EXPECT_GT(test::expect_beer_lambert(fb, cam, slab.h, 4.0), 1000u);
}

TEST(SliceTexture, RgbaSlicesInAFolderAreTheirTexelsBottomFirst) {
    test::TempDir dir;
    std::filesystem::create_directory(dir / "stack");
    for (int k = 0; k < 3; ++k) {
        std::vector<uint8_t> px;
        for (int y = 0; y < 2; ++y)
            for (int x = 0; x < 4; ++x)
                for (const int c : {x * 60, y * 200, k * 100, 50 + k * 50}) px.push_back(uint8_t(c));
        stbi_write_png((dir / ("stack/layer" + std::to_string(k) + ".png")).c_str(), 4, 2, 4, px.data(), 16);
    }
    const Volume v = make_texture(dir / "stack", TextureContext{});
    const VolumeLevel& l = v.base();
    ASSERT_EQ(l.nx, 4);
    ASSERT_EQ(l.ny, 2);
    ASSERT_EQ(l.nz, 3);
    // Image row 0 (top) is v = 1: texel y = 1.
    EXPECT_NEAR(l.rgba[l.index(3, 1, 2)].x, 180.0f / 255.0f, 1e-6f);
    EXPECT_NEAR(l.rgba[l.index(3, 1, 2)].y, 0.0f, 1e-6f);
    EXPECT_NEAR(l.rgba[l.index(0, 0, 1)].y, 200.0f / 255.0f, 1e-6f);
    EXPECT_NEAR(l.rgba[l.index(0, 0, 1)].z, 100.0f / 255.0f, 1e-6f);
    EXPECT_NEAR(l.rgba[l.index(0, 0, 2)].w, 150.0f / 255.0f, 1e-6f);
}

TEST(SliceTexture, BadStacksAreRefusedNamingTheSlice) {
    test::TempDir dir;
    const std::vector<uint8_t> a(16, 9), b(36, 9);
    stbi_write_png((dir / "a_000.png").c_str(), 4, 4, 1, a.data(), 4);
    stbi_write_png((dir / "a_001.png").c_str(), 6, 6, 1, b.data(), 6);
    EXPECT_NE(test::texture_error(dir / "a_%03d.png").find("a_001.png: 6x6, where the first slice is 4x4"),
              std::string::npos);
    EXPECT_NE(test::texture_error(dir / "z_%03d.png").find("no slices"), std::string::npos);
    // A slice cut short.
    std::filesystem::remove(dir / "a_001.png");
    const std::string whole = test::slurp(dir / "a_000.png");
    std::ofstream(dir / "a_001.png", std::ios::binary).write(whole.data(), std::streamsize(whole.size() - 5));
    EXPECT_NE(test::texture_error(dir / "a_%03d.png").find("a_001.png: truncated PNG"), std::string::npos);
}
