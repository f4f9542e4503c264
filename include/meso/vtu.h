// The shell as a VTK XML UnstructuredGrid (.vtu) that ParaView reads: one VTK_TETRA cell per tet, in
// the renderer's tet order (cell i is tet i); point data `uvw`, cell data `prism`. Points are written per
// tet corner, because a welded vertex on a uv seam has one uvw per side.
#pragma once
#include <string>

#include "meso/shell.h"

namespace meso {

void write_vtu(const Shell& shell, const std::string& path);

}  // namespace meso
