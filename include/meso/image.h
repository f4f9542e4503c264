// Image files: PNG (8-bit sRGB, straight alpha) and OpenEXR (linear float RGBA, premultiplied), chosen
// by the file extension. Writers go through a temporary file: an existing file is replaced only by a
// complete new one.
#pragma once
#include <string>

#include "meso/render.h"

namespace meso {

enum class ImageFormat { Png, Exr };
// From the extension (.png, .exr, any case); throws Error naming the path otherwise.
ImageFormat image_format_for(const std::string& path);

void write_image(const Framebuffer& image, const std::string& path);
Framebuffer read_image(const std::string& path);  // PNG: sRGB decoded to linear, alpha premultiplied

float linear_to_srgb(float x);
float srgb_to_linear(float x);

}  // namespace meso
