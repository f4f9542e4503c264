#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "meso/error.h"
#include "meso/image.h"
#include "test_util.h"

using namespace meso;

namespace {
Framebuffer gradient() {
    Framebuffer fb;
    fb.resize(17, 9);
    for (int y = 0; y < 9; ++y)
        for (int x = 0; x < 17; ++x) {
            float a = float(x) / 16.0f;
            fb.at(x, y) = glm::vec4(0.7f * a, float(y) / 8.0f * a, 0.25f * a, a);
        }
    return fb;
}
}  // namespace

TEST(ImageIo, ExrRoundTripsFloatsExactly) {
    test::TempDir dir;
    Framebuffer fb = gradient();
    fb.at(3, 3) = glm::vec4(12.5f, 0.001f, 3.0f, 1.0f);  // HDR survives
    write_image(fb, dir / "a.exr");
    Framebuffer r = read_image(dir / "a.exr");
    ASSERT_EQ(r.width, fb.width);
    EXPECT_TRUE(r.pixels == fb.pixels);
}

TEST(ImageIo, PngRoundTripsWithinQuantisation) {
    test::TempDir dir;
    Framebuffer fb = gradient();
    write_image(fb, dir / "a.png");
    Framebuffer r = read_image(dir / "a.png");
    ASSERT_EQ(r.height, fb.height);
    for (size_t i = 0; i < fb.pixels.size(); ++i)
        for (int c = 0; c < 4; ++c) EXPECT_NEAR(r.pixels[i][c], fb.pixels[i][c], 0.01f);
}

TEST(ImageIo, JpegStoresTheImageOverBlackWithinItsCompression) {
    // A smooth gradient survives quality 95 within a few 8-bit steps on average (a little more at the
    // corners of its 8 x 8 blocks); JPEG has no alpha, so a pixel is its premultiplied colour over black.
    test::TempDir dir;
    Framebuffer fb = gradient();
    write_image(fb, dir / "a.jpg", ImageWriteOptions{95});
    const Framebuffer r = read_image(dir / "a.jpg");
    ASSERT_EQ(r.width, fb.width);
    ASSERT_EQ(r.height, fb.height);
    double worst = 0.0, sum = 0.0;
    for (size_t i = 0; i < fb.pixels.size(); ++i)
        for (int c = 0; c < 3; ++c) {
            const double e =
                std::abs(double(linear_to_srgb(r.pixels[i][c])) - double(linear_to_srgb(fb.pixels[i][c])));
            worst = std::max(worst, e), sum += e;
        }
    EXPECT_LT(sum / double(3 * fb.pixels.size()), 2.0 / 255.0);
    EXPECT_LT(worst, 16.0 / 255.0);
    for (const auto& p : r.pixels) EXPECT_EQ(p.w, 1.0f);
    EXPECT_THROW(write_image(fb, dir / "b.jpg", ImageWriteOptions{0}), Error);
    EXPECT_FALSE(std::filesystem::exists(dir / "b.jpg"));
}

TEST(ImageIo, SrgbCurveIsTheStandardOne) {
    EXPECT_NEAR(linear_to_srgb(0.5f), 0.7353569f, 1e-6f);
    EXPECT_NEAR(srgb_to_linear(linear_to_srgb(0.2f)), 0.2f, 1e-6f);
    EXPECT_EQ(linear_to_srgb(2.0f), 1.0f);
}

TEST(ImageIo, UnknownExtensionAndMissingDirectoryFailWithoutWriting) {
    test::TempDir dir;
    EXPECT_THROW(write_image(gradient(), dir / "a.bmp"), Error);
    EXPECT_THROW(write_image(gradient(), dir / "missing/a.png"), Error);
    EXPECT_THROW(read_image(dir / "none.exr"), Error);
    EXPECT_TRUE(std::filesystem::is_empty(dir.path));
}

TEST(ImageIo, TruncatedFilesFailToRead) {
    test::TempDir dir;
    write_image(gradient(), dir / "a.exr");
    write_image(gradient(), dir / "a.png");
    for (const char* name : {"a.exr", "a.png"}) {
        std::ifstream in(dir / name, std::ios::binary);
        std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
        std::string ext = std::string(name).substr(1);
        for (size_t n : {size_t(0), size_t(8), bytes.size() / 2, bytes.size() - 1}) {
            std::ofstream(dir / ("cut" + ext), std::ios::binary | std::ios::trunc) << bytes.substr(0, n);
            EXPECT_THROW(read_image(dir / ("cut" + ext)), Error) << name << " cut at " << n;
        }
    }
}
