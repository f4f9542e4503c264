// libFuzzer entry point for scene files (JSON): any bytes must give a description or a meso::Error,
// never a crash or a hang. ./build-fuzz/fuzz_scene fuzz/corpus/scene -max_total_time=600
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <string>

#include "fuzz_input.h"
#include "meso/error.h"
#include "meso/scene.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = meso::fuzz::write_input(".json", data, size);
    if (path.empty()) return 0;
    try {
        meso::SceneDescription d;
        meso::read_scene_file(path, d);
    } catch (const meso::Error&) {
    }
    return 0;
}
