// Image files: PNG (8-bit sRGB, straight alpha), JPEG (8-bit sRGB) and OpenEXR (linear float RGBA,
// premultiplied), chosen by the file extension. Writers go through a temporary file: an existing file
// is replaced only by a complete new one.
#pragma once
#include <string>

#include "meso/render.h"

namespace meso {

enum class ImageFormat { Png, Exr, Jpeg };
// From the extension (.png, .exr, .jpg or .jpeg, any case); throws Error naming the path otherwise.
ImageFormat image_format_for(const std::string& path);

struct ImageWriteOptions {
    int jpeg_quality = 90;  // 1..100
    // EXR only: the frame's compositing passes as channels beside R, G, B, A, named as Nuke, Blender
    // and DaVinci Resolve read them: Z (view depth; 1e10 where the ray meets nothing, as Blender
    // writes), N.X, N.Y, N.Z (world normal), opacity.A, and shell.R, shell.G, shell.B, shell.A (the
    // shell alone, premultiplied). Of the image's size; throws Error for another format.
    const RenderPasses* passes = nullptr;
};
// JPEG has no alpha: it stores the image over black (8-bit sRGB).
void write_image(const Framebuffer& image, const std::string& path, const ImageWriteOptions& options = {});
Framebuffer read_image(const std::string& path);  // PNG: sRGB decoded to linear, alpha premultiplied

// Difference of two images of the same size over R, G, B (the stored linear premultiplied values):
// PSNR = 10 log10(1 / MSE) for a peak of 1, RMSE, max |a - b|, and the pixels differing by more than 1/255.
struct ImageDifference {
    double psnr = 0, rmse = 0, max_error = 0;
    size_t pixels_over_1_255 = 0;
    bool identical = false;
};
ImageDifference compare_images(const Framebuffer& a,
                               const Framebuffer& b);  // throws Error on a size mismatch
// A rectangle of pixels, [x0, x1) x [y0, y1); empty when x1 <= x0 or y1 <= y0.
struct ImageRect {
    int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
    bool empty() const { return x1 <= x0 || y1 <= y0; }
};
// The smallest rectangle holding every pixel whose alpha exceeds min_alpha (empty when none does).
ImageRect covered_rect(const Framebuffer& image, float min_alpha = 1.0f / 255.0f);
// Each factor x factor block averaged (a box filter); a partial block at the right or bottom edge is
// dropped. Throws Error unless factor >= 1.
Framebuffer box_downsample(const Framebuffer& image, int factor);
// PSNR over R, G, B inside rect (as compare_images, peak 1; infinite where equal); throws Error on a
// size mismatch or an empty rect.
double psnr_in(const Framebuffer& a, const Framebuffer& b, ImageRect rect);
// The mean of R, G and B inside rect.
double mean_rgb_in(const Framebuffer& image, ImageRect rect);

// |a - b| * scale per channel, alpha 1: what compare --diff writes.
Framebuffer difference_image(const Framebuffer& a, const Framebuffer& b, float scale);

float linear_to_srgb(float x);
float srgb_to_linear(float x);

}  // namespace meso
