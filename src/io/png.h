// What the PNG readers share (image.cpp's read_image, the texture slices of volume/nrrd.cpp).
#pragma once
#include <string>

namespace meso {

// Throws Error(path, "truncated PNG (no IEND chunk)") unless the file ends with PNG's closing chunk:
// stb_image decodes a truncated PNG without complaint.
void require_png_end(const std::string& path);

}  // namespace meso
