// Files named by a printf pattern with one %d ("frames/f_%04d.obj", "layers/slice_%03d.png"): a mesh
// file's frames, a texture's slices.
#pragma once
#include <string>
#include <vector>

namespace meso {

// Whether `name` holds one %d (with an optional 0 flag and width) and no other %.
bool is_numbered_pattern(const std::string& name);
// The pattern's name for number k.
std::string numbered_path(const std::string& pattern, int k);
// The files from 0 (or from 1 where there is no 0) up to the first missing one, at most `limit`.
// Throws Error naming the pattern where it is not one, or where neither the 0th nor the 1st exists.
std::vector<std::string> numbered_paths(const std::string& pattern, int limit = 1 << 20);

}  // namespace meso
