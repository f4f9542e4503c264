// A PLY reader of our own (ASCII and binary, either byte order): assimp 5.2's PLY loader hangs on a
// truncated header and crashes on a truncated body, and a scanned mesh is the most common PLY a user
// brings. Every read is bounds-checked; counts are checked against the bytes left before allocating.
#include <algorithm>
#include <bit>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <sstream>

#include "mesh/ply.h"
#include "meso/error.h"

namespace meso {

namespace {

enum class Type { I8, U8, I16, U16, I32, U32, F32, F64 };

bool parse_type(const std::string& s, Type& t) {
    static const std::pair<const char*, Type> names[] = {
        {"char", Type::I8},   {"int8", Type::I8},     {"uchar", Type::U8},   {"uint8", Type::U8},
        {"short", Type::I16}, {"int16", Type::I16},   {"ushort", Type::U16}, {"uint16", Type::U16},
        {"int", Type::I32},   {"int32", Type::I32},   {"uint", Type::U32},   {"uint32", Type::U32},
        {"float", Type::F32}, {"float32", Type::F32}, {"double", Type::F64}, {"float64", Type::F64}};
    for (auto& [n, ty] : names)
        if (s == n) return t = ty, true;
    return false;
}
size_t type_size(Type t) {
    switch (t) {
        case Type::I8:
        case Type::U8:
            return 1;
        case Type::I16:
        case Type::U16:
            return 2;
        case Type::I32:
        case Type::U32:
        case Type::F32:
            return 4;
        case Type::F64:
            return 8;
    }
    return 0;
}

struct Property {
    std::string name;
    bool list = false;
    Type count_type = Type::U8, type = Type::F32;
};
struct Element {
    std::string name;
    size_t count = 0;
    std::vector<Property> props;
};

class Reader {
  public:
    Reader(const std::string& path, std::string bytes) : path_(path), data_(std::move(bytes)) {}

    TriangleMesh read() {
        parse_header();
        TriangleMesh m;
        for (const Element& e : elements_) {
            if (e.name == "vertex")
                read_vertices(e, m);
            else if (e.name == "face")
                read_faces(e, m);
            else
                for (size_t i = 0; i < e.count; ++i)
                    for (const auto& p : e.props) skip(p);
        }
        return m;
    }

  private:
    [[noreturn]] void fail(const std::string& why) const { throw Error(path_, why); }

    void parse_header() {
        size_t end = data_.find("end_header");
        if (data_.compare(0, 3, "ply") != 0) fail("not a PLY file (no 'ply' magic)");
        if (end == std::string::npos) fail("truncated PLY header (no end_header)");
        size_t nl = data_.find('\n', end);
        if (nl == std::string::npos) fail("truncated PLY header");
        pos_ = nl + 1;
        std::istringstream in(data_.substr(0, end));
        std::string line;
        std::getline(in, line);
        bool have_format = false;
        while (std::getline(in, line)) {
            if (!line.empty() && line.back() == '\r') line.pop_back();
            std::istringstream ls(line);
            std::string kw;
            ls >> kw;
            if (kw.empty() || kw == "comment" || kw == "obj_info") continue;
            if (kw == "format") {
                std::string f, version;
                ls >> f >> version;
                if (f == "ascii")
                    ascii_ = true;
                else if (f == "binary_little_endian")
                    big_ = false;
                else if (f == "binary_big_endian")
                    big_ = true;
                else
                    fail("unknown PLY format '" + f + "'");
                have_format = true;
            } else if (kw == "element") {
                Element e;
                double count = -1;
                ls >> e.name >> count;
                if (ls.fail() || count < 0 || count > 1e10 || count != double(size_t(count)))
                    fail("bad element line '" + line + "'");
                e.count = size_t(count);
                elements_.push_back(e);
            } else if (kw == "property") {
                if (elements_.empty()) fail("property before any element");
                Property p;
                std::string t;
                ls >> t;
                if (t == "list") {
                    std::string ct, it;
                    ls >> ct >> it >> p.name;
                    p.list = true;
                    if (!parse_type(ct, p.count_type) || !parse_type(it, p.type))
                        fail("bad property line '" + line + "'");
                } else {
                    ls >> p.name;
                    if (!parse_type(t, p.type)) fail("bad property type '" + t + "'");
                }
                if (p.name.empty()) fail("bad property line '" + line + "'");
                elements_.back().props.push_back(p);
            }
            // Other lines are not PLY, but exporters write them (Blender 2.4: "Created by ..."); other
            // readers skip them, and so do we.
        }
        if (!have_format) fail("PLY header has no format line");
        // Fixed-size binary elements must fit in what is left: refuse before allocating.
        if (!ascii_) {
            size_t need = 0;
            for (const Element& e : elements_) {
                size_t row = 0;
                for (const auto& p : e.props) row += p.list ? type_size(p.count_type) : type_size(p.type);
                if (row && e.count > (data_.size() - pos_) / row)
                    fail("truncated: " + e.name + " data is incomplete");
                need += e.count * row;
                if (need > data_.size() - pos_) fail("truncated: " + e.name + " data is incomplete");
            }
        }
    }

