// libFuzzer entry point for scene files (JSON): any bytes must give a description or a meso::Error,
// never a crash or a hang. ./build-fuzz/fuzz_scene fuzz/corpus/scene -max_total_time=600
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <string>

#include "meso/error.h"
#include "meso/scene.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    static const std::string path = "/tmp/meso-fuzz-" + std::to_string(::getpid()) + ".json";
    FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) return 0;
    std::fwrite(data, 1, size, f);
    std::fclose(f);
    try {
        meso::SceneDescription d;
        meso::read_scene_file(path, d);
    } catch (const meso::Error&) {
    }
    return 0;
}
