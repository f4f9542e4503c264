// libFuzzer entry point for the NRRD texture reader (header and data): any bytes must give a texture or
// a meso::Error, never a crash, a hang or a huge allocation. Build: make fuzz (clang), then
// ./build-fuzz/fuzz_nrrd fuzz/corpus/nrrd -max_total_time=600
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <string>

#include "fuzz_input.h"
#include "meso/error.h"
#include "meso/volume.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = meso::fuzz::write_input(".nrrd", data, size);
    if (path.empty()) return 0;
    try {
        meso::check_texture_spec(path);  // the header alone, then the whole file
        meso::make_texture(path, meso::TextureContext{});
    } catch (const meso::Error&) {
    }
    return 0;
}
