// 3D textures read from NRRD files (nrrd.cpp says what they may hold and how they are read).
#pragma once
#include <string>

#include "meso/params.h"
#include "meso/volume.h"

namespace meso {

// Whether a texture spec's name is a NRRD file (.nrrd, .nhdr).
bool is_nrrd_path(const std::string& name);
// The texture the file makes (level 0; the caller builds the pyramid). Throws Error naming the file
// and what is wrong (no such file, an unsupported type or encoding, truncated data and where).
Volume nrrd_texture(const Params& spec, const TextureContext& context);
// Its size from the header alone (what check_texture_spec needs, in milliseconds).
TextureShape nrrd_shape(const Params& spec);

// A stack of PNG slices, one per w layer, bottom first: a printf pattern ("layers/slice_%03d.png",
// from 0 or 1 to the first missing file) or a folder of PNG files in name order. Grey is a density as a
// NRRD's one channel, grey and alpha a grey RGBA, RGB a colour of a density, RGBA the generators'
// texels; raw values (8 or 16 bits), not sRGB; the image's top row is v = 1.
bool is_slice_stack(const std::string& name);
Volume slice_texture(const Params& spec, const TextureContext& context);
TextureShape slice_shape(const Params& spec);

}  // namespace meso
