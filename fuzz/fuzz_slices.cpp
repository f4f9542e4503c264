// libFuzzer entry point for PNG slice stacks: the input is the second of two slices (the first a valid
// 4x4 grey PNG written at start); any bytes must give a texture or a meso::Error, never a crash or a hang.
// ./build-fuzz/fuzz_slices fuzz/corpus/slices -max_total_time=600
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>

#include <stb_image_write.h>

#include "meso/error.h"
#include "meso/volume.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    static const std::string dir = [] {
        const std::string d = "/tmp/meso-fuzz-slices-" + std::to_string(::getpid());
        std::filesystem::create_directories(d);
        const uint8_t grey[16] = {0, 16, 32, 48, 64, 80, 96, 112, 128, 144, 160, 176, 192, 208, 224, 255};
        stbi_write_png((d + "/s_000.png").c_str(), 4, 4, 1, grey, 4);
        return d;
    }();
    FILE* f = std::fopen((dir + "/s_001.png").c_str(), "wb");
    if (!f) return 0;
    std::fwrite(data, 1, size, f);
    std::fclose(f);
    try {
        meso::make_texture(dir + "/s_%03d.png", meso::TextureContext{});
    } catch (const meso::Error&) {
    }
    return 0;
}
