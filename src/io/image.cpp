#include "meso/image.h"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#include <stb_image.h>
#include <stb_image_write.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <vector>

#include "io/png.h"
#include "meso/atomic_file.h"
#include "meso/error.h"

namespace meso {

float linear_to_srgb(float x) {
    if (!(x > 0.0f)) return 0.0f;
    if (x >= 1.0f) return 1.0f;
    return x <= 0.0031308f ? 12.92f * x : 1.055f * std::pow(x, 1.0f / 2.4f) - 0.055f;
}
float srgb_to_linear(float x) {
    return x <= 0.04045f ? x / 12.92f : std::pow((x + 0.055f) / 1.055f, 2.4f);
}

ImageFormat image_format_for(const std::string& path) {
    std::string ext = std::filesystem::path(path).extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return char(std::tolower(c)); });
    if (ext == ".png") return ImageFormat::Png;
    if (ext == ".exr") return ImageFormat::Exr;
    if (ext == ".jpg" || ext == ".jpeg") return ImageFormat::Jpeg;
    throw Error(path, "unknown image format '" + ext + "' (valid: .png, .exr, .jpg)");
}

void write_image(const Framebuffer& img, const std::string& path, const ImageWriteOptions& options) {
    const ImageFormat format = image_format_for(path);
    if (img.width <= 0 || img.height <= 0) throw Error(path, "image is empty");
    if (options.jpeg_quality < 1 || options.jpeg_quality > 100)
        throw Error("quality", "must be in [1, 100], got " + std::to_string(options.jpeg_quality));
    const RenderPasses* passes = options.passes;
    if (passes && format != ImageFormat::Exr) throw Error(path, "render passes are written to EXR only");
    const size_t n = size_t(img.width) * size_t(img.height);
    if (passes && (passes->width != img.width || passes->height != img.height || passes->depth.size() != n ||
                   passes->normal.size() != n || passes->opacity.size() != n || passes->shell.size() != n))
        throw Error(path, "the render passes are not of the image's size");
    write_atomically(path, [&](const std::string& tmp) {
        if (format == ImageFormat::Jpeg) {
            // No alpha in JPEG: the premultiplied colour is the image over black.
            std::vector<unsigned char> bytes(size_t(img.width) * size_t(img.height) * 3);
            for (size_t i = 0; i < img.pixels.size(); ++i)
                for (int c = 0; c < 3; ++c)
                    bytes[3 * i + size_t(c)] =
                        (unsigned char)std::lround(255.0f * linear_to_srgb(img.pixels[i][c]));
            if (!stbi_write_jpg(tmp.c_str(), img.width, img.height, 3, bytes.data(), options.jpeg_quality))
                throw Error(path, "cannot write JPEG");
            return;
        }
        if (format == ImageFormat::Png) {
            std::vector<unsigned char> bytes(size_t(img.width) * size_t(img.height) * 4);
            for (size_t i = 0; i < img.pixels.size(); ++i) {
                glm::vec4 p = img.pixels[i];
                float a = std::clamp(p.w, 0.0f, 1.0f);
                glm::vec3 straight = a > 0.0f ? glm::vec3(p) / a : glm::vec3(0.0f);
                for (int c = 0; c < 3; ++c)
                    bytes[4 * i + size_t(c)] =
                        (unsigned char)std::lround(255.0f * linear_to_srgb(straight[c]));
                bytes[4 * i + 3] = (unsigned char)std::lround(255.0f * a);
            }
            if (!stbi_write_png(tmp.c_str(), img.width, img.height, 4, bytes.data(), img.width * 4))
                throw Error(path, "cannot write PNG");
            return;
        }
        try {
            Imf::Header header(img.width, img.height);
            Imf::FrameBuffer fb;
            // Each channel a slice of floats `stride` apart, rows `stride` x width apart.
            auto channel = [&](const char* name, const float* data, size_t stride) {
                header.channels().insert(name, Imf::Channel(Imf::FLOAT));
                fb.insert(name, Imf::Slice(Imf::FLOAT, (char*)data, stride * sizeof(float),
                                           stride * sizeof(float) * size_t(img.width)));
            };
            const char* names[4] = {"R", "G", "B", "A"};
            for (int c = 0; c < 4; ++c) channel(names[c], &img.pixels[0][c], 4);
            std::vector<float> z;
            if (passes) {
                z = passes->depth;
                for (float& d : z) d = std::isfinite(d) ? d : 1e10f;
                channel("Z", z.data(), 1);
                const char* normal[3] = {"N.X", "N.Y", "N.Z"};
                for (int c = 0; c < 3; ++c) channel(normal[c], &passes->normal[0][c], 3);
                channel("opacity.A", passes->opacity.data(), 1);
                const char* shell[4] = {"shell.R", "shell.G", "shell.B", "shell.A"};
                for (int c = 0; c < 4; ++c) channel(shell[c], &passes->shell[0][c], 4);
            }
            Imf::OutputFile file(tmp.c_str(), header);
            file.setFrameBuffer(fb);
            file.writePixels(img.height);
        } catch (const std::exception& e) {
            throw Error(path, std::string("cannot write EXR: ") + e.what());
        }
    });
}