    double value(Type t) {
        if (ascii_) {
            while (pos_ < data_.size() && std::isspace((unsigned char)data_[pos_])) ++pos_;
            if (pos_ >= data_.size()) fail("truncated: unexpected end of data");
            const char* b = data_.c_str() + pos_;
            char* e = nullptr;
            double v = std::strtod(b, &e);
            if (e == b) fail("bad number at byte " + std::to_string(pos_));
            pos_ += size_t(e - b);
            return v;
        }
        const size_t n = type_size(t);
        if (pos_ + n > data_.size()) fail("truncated: unexpected end of data");
        unsigned char b[8];
        std::memcpy(b, data_.data() + pos_, n);
        pos_ += n;
        if (big_ != (std::endian::native == std::endian::big)) std::reverse(b, b + n);
        switch (t) {
            case Type::I8: {
                int8_t v;
                std::memcpy(&v, b, 1);
                return v;
            }
            case Type::U8:
                return b[0];
            case Type::I16: {
                int16_t v;
                std::memcpy(&v, b, 2);
                return v;
            }
            case Type::U16: {
                uint16_t v;
                std::memcpy(&v, b, 2);
                return v;
            }
            case Type::I32: {
                int32_t v;
                std::memcpy(&v, b, 4);
                return v;
            }
            case Type::U32: {
                uint32_t v;
                std::memcpy(&v, b, 4);
                return v;
            }
            case Type::F32: {
                float v;
                std::memcpy(&v, b, 4);
                return v;
            }
            case Type::F64: {
                double v;
                std::memcpy(&v, b, 8);
                return v;
            }
        }
        return 0;
    }
    size_t list_count(const Property& p) {
        double c = value(p.count_type);
        if (!(c >= 0 && c <= 65536)) fail("bad list length " + std::to_string(c));
        return size_t(c);
    }
    void skip(const Property& p) {
        size_t n = p.list ? list_count(p) : 1;
        for (size_t i = 0; i < n; ++i) value(p.type);
    }

    void read_vertices(const Element& e, TriangleMesh& m) {
        int ix = -1, iy = -1, iz = -1, inx = -1, iny = -1, inz = -1, iu = -1, iv = -1;
        for (size_t k = 0; k < e.props.size(); ++k) {
            const std::string& n = e.props[k].name;
            int i = int(k);
            if (n == "x")
                ix = i;
            else if (n == "y")
                iy = i;
            else if (n == "z")
                iz = i;
            else if (n == "nx")
                inx = i;
            else if (n == "ny")
                iny = i;
            else if (n == "nz")
                inz = i;
            else if (n == "u" || n == "s" || n == "texture_u" || n == "texture_s")
                iu = i;
            else if (n == "v" || n == "t" || n == "texture_v" || n == "texture_t")
                iv = i;
        }
        if (ix < 0 || iy < 0 || iz < 0) fail("vertex element has no x, y, z");
        if (ascii_ && e.count > data_.size()) fail("truncated: vertex data is incomplete");
        const bool normals = inx >= 0 && iny >= 0 && inz >= 0, uvs = iu >= 0 && iv >= 0;
        m.positions.resize(e.count);
        if (normals) m.normals.resize(e.count);
        if (uvs) m.uvs.resize(e.count);
        std::vector<double> row(e.props.size());
        for (size_t i = 0; i < e.count; ++i) {
            for (size_t k = 0; k < e.props.size(); ++k) {
                if (e.props[k].list)
                    skip(e.props[k]), row[k] = 0;
                else
                    row[k] = value(e.props[k].type);
            }
            m.positions[i] =
                glm::vec3(float(row[size_t(ix)]), float(row[size_t(iy)]), float(row[size_t(iz)]));
            if (normals)
                m.normals[i] =
                    glm::vec3(float(row[size_t(inx)]), float(row[size_t(iny)]), float(row[size_t(inz)]));
            if (uvs) m.uvs[i] = glm::vec2(float(row[size_t(iu)]), float(row[size_t(iv)]));
        }
    }

    void read_faces(const Element& e, TriangleMesh& m) {
        int idx = -1;
        for (size_t k = 0; k < e.props.size(); ++k)
            if (e.props[k].list && (e.props[k].name == "vertex_indices" || e.props[k].name == "vertex_index"))
                idx = int(k);
        if (idx < 0) fail("face element has no vertex_indices list");
        std::vector<uint32_t> poly;
        for (size_t i = 0; i < e.count; ++i)
            for (size_t k = 0; k < e.props.size(); ++k) {
                if (int(k) != idx) {
                    skip(e.props[k]);
                    continue;
                }
                size_t n = list_count(e.props[k]);
                poly.clear();
                for (size_t j = 0; j < n; ++j) {
                    double v = value(e.props[k].type);
                    if (!(v >= 0 && v < 4294967295.0))
                        fail("face " + std::to_string(i) + " has a bad vertex index");
                    poly.push_back(uint32_t(v));
                }
                for (size_t j = 2; j < poly.size(); ++j)
                    m.indices.insert(m.indices.end(), {poly[0], poly[j - 1], poly[j]});
            }
    }

    std::string path_, data_;
    size_t pos_ = 0;
    bool ascii_ = false, big_ = false;
    std::vector<Element> elements_;
};

}  // namespace

TriangleMesh read_ply(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error(path, "cannot open for reading");
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    return Reader(path, std::move(bytes)).read();
}

}  // namespace meso
