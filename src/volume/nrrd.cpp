// 3D textures from NRRD files (Teem's format, which 3D Slicer and ParaView export): `.nrrd` (header and
// data in one file) or `.nhdr` (a header naming its data file), raw or gzip encoded, uint8, uint16 or
// float samples, 1, 3 or 4 channels (the channel axis first, as NRRD stores colour). One channel is a
// density: extinction per object unit times `sigma` (integers normalised to [0, 1]), or with
// `mode=alpha` the alpha of a path of length L0 as the generators' textures hold it; three are a colour
// whose largest channel is the density; four are RGBA with alpha per L0. `up=x|y|z` names the file's
// axis that becomes w (the shell's height; default z).
#include "volume/nrrd.h"

#include <stb_image.h>
#include <zlib.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/numbered_files.h"
#include "io/png.h"
#include "meso/atomic_file.h"
#include "meso/error.h"
#include "volume/file_texture.h"

namespace meso {

using file_texture::Conversion;
using file_texture::lower;
using file_texture::up_axis;

namespace {

std::string trim(const std::string& s) {
    size_t a = s.find_first_not_of(" \t\r"), b = s.find_last_not_of(" \t\r");
    return a == std::string::npos ? "" : s.substr(a, b - a + 1);
}

struct NrrdHeader {
    std::string path;
    int channels = 1;
    int nx = 0, ny = 0, nz = 0;
    enum class Type { U8, U16, F32 } type = Type::U8;
    bool gzip = false, big_endian = false;
    std::string data_file;   // empty: after the header in `path`
    size_t data_offset = 0;  // where the data starts in its file (the header's end, plus byte skip)
    size_t sample_bytes() const { return type == Type::U8 ? 1 : type == Type::U16 ? 2 : 4; }
    size_t samples() const { return size_t(channels) * size_t(nx) * size_t(ny) * size_t(nz); }
};

NrrdHeader read_header(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error(path, std::filesystem::exists(path) ? "cannot be read" : "no such file");
    NrrdHeader h;
    h.path = path;
    std::string line;
    if (!std::getline(in, line) || line.rfind("NRRD000", 0) != 0)
        throw Error(path, "not a NRRD file (it does not start with NRRD000X)");
    int dimension = 0;
    std::vector<long long> sizes;
    std::string type, encoding = "raw", endian = "little";
    long long byte_skip = 0;
    bool ended = false;
    while (std::getline(in, line)) {
        if (!line.empty() && line.back() == '\r') line.pop_back();
        if (line.empty()) {
            ended = true;
            break;
        }
        if (line[0] == '#') continue;
        if (line.find(":=") != std::string::npos) continue;  // key/value pairs: not ours
        const size_t colon = line.find(": ");
        if (colon == std::string::npos) throw Error(path, "header line '" + line + "' has no ': '");
        const std::string field = lower(trim(line.substr(0, colon))), value = trim(line.substr(colon + 2));
        if (field == "dimension") {
            dimension = std::atoi(value.c_str());
        } else if (field == "sizes") {
            std::istringstream s(value);
            long long v;
            while (s >> v) sizes.push_back(v);
        } else if (field == "type") {
            type = lower(value);
        } else if (field == "encoding") {
            encoding = lower(value);
        } else if (field == "endian") {
            endian = lower(value);
        } else if (field == "byte skip" || field == "byteskip") {
            byte_skip = std::atoll(value.c_str());
        } else if (field == "data file" || field == "datafile") {
            h.data_file = value;
        } else if (field == "line skip" || field == "lineskip") {
            if (std::atoll(value.c_str()) != 0) throw Error(path, "'line skip' is not supported");
        }
    }
    if (dimension != 3 && dimension != 4)
        throw Error(
            path, "dimension " + std::to_string(dimension) + " (a texture is 3D, or 4D with channels first)");
    if (sizes.size() != size_t(dimension))
        throw Error(path, "'sizes' gives " + std::to_string(sizes.size()) + " sizes for dimension " +
                              std::to_string(dimension));
    for (long long s : sizes)
        if (s < 1 || s > 1 << 16)
            throw Error(path, "a size of " + std::to_string(s) + " (each in [1, 65536])");
    if (dimension == 4) {
        h.channels = int(sizes[0]);
        if (h.channels != 1 && h.channels != 3 && h.channels != 4)
            throw Error(path, std::to_string(h.channels) + " channels (1: density, 3: colour, 4: RGBA)");
        sizes.erase(sizes.begin());
    }
    h.nx = int(sizes[0]), h.ny = int(sizes[1]), h.nz = int(sizes[2]);
    if (type == "uchar" || type == "unsigned char" || type == "uint8" || type == "uint8_t")
        h.type = NrrdHeader::Type::U8;
    else if (type == "ushort" || type == "unsigned short" || type == "unsigned short int" ||
             type == "uint16" || type == "uint16_t")
        h.type = NrrdHeader::Type::U16;
    else if (type == "float")
        h.type = NrrdHeader::Type::F32;
    else
        throw Error(path, "sample type '" + type + "' (supported: uint8, uint16, float)");
    if (encoding == "gzip" || encoding == "gz")
        h.gzip = true;
    else if (encoding != "raw")
        throw Error(path, "encoding '" + encoding + "' (supported: raw, gzip)");
    h.big_endian = endian == "big";
    if (byte_skip < 0) throw Error(path, "'byte skip' -1 is not supported; give the offset");
    if (h.data_file.empty()) {
        if (!ended) throw Error(path, "the header does not end (no blank line before the data)");
        h.data_offset = size_t(in.tellg()) + size_t(byte_skip);
    } else {
        const std::filesystem::path base = std::filesystem::path(path).parent_path();
        if (std::filesystem::path(h.data_file).is_relative()) h.data_file = (base / h.data_file).string();
        h.data_offset = size_t(byte_skip);
    }
    return h;
}

// The data's bytes, decoded (raw or gzip); throws naming the file and how much is missing.
std::vector<uint8_t> read_data(const NrrdHeader& h) {
    const std::string& file = h.data_file.empty() ? h.path : h.data_file;
    std::ifstream in(file, std::ios::binary);
    if (!in)
        throw Error(file, std::filesystem::exists(file) ? "cannot be read" : "no such file (the data file)");
    std::error_code ec;
    if (!std::filesystem::is_regular_file(file, ec)) throw Error(file, "is not a file (the data file)");
    in.seekg(0, std::ios::end);
    const std::streamoff end = in.tellg();
    if (end < 0) throw Error(file, "cannot be read");
    const size_t size = size_t(end);
    const size_t want = h.samples() * h.sample_bytes();
    if (h.data_offset > size)
        throw Error(file, "truncated: the data should start at byte " + std::to_string(h.data_offset) +
                              " of " + std::to_string(size));
    in.seekg(std::streamoff(h.data_offset));
    // (Raw: only the samples' bytes are read; a longer file's rest is not the texture's.)
    std::vector<uint8_t> stored(h.gzip ? size - h.data_offset : std::min(size - h.data_offset, want));
    in.read(reinterpret_cast<char*>(stored.data()), std::streamsize(stored.size()));
    if (!h.gzip) {
        if (stored.size() < want)
            throw Error(file, "truncated: " + std::to_string(stored.size()) + " of " + std::to_string(want) +
                                  " bytes of data from byte offset " + std::to_string(h.data_offset));
        stored.resize(want);
        return stored;
    }
    std::vector<uint8_t> out(want);
    z_stream z{};
    if (inflateInit2(&z, 15 + 32) != Z_OK) throw Error(file, "cannot start gzip decoding");
    z.next_in = stored.data();
    z.avail_in = uInt(std::min<size_t>(stored.size(), UINT32_MAX));
    z.next_out = out.data();
    z.avail_out = uInt(std::min<size_t>(want, UINT32_MAX));
    const int rc = inflate(&z, Z_FINISH);
    const size_t got = want - z.avail_out;
    inflateEnd(&z);
    // (Z_STREAM_END only once the stream's end and check sum are read: a cut stream is refused too.)
    if (got < want || rc != Z_STREAM_END)
        throw Error(file, got < want || rc == Z_BUF_ERROR
                              ? "truncated: the gzip data holds " + std::to_string(got) + " of " +
                                    std::to_string(want) + " bytes, or its end is missing"
                              : "corrupt gzip data");
    return out;
}

float sample(const NrrdHeader& h, const uint8_t* p) {
    uint8_t b[4];
    const size_t n = h.sample_bytes();
    for (size_t i = 0; i < n; ++i) b[i] = p[h.big_endian ? n - 1 - i : i];  // to little endian
    if (h.type == NrrdHeader::Type::U8) return float(b[0]) / 255.0f;
    if (h.type == NrrdHeader::Type::U16) return float(uint16_t(b[0] | (b[1] << 8))) / 65535.0f;
    float f;
    std::memcpy(&f, b, 4);
    return f;
}

const std::vector<ParamInfo>& nrrd_keys() {
    return file_texture::keys();
}

}  // namespace

namespace {
std::string strf_size(int w, int h) {
    return std::to_string(w) + "x" + std::to_string(h);
}
}  // namespace

bool is_nrrd_path(const std::string& name) {
    const std::string l = lower(name);
    return l.size() > 5 && (l.ends_with(".nrrd") || l.ends_with(".nhdr"));
}

namespace {
// The texture's size from the file's, its `up` axis made w.
TextureShape shape_of(const NrrdHeader& h, int up) {
    const int n[3] = {h.nx, h.ny, h.nz};
    const int u = up == 0 ? 1 : 0, v = up == 2 ? 1 : 2;
    if (size_t(h.nx) * size_t(h.ny) * size_t(h.nz) > kMaxVoxels)
        throw Error(h.path, "more voxels than a texture may have");
    return {n[u], n[v], n[up]};
}
}  // namespace

TextureShape nrrd_shape(const Params& p) {
    p.check_keys(nrrd_keys());
    return shape_of(read_header(p.name()), up_axis(p));
}

Volume nrrd_texture(const Params& p, const TextureContext& ctx) {
    p.check_keys(nrrd_keys());
    const int up = up_axis(p);
    const NrrdHeader h = read_header(p.name());
    const TextureShape shape = shape_of(h, up);
    const Conversion conv(p, ctx, shape.nz);
    Volume vol = make_volume(shape.nx, shape.ny, shape.nz, p.name());
    const std::vector<uint8_t> data = read_data(h);
    VolumeLevel& l = vol.levels[0];
    const int u = up == 0 ? 1 : 0, v = up == 2 ? 1 : 2;
    const size_t bytes = h.sample_bytes(), C = size_t(h.channels);
    bool finite = true;
    for (int z = 0; z < h.nz; ++z)
        for (int y = 0; y < h.ny; ++y)
            for (int x = 0; x < h.nx; ++x) {
                const size_t k = ((size_t(z) * size_t(h.ny) + size_t(y)) * size_t(h.nx) + size_t(x)) * C;
                float c[4] = {0, 0, 0, 0};
                for (size_t i = 0; i < C; ++i) c[i] = sample(h, &data[(k + i) * bytes]);
                for (size_t i = 0; i < C; ++i) finite = finite && std::isfinite(c[i]);
                const int p3[3] = {x, y, z};
                l.rgba[l.index(p3[u], p3[v], p3[up])] = conv.texel(c, C);
            }
    if (!finite) throw Error(p.name(), "holds samples that are not finite (NaN or infinity)");
    return vol;
}

namespace {

// The slices of a stack: a printf pattern's files from 0 (or from 1 where there is no 0) to the first
// missing one, or a folder's PNG files in name order.
std::vector<std::string> slice_paths(const std::string& name) {
    std::vector<std::string> paths;
    std::error_code ec;
    if (std::filesystem::is_directory(name, ec)) {
        for (const auto& e : std::filesystem::directory_iterator(name, ec))
            if (lower(e.path().extension().string()) == ".png") paths.push_back(e.path().string());
        std::sort(paths.begin(), paths.end());
        if (paths.empty()) throw Error(name, "a folder with no PNG slices");
        return paths;
    }
    if (!is_numbered_pattern(name)) throw Error(name, "a slice pattern takes one %d (slice_%03d.png)");
    try {
        return numbered_paths(name, 65536);
    } catch (const Error& e) {
        throw Error(name, "no slices: " + e.problem().substr(e.problem().find(':') + 2));
    }
}

struct Slice {
    int w = 0, h = 0, n = 0;
    std::vector<uint16_t> px;
};
Slice read_slice(const std::string& path) {
    require_png_end(path);
    Slice s;
    uint16_t* data = stbi_load_16(path.c_str(), &s.w, &s.h, &s.n, 0);
    if (!data) throw Error(path, std::string("cannot read PNG: ") + stbi_failure_reason());
    s.px.assign(data, data + size_t(s.w) * size_t(s.h) * size_t(s.n));
    stbi_image_free(data);
    return s;
}

const std::vector<ParamInfo>& slice_keys() {
    static const std::vector<ParamInfo> keys = {nrrd_keys()[0], nrrd_keys()[1], nrrd_keys()[2]};
    return keys;
}

}  // namespace

bool is_slice_stack(const std::string& name) {
    std::error_code ec;
    const std::string l = lower(name);
    return (l.ends_with(".png") && name.find('%') != std::string::npos) ||
           (!name.empty() && std::filesystem::is_directory(name, ec));
}

namespace {
// The stack's size from its first slice and its count.
TextureShape shape_of(const std::string& name, const std::vector<std::string>& paths) {
    int w = 0, h = 0, n = 0;
    if (!stbi_info(paths.front().c_str(), &w, &h, &n)) throw Error(paths.front(), "not a PNG slice");
    if (size_t(w) * size_t(h) * paths.size() > kMaxVoxels)
        throw Error(name, "more voxels than a texture may have");
    return {w, h, int(paths.size())};
}
}  // namespace

TextureShape slice_shape(const Params& p) {
    p.check_keys(slice_keys());
    return shape_of(p.name(), slice_paths(p.name()));
}

Volume slice_texture(const Params& p, const TextureContext& ctx) {
    p.check_keys(slice_keys());
    const std::vector<std::string> paths = slice_paths(p.name());
    const TextureShape shape = shape_of(p.name(), paths);
    const Conversion conv(p, ctx, shape.nz);
    Volume vol = make_volume(shape.nx, shape.ny, shape.nz, p.name());
    VolumeLevel& l = vol.levels[0];
    int channels = 0;
    for (int z = 0; z < shape.nz; ++z) {
        const Slice s = read_slice(paths[size_t(z)]);
        if (s.w != shape.nx || s.h != shape.ny)
            throw Error(paths[size_t(z)],
                        strf_size(s.w, s.h) + ", where the first slice is " + strf_size(shape.nx, shape.ny));
        if (z == 0) channels = s.n;
        if (s.n != channels)
            throw Error(paths[size_t(z)], std::to_string(s.n) + " channels, where the first slice has " +
                                              std::to_string(channels));
        for (int y = 0; y < s.h; ++y)
            for (int x = 0; x < s.w; ++x) {
                float c[4];
                for (int i = 0; i < s.n; ++i)
                    c[i] = float(s.px[(size_t(y) * size_t(s.w) + size_t(x)) * size_t(s.n) + size_t(i)]) /
                           65535.0f;
                l.rgba[l.index(x, s.h - 1 - y, z)] = conv.texel(c, size_t(s.n));  // (rows go down, v up)
            }
    }
    return vol;
}

namespace {
// A float NRRD of `channels` values per voxel (gzip), replacing `path` only with a complete file.
void write_float_nrrd(const std::string& path, const float* values, int channels, const char* kind,
                      const VolumeLevel& l, const std::string& comment, float unit_length) {
    const size_t bytes = sizeof(float) * size_t(channels) * l.voxel_count();
    z_stream z{};
    if (deflateInit2(&z, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY) != Z_OK)
        throw Error(path, "cannot start gzip encoding");
    std::vector<uint8_t> packed(deflateBound(&z, uLong(bytes)) + 64);
    z.next_in = reinterpret_cast<Bytef*>(const_cast<float*>(values));
    z.avail_in = uInt(bytes);
    z.next_out = packed.data();
    z.avail_out = uInt(packed.size());
    const int rc = deflate(&z, Z_FINISH);
    packed.resize(packed.size() - std::min<size_t>(packed.size(), z.avail_out));
    deflateEnd(&z);
    if (rc != Z_STREAM_END) throw Error(path, "gzip encoding failed");
    char header[768];
    std::snprintf(
        header, sizeof header,
        "NRRD0004\n# meso texture: %s\ntype: float\ndimension: 4\nsizes: %d %d %d %d\n"
        "kinds: %s domain domain domain\nencoding: gzip\nendian: little\nmeso_unit_length:=%.9g\n\n",
        comment.c_str(), channels, l.nx, l.ny, l.nz, kind, double(unit_length));
    write_atomically(path, [&](const std::string& tmp) {
        std::ofstream out(tmp, std::ios::binary);
        out.write(header, std::streamsize(std::strlen(header)));
        out.write(reinterpret_cast<const char*>(packed.data()), std::streamsize(packed.size()));
        if (!out) throw Error(path, "cannot be written");
    });
}
}  // namespace

void write_nrrd_texture(const Volume& volume, const std::string& path, float unit_length) {
    if (volume.levels.empty()) throw Error(path, "the texture has no levels");
    VolumeLevel unpacked;  // (a packed volume's floats back from its words)
    const VolumeLevel& l = float_level(volume.base(), unpacked);
    // (glm::vec4 and vec3: 4 and 3 floats, x fastest.)
    write_float_nrrd(path, &l.rgba[0].x, 4, "RGBA-color", l,
                     "straight colour, and the alpha of a path of length L0", unit_length);
    if (l.normals.size() >= l.voxel_count()) {
        std::string normals = path;
        normals.insert(normals.size() - 5, ".normals");  // (path ends in .nrrd)
        write_float_nrrd(normals, &l.normals[0].x, 3, "3-normal", l,
                         "unit normals of " + std::filesystem::path(path).filename().string() +
                             ", out of dense matter (zero where alpha is flat)",
                         unit_length);
    }
}

}  // namespace meso
