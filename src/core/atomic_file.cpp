#include "meso/atomic_file.h"

#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "meso/error.h"

namespace meso {

void write_atomically(const std::string& path, const std::function<void(const std::string&)>& write) {
    namespace fs = std::filesystem;
    fs::path target(path);
    if (target.filename().empty()) throw Error(path, "not a file name");
    std::error_code ec;
    if (fs::is_directory(target, ec)) throw Error(path, "is a directory");
    fs::path dir = target.parent_path();
    if (!dir.empty() && !fs::is_directory(dir, ec)) throw Error(path, "directory does not exist");
    // Keep the extension last: some writers pick their format from it.
    std::string tmp = (dir / ("." + target.stem().string() + ".tmp" + std::to_string(::getpid()) +
                              target.extension().string()))
                          .string();
    try {
        write(tmp);
    } catch (...) {
        std::remove(tmp.c_str());
        throw;
    }
    if (std::rename(tmp.c_str(), path.c_str()) != 0) {
        int err = errno;
        std::remove(tmp.c_str());
        throw Error(path, std::string("cannot write: ") + std::strerror(err));
    }
}

void write_text_atomically(const std::string& path, const std::string& text) {
    write_atomically(path, [&](const std::string& tmp) {
        std::ofstream out(tmp);
        out << text;
        out.flush();
        if (!out) throw Error(path, "cannot write");
    });
}

}  // namespace meso
