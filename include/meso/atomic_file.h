// Output files are replaced only by complete new ones: write to a temporary file beside the target,
// then rename over it (atomic on POSIX file systems).
#pragma once
#include <functional>
#include <string>

namespace meso {

// Calls write(tmp_path), then renames tmp_path to path. On any exception the temporary file is removed
// and the exception propagates; `path` is untouched.
void write_atomically(const std::string& path, const std::function<void(const std::string&)>& write);
// The same for a text file.
void write_text_atomically(const std::string& path, const std::string& text);

}  // namespace meso
