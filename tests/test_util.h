// Helpers shared by the tests.
#pragma once
#include <unistd.h>
#include <cstdio>
#include <filesystem>
#include <string>

namespace meso::test {

// A fresh directory under the system temp dir, removed at scope exit.
struct TempDir {
    std::filesystem::path path;
    TempDir() {
        char tmpl[] = "/tmp/meso-test-XXXXXX";
        path = ::mkdtemp(tmpl);
    }
    ~TempDir() {
        std::error_code ec;
        std::filesystem::remove_all(path, ec);
    }
    std::string operator/(const std::string& name) const { return (path / name).string(); }
};

inline const char* models() {
    return MESO_ASSIMP_MODELS;
}

}  // namespace meso::test
