// libFuzzer entry point for the PLY reader: any bytes must give a mesh or a meso::Error, never a crash,
// a hang or a huge allocation. Build: cmake -DMESO_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++, then
// ./build/fuzz_ply -max_total_time=60
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <string>

#include "fuzz_input.h"
#include "mesh/ply.h"
#include "meso/error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = meso::fuzz::write_input(".ply", data, size);
    if (path.empty()) return 0;
    try {
        meso::TriangleMesh m = meso::read_ply(path);
        meso::validate(m, path);
    } catch (const meso::Error&) {
    }
    return 0;
}
