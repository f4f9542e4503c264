// libFuzzer entry point for the NRRD texture reader (header and data): any bytes must give a texture or
// a meso::Error, never a crash, a hang or a huge allocation. Build: make fuzz (clang), then
// ./build-fuzz/fuzz_nrrd fuzz/corpus/nrrd -max_total_time=600
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <string>

#include "meso/error.h"
#include "meso/volume.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    static const std::string path = "/tmp/meso-fuzz-" + std::to_string(::getpid()) + ".nrrd";
    FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) return 0;
    std::fwrite(data, 1, size, f);
    std::fclose(f);
    try {
        meso::check_texture_spec(path);  // the header alone, then the whole file
        meso::make_texture(path, meso::TextureContext{});
    } catch (const meso::Error&) {
    }
    return 0;
}