ImageDifference compare_images(const Framebuffer& a, const Framebuffer& b) {
    if (a.width != b.width || a.height != b.height)
        throw Error("compare", "image sizes differ: " + std::to_string(a.width) + "x" +
                                   std::to_string(a.height) + " and " + std::to_string(b.width) + "x" +
                                   std::to_string(b.height));
    ImageDifference d;
    double sum = 0;
    for (size_t i = 0; i < a.pixels.size(); ++i) {
        double worst = 0;
        for (int c = 0; c < 3; ++c) {
            double e = double(a.pixels[i][c]) - double(b.pixels[i][c]);
            sum += e * e;
            worst = std::max(worst, std::abs(e));
        }
        d.max_error = std::max(d.max_error, worst);
        d.pixels_over_1_255 += worst > 1.0 / 255.0;
    }
    const double mse = a.pixels.empty() ? 0.0 : sum / (3.0 * double(a.pixels.size()));
    d.rmse = std::sqrt(mse);
    d.identical = mse == 0.0;
    d.psnr = d.identical ? INFINITY : 10.0 * std::log10(1.0 / mse);
    return d;
}

ImageRect covered_rect(const Framebuffer& img, float min_alpha) {
    ImageRect r{img.width, img.height, 0, 0};
    for (int y = 0; y < img.height; ++y)
        for (int x = 0; x < img.width; ++x)
            if (img.at(x, y).w > min_alpha)
                r.x0 = std::min(r.x0, x), r.y0 = std::min(r.y0, y), r.x1 = std::max(r.x1, x + 1),
                r.y1 = std::max(r.y1, y + 1);
    return r.empty() ? ImageRect{} : r;
}

Framebuffer box_downsample(const Framebuffer& img, int factor) {
    if (factor < 1) throw Error("box_downsample", "factor must be at least 1, got " + std::to_string(factor));
    Framebuffer out;
    out.resize(img.width / factor, img.height / factor);
    const float weight = 1.0f / float(factor * factor);
    for (int y = 0; y < out.height; ++y)
        for (int x = 0; x < out.width; ++x) {
            glm::vec4 sum(0.0f);
            for (int b = 0; b < factor; ++b)
                for (int a = 0; a < factor; ++a) sum += img.at(x * factor + a, y * factor + b);
            out.at(x, y) = sum * weight;
        }
    // The layers alike, where the image has them.
    const size_t n = size_t(img.width) * size_t(img.height);
    if (img.shell_layer.size() == n && img.opacity.size() == n) {
        out.shell_layer.assign(out.pixels.size(), glm::vec4(0.0f));
        out.opacity.assign(out.pixels.size(), 0.0f);
        for (int y = 0; y < out.height; ++y)
            for (int x = 0; x < out.width; ++x) {
                const size_t o = size_t(y) * size_t(out.width) + size_t(x);
                for (int b = 0; b < factor; ++b)
                    for (int a = 0; a < factor; ++a) {
                        const size_t i = size_t(y * factor + b) * size_t(img.width) + size_t(x * factor + a);
                        out.shell_layer[o] += img.shell_layer[i] * weight;
                        out.opacity[o] += img.opacity[i] * weight;
                    }
            }
    }
    return out;
}

