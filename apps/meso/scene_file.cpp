#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

#include "meso/error.h"
#include "options.h"

namespace meso::app {

namespace {

using nlohmann::json;

struct Reader {
    std::string file;

    [[noreturn]] void fail(const std::string& where, const std::string& what) const {
        throw Error(file, (where.empty() ? "/" : where) + ": " + what);
    }
    void keys(const json& j, const std::string& where, const std::vector<std::string>& known) const {
        if (!j.is_object()) fail(where, "expected an object");
        for (auto it = j.begin(); it != j.end(); ++it) {
            bool ok = false;
            for (const auto& k : known) ok = ok || k == it.key();
            if (!ok) {
                std::string list;
                for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
                fail(where + "/" + it.key(), "unknown key (valid: " + list + ")");
            }
        }
    }
    double number(const json& j, const std::string& where) const {
        if (!j.is_number()) fail(where, "expected a number");
        double v = j.get<double>();
        if (!std::isfinite(v)) fail(where, "expected a finite number");
        return v;
    }
    int integer(const json& j, const std::string& where) const {
        double v = number(j, where);
        if (v != std::floor(v) || std::abs(v) > 1e9) fail(where, "expected an integer");
        return int(v);
    }
    bool boolean(const json& j, const std::string& where) const {
        if (!j.is_boolean()) fail(where, "expected true or false");
        return j.get<bool>();
    }
    std::string string(const json& j, const std::string& where) const {
        if (!j.is_string()) fail(where, "expected a string");
        return j.get<std::string>();
    }
    // An array of n numbers, as the "X,Y,Z" text the command line takes.
    std::string numbers(const json& j, size_t n, const std::string& where) const {
        if (!j.is_array() || j.size() != n)
            fail(where, "expected an array of " + std::to_string(n) + " numbers");
        std::ostringstream out;
        out.precision(9);
        for (size_t i = 0; i < n; ++i) out << (i ? "," : "") << number(j[i], where + "/" + std::to_string(i));
        return out.str();
    }
};

}  // namespace

void apply_scene_file(const std::string& path, SceneOptions& s, RenderOptions& r, PaperRow& paper) {
    std::ifstream in(path);
    if (!in) throw Error(path, std::filesystem::exists(path) ? "cannot open for reading" : "no such file");
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    json j;
    try {
        j = json::parse(text);
    } catch (const json::parse_error& e) {
        size_t line = 1, column = 1;
        for (size_t i = 0; i < std::min(e.byte > 0 ? e.byte - 1 : 0, text.size()); ++i)
            text[i] == '\n' ? (++line, column = 1) : ++column;
        throw Error(path,
                    "line " + std::to_string(line) + ", column " + std::to_string(column) + ": invalid JSON");
    }
    Reader rd{path};
    rd.keys(j, "", {"name",        "mesh",
                    "uv",          "texture",
                    "thickness",   "fit_thickness",
                    "unit_length", "tiling",
                    "width",       "height",
                    "camera",      "lights",
                    "samples",     "sort",
                    "opaque",      "unlit",
                    "background",  "base_color",
                    "draw_base",   "mip_level",
                    "paper",       "min_samples_per_voxel"});
    if (j.contains("name")) paper.name = rd.string(j["name"], "/name");
    if (j.contains("mesh")) {
        s.mesh = rd.string(j["mesh"], "/mesh");
        // A relative file path is relative to the scene file's folder.
        namespace fs = std::filesystem;
        fs::path candidate = fs::path(path).parent_path() / s.mesh;
        std::error_code ec;
        if (!fs::path(s.mesh).is_absolute() && fs::exists(candidate, ec) &&
            fs::is_regular_file(candidate, ec))
            s.mesh = candidate.string();
    }
    if (j.contains("uv")) s.uv = rd.string(j["uv"], "/uv");
    if (j.contains("texture")) s.texture = rd.string(j["texture"], "/texture");
    if (j.contains("thickness")) s.thickness = float(rd.number(j["thickness"], "/thickness"));
    if (j.contains("fit_thickness")) s.fit_thickness = rd.boolean(j["fit_thickness"], "/fit_thickness");
    if (j.contains("unit_length")) s.unit_length = float(rd.number(j["unit_length"], "/unit_length"));
    if (j.contains("tiling")) s.tiling = rd.numbers(j["tiling"], 2, "/tiling");
    if (j.contains("width")) s.width = rd.integer(j["width"], "/width");
    if (j.contains("height")) s.height = rd.integer(j["height"], "/height");
    if (j.contains("camera")) {
        const json& c = j["camera"];
        rd.keys(c, "/camera", {"eye", "target", "up", "fov"});
        if (c.contains("eye")) s.eye = rd.numbers(c["eye"], 3, "/camera/eye");
        if (c.contains("target")) s.target = rd.numbers(c["target"], 3, "/camera/target");
        if (c.contains("up")) s.up = rd.numbers(c["up"], 3, "/camera/up");
        if (c.contains("fov")) s.fov = float(rd.number(c["fov"], "/camera/fov"));
    }
    if (j.contains("lights")) {
        const json& ls = j["lights"];
        if (!ls.is_array()) rd.fail("/lights", "expected an array of lights");
        r.lights.clear();
        for (size_t i = 0; i < ls.size(); ++i) {
            const std::string where = "/lights/" + std::to_string(i);
            const json& l = ls[i];
            rd.keys(l, where, {"type", "direction", "position", "color"});
            const std::string type = l.contains("type") ? rd.string(l["type"], where + "/type") : "";
            std::string text;
            if (type == "dir") {
                if (!l.contains("direction")) rd.fail(where, "a dir light needs a direction");
                text = "dir:" + rd.numbers(l["direction"], 3, where + "/direction");
            } else if (type == "point") {
                if (!l.contains("position")) rd.fail(where, "a point light needs a position");
                text = "point:" + rd.numbers(l["position"], 3, where + "/position");
            } else {
                rd.fail(where + "/type", "expected \"dir\" or \"point\"");
            }
            if (l.contains("color")) text += ":" + rd.numbers(l["color"], 3, where + "/color");
            r.lights.push_back(text);
        }
    }
    if (j.contains("samples")) r.samples = rd.integer(j["samples"], "/samples");
    if (j.contains("min_samples_per_voxel"))
        r.min_samples_per_voxel = float(rd.number(j["min_samples_per_voxel"], "/min_samples_per_voxel"));
    if (j.contains("sort")) r.sort = rd.string(j["sort"], "/sort");
    if (j.contains("opaque")) r.opaque = rd.boolean(j["opaque"], "/opaque");
    if (j.contains("unlit")) r.unlit = rd.boolean(j["unlit"], "/unlit");
    if (j.contains("background")) r.background = rd.numbers(j["background"], 4, "/background");
    if (j.contains("base_color")) r.base_color = rd.numbers(j["base_color"], 3, "/base_color");
    if (j.contains("draw_base")) r.no_base = !rd.boolean(j["draw_base"], "/draw_base");
    if (j.contains("mip_level")) r.mip_level = rd.integer(j["mip_level"], "/mip_level");
    if (j.contains("paper")) {
        const json& p = j["paper"];
        rd.keys(p, "/paper", {"triangles", "samples", "fps", "texture"});
        if (p.contains("triangles")) paper.triangles = rd.integer(p["triangles"], "/paper/triangles");
        if (p.contains("samples")) paper.samples = rd.integer(p["samples"], "/paper/samples");
        if (p.contains("fps")) paper.fps = rd.number(p["fps"], "/paper/fps");
        if (p.contains("texture")) paper.texture = rd.string(p["texture"], "/paper/texture");
    }
}

}  // namespace meso::app
