#pragma once
#include <string>

#include "meso/mesh.h"

namespace meso {

// Vertices (x, y, z; optional nx, ny, nz and u, v), faces (fan-triangulated). Throws Error on any
// malformed or truncated input.
TriangleMesh read_ply(const std::string& path);

}  // namespace meso