double psnr_in(const Framebuffer& a, const Framebuffer& b, ImageRect r) {
    compare_images(a, b);  // size check
    r.x0 = std::max(r.x0, 0), r.y0 = std::max(r.y0, 0);
    r.x1 = std::min(r.x1, a.width), r.y1 = std::min(r.y1, a.height);
    if (r.empty()) throw Error("psnr", "the rectangle holds no pixel of the image");
    double sum = 0;
    for (int y = r.y0; y < r.y1; ++y)
        for (int x = r.x0; x < r.x1; ++x)
            for (int c = 0; c < 3; ++c) {
                const double e = double(a.at(x, y)[c]) - double(b.at(x, y)[c]);
                sum += e * e;
            }
    const double mse = sum / (3.0 * double(r.x1 - r.x0) * double(r.y1 - r.y0));
    return mse == 0.0 ? INFINITY : 10.0 * std::log10(1.0 / mse);
}

double mean_rgb_in(const Framebuffer& img, ImageRect r) {
    r.x0 = std::max(r.x0, 0), r.y0 = std::max(r.y0, 0);
    r.x1 = std::min(r.x1, img.width), r.y1 = std::min(r.y1, img.height);
    if (r.empty()) return 0.0;
    double sum = 0;
    for (int y = r.y0; y < r.y1; ++y)
        for (int x = r.x0; x < r.x1; ++x) sum += double(img.at(x, y).x) + img.at(x, y).y + img.at(x, y).z;
    return sum / (3.0 * double(r.x1 - r.x0) * double(r.y1 - r.y0));
}

Framebuffer difference_image(const Framebuffer& a, const Framebuffer& b, float scale) {
    compare_images(a, b);  // size check
    Framebuffer d;
    d.resize(a.width, a.height);
    for (size_t i = 0; i < a.pixels.size(); ++i)
        d.pixels[i] = glm::vec4(glm::abs(glm::vec3(a.pixels[i]) - glm::vec3(b.pixels[i])) * scale, 1.0f);
    return d;
}

void require_png_end(const std::string& path) {
    std::ifstream in(path, std::ios::binary | std::ios::ate);
    if (!in) throw Error(path, "cannot be read");
    const std::streamoff size = in.tellg();
    char tail[8] = {};
    if (size >= 8) in.seekg(size - 8).read(tail, 8);
    if (size < 8 || std::memcmp(tail, "IEND\xAE\x42\x60\x82", 8) != 0)
        throw Error(path, "truncated PNG (no IEND chunk)");
}

Framebuffer read_image(const std::string& path) {
    const ImageFormat format = image_format_for(path);
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) throw Error(path, "no such file");
    Framebuffer img;
    if (format == ImageFormat::Png || format == ImageFormat::Jpeg) {
        if (format == ImageFormat::Png) require_png_end(path);
        int w = 0, h = 0, n = 0;
        unsigned char* data = stbi_load(path.c_str(), &w, &h, &n, 4);
        if (!data)
            throw Error(path,
                        std::string(format == ImageFormat::Png ? "cannot read PNG: " : "cannot read JPEG: ") +
                            stbi_failure_reason());
        img.resize(w, h);
        for (size_t i = 0; i < img.pixels.size(); ++i) {
            float a = float(data[4 * i + 3]) / 255.0f;
            glm::vec3 c(srgb_to_linear(float(data[4 * i]) / 255.0f),
                        srgb_to_linear(float(data[4 * i + 1]) / 255.0f),
                        srgb_to_linear(float(data[4 * i + 2]) / 255.0f));
            img.pixels[i] = glm::vec4(c * a, a);
        }
        stbi_image_free(data);
        return img;
    }
    try {
        Imf::InputFile file(path.c_str());
        Imath::Box2i dw = file.header().dataWindow();
        const int w = dw.max.x - dw.min.x + 1, h = dw.max.y - dw.min.y + 1;
        if (w <= 0 || h <= 0 || long(w) * long(h) > kMaxImagePixels)
            throw Error(path, "image size out of range");
        img.resize(w, h);
        Imf::FrameBuffer fb;
        const size_t xs = sizeof(glm::vec4), ys = xs * size_t(w);
        char* base = (char*)img.pixels.data() - (size_t(dw.min.x) * xs + size_t(dw.min.y) * ys);
        const char* names[4] = {"R", "G", "B", "A"};
        for (int c = 0; c < 4; ++c)
            fb.insert(names[c],
                      Imf::Slice(Imf::FLOAT, base + c * sizeof(float), xs, ys, 1, 1, c == 3 ? 1.0 : 0.0));
        file.setFrameBuffer(fb);
        file.readPixels(dw.min.y, dw.max.y);
    } catch (const Error&) {
        throw;
    } catch (const std::exception& e) {
        throw Error(path, std::string("cannot read EXR: ") + e.what());
    }
    return img;
}

}  // namespace meso
