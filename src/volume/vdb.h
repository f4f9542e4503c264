// 3D textures read from OpenVDB (.vdb) and NanoVDB (.nvdb) files, and written to them (vdb.cpp says
// what they may hold and how a grid becomes a tile).
#pragma once
#include <string>

#include "meso/params.h"
#include "meso/volume.h"

namespace meso {

// Whether a texture spec's name is an OpenVDB or NanoVDB file (.vdb, .nvdb).
bool is_vdb_path(const std::string& name);
// The texture the file's grids make (level 0; the caller builds the pyramid). Throws Error naming the
// file and what is wrong (not a VDB, no such grid and the grids it has, a grid of another type).
Volume vdb_texture(const Params& spec, const TextureContext& context);
// Its size from the grids' metadata where the file records their bounds.
TextureShape vdb_shape(const Params& spec);

}  // namespace meso
