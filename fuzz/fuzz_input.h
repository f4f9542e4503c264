// The fuzzers' input as a file of this process's own (the readers take paths): written afresh each run.
#pragma once
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <string>

namespace meso::fuzz {

// Writes data to /tmp/meso-fuzz-PID<suffix> and returns its path ("" where it cannot be written).
inline std::string write_input(const std::string& suffix, const uint8_t* data, size_t size) {
    const std::string path = "/tmp/meso-fuzz-" + std::to_string(::getpid()) + suffix;
    FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) return "";
    std::fwrite(data, 1, size, f);
    std::fclose(f);
    return path;
}

}  // namespace meso::fuzz
