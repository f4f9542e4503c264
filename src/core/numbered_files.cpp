#include "core/numbered_files.h"

#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include "meso/error.h"

namespace meso {

namespace {
// Where the %d is: [percent, d] in the name, or false.
bool find_field(const std::string& name, size_t& pc, size_t& d) {
    pc = name.find('%');
    if (pc == std::string::npos) return false;
    d = pc + 1;
    while (d < name.size() && std::isdigit(static_cast<unsigned char>(name[d]))) ++d;
    return d < name.size() && name[d] == 'd' && name.find('%', d) == std::string::npos && d - pc < 6;
}
}  // namespace

bool is_numbered_pattern(const std::string& name) {
    size_t pc, d;
    return find_field(name, pc, d);
}

std::string numbered_path(const std::string& pattern, int k) {
    size_t pc, d;
    if (!find_field(pattern, pc, d)) throw Error(pattern, "a numbered pattern takes one %d (f_%04d.obj)");
    const int width = d > pc + 1 ? std::atoi(pattern.substr(pc + 1, d - pc - 1).c_str()) : 0;
    char number[32];
    std::snprintf(number, sizeof number, "%0*d", width, k);
    return pattern.substr(0, pc) + number + pattern.substr(d + 1);
}

std::vector<std::string> numbered_paths(const std::string& pattern, int limit) {
    std::error_code ec;
    const int first = std::filesystem::exists(numbered_path(pattern, 0), ec) ? 0 : 1;
    std::vector<std::string> paths;
    for (int k = first; k - first < limit && std::filesystem::exists(numbered_path(pattern, k), ec); ++k)
        paths.push_back(numbered_path(pattern, k));
    if (paths.empty())
        throw Error(pattern, "no files: neither " + numbered_path(pattern, 0) + " nor " +
                                 numbered_path(pattern, 1) + " exists");
    return paths;
}

}  // namespace meso
