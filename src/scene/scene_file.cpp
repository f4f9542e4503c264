#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

#include "meso/error.h"
#include "meso/scene.h"

namespace meso {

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
    // An array of n numbers.
    std::vector<float> numbers(const json& j, size_t n, const std::string& where) const {
        if (!j.is_array() || j.size() != n)
            fail(where, "expected an array of " + std::to_string(n) + " numbers");
        std::vector<float> out;
        for (size_t i = 0; i < n; ++i) out.push_back(float(number(j[i], where + "/" + std::to_string(i))));
        return out;
    }
    glm::vec3 vec3(const json& j, const std::string& where) const {
        const auto v = numbers(j, 3, where);
        return {v[0], v[1], v[2]};
    }
    // A number (the same for x, y, z) or an array of 3.
    glm::vec3 number_or_vec3(const json& j, const std::string& where) const {
        return j.is_number() ? glm::vec3(float(number(j, where))) : vec3(j, where);
    }
    // A library parser's error on a value of the file, named by the value's path.
    template <typename F>
    auto parsed(const std::string& where, F f) const {
        try {
            return f();
        } catch (const Error& e) {
            fail(where, e.problem());
        }
    }
    ShadowMode shadow_mode(const json& j, const std::string& where) const {
        const std::string m = string(j, where);
        return parsed(where, [&] { return parse_shadow_mode(m); });
    }
};

// A relative file path that exists next to the scene file is taken from there.
std::string relative_to(const std::string& scene_path, const std::string& value) {
    namespace fs = std::filesystem;
    const fs::path candidate = fs::path(scene_path).parent_path() / value;
    std::error_code ec;
    if (!value.empty() && !fs::path(value).is_absolute() && fs::exists(candidate, ec) &&
        fs::is_regular_file(candidate, ec))
        return candidate.string();
    return value;
}

}  // namespace

SceneDescription::UpAxis parse_up_axis(const std::string& text) {
    if (text == "auto") return SceneDescription::UpAxis::Auto;
    if (text == "y") return SceneDescription::UpAxis::Y;
    if (text == "z") return SceneDescription::UpAxis::Z;
    throw Error("up_axis", "unknown axis '" + text + "' (valid: auto, y, z)");
}

void read_scene_file(const std::string& path, SceneDescription& d) {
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
    } catch (const json::exception& e) {  // (a number out of range: "1e999")
        throw Error(path, std::string("invalid JSON: ") + e.what());
    }
    Reader rd{path};
    rd.keys(j, "",
            {"name",
             "mesh",
             "uv",
             "texture",
             "thickness",
             "fit_thickness",
             "unit_length",
             "tiling",
             "width",
             "height",
             "camera",
             "lights",
             "samples",
             "sort",
             "opaque",
             "unlit",
             "background",
             "base_color",
             "draw_base",
             "mip_level",
             "lod_bias",
             "paper",
             "min_samples_per_voxel",
             "max_samples_per_voxel",
             "fewer_samples_below",
             "tile_size",
             "spp",
             "up_axis",
             "shadows",
             "objects",
             "base_texture",
             "animation",
             "time",
             "ambient",
             "filter"});
    RenderSettings& r = d.render;
    if (j.contains("name")) d.name = rd.string(j["name"], "/name");
    if (j.contains("mesh")) {
        // A relative file path is relative to the scene file's folder.
        d.mesh = relative_to(path, rd.string(j["mesh"], "/mesh"));
    }
    if (j.contains("uv")) {
        const std::string uv = rd.string(j["uv"], "/uv");
        d.uv = rd.parsed("/uv", [&] { return parse_uv_mode(uv); });
    }
    if (j.contains("texture")) d.texture = rd.string(j["texture"], "/texture");
    if (j.contains("thickness")) d.thickness = float(rd.number(j["thickness"], "/thickness"));
    if (j.contains("fit_thickness")) d.fit_thickness = rd.boolean(j["fit_thickness"], "/fit_thickness");
    if (j.contains("unit_length")) d.unit_length = float(rd.number(j["unit_length"], "/unit_length"));
    if (j.contains("tiling")) {
        const auto t = rd.numbers(j["tiling"], 2, "/tiling");
        d.tiling = glm::vec2(t[0], t[1]);
    }
    if (j.contains("up_axis")) {
        const std::string a = rd.string(j["up_axis"], "/up_axis");
        d.up_axis = rd.parsed("/up_axis", [&] { return parse_up_axis(a); });
    }
    if (j.contains("tile_size")) d.tile_size = float(rd.number(j["tile_size"], "/tile_size"));
    if (j.contains("width")) d.view.width = rd.integer(j["width"], "/width");
    if (j.contains("height")) d.view.height = rd.integer(j["height"], "/height");
    if (j.contains("camera")) {
        const json& c = j["camera"];
        rd.keys(c, "/camera", {"eye", "target", "up", "fov", "ortho", "ortho_height", "orbit"});
        if (c.contains("eye")) d.view.eye = rd.vec3(c["eye"], "/camera/eye");
        if (c.contains("target")) d.view.target = rd.vec3(c["target"], "/camera/target");
        if (c.contains("up")) d.view.up = rd.vec3(c["up"], "/camera/up");
        if (c.contains("fov")) d.view.fov_degrees = float(rd.number(c["fov"], "/camera/fov"));
        if (c.contains("orbit")) {
            const json& o = c["orbit"];
            if (!o.is_array() || (o.size() != 2 && o.size() != 3))
                rd.fail("/camera/orbit", "expected [azimuth, elevation] or [azimuth, elevation, distance]");
            const auto v = rd.numbers(o, o.size(), "/camera/orbit");
            d.view.orbit = glm::vec3(v[0], v[1], o.size() == 3 ? v[2] : 0.0f);
        }
        if (c.contains("ortho")) d.view.orthographic = rd.boolean(c["ortho"], "/camera/ortho");
        if (c.contains("ortho_height")) {
            d.view.orthographic = true;
            d.view.ortho_height = float(rd.number(c["ortho_height"], "/camera/ortho_height"));
        }
    }
    if (j.contains("lights")) {
        const json& ls = j["lights"];
        if (!ls.is_array()) rd.fail("/lights", "expected an array of lights");
        r.lights.clear();
        for (size_t i = 0; i < ls.size(); ++i) {
            const std::string where = "/lights/" + std::to_string(i);
            const json& l = ls[i];
            rd.keys(l, where, {"type", "direction", "position", "color", "shadows"});
            const std::string type = l.contains("type") ? rd.string(l["type"], where + "/type") : "";
            Light::Type kind = Light::Type::Directional;
            glm::vec3 v;
            if (type == "dir") {
                if (!l.contains("direction")) rd.fail(where, "a dir light needs a direction");
                v = rd.vec3(l["direction"], where + "/direction");
            } else if (type == "point") {
                if (!l.contains("position")) rd.fail(where, "a point light needs a position");
                kind = Light::Type::Point;
                v = rd.vec3(l["position"], where + "/position");
            } else {
                rd.fail(where + "/type", "expected \"dir\" or \"point\"");
            }
            const glm::vec3 colour =
                l.contains("color") ? rd.vec3(l["color"], where + "/color") : glm::vec3(1.0f);
            r.lights.push_back(rd.parsed(where, [&] { return make_light(kind, v, colour); }));
            if (l.contains("shadows"))
                r.lights.back().shadows = rd.shadow_mode(l["shadows"], where + "/shadows");
        }
    }
    if (j.contains("samples")) r.samples = rd.integer(j["samples"], "/samples");
    if (j.contains("spp")) r.spp = rd.integer(j["spp"], "/spp");
    if (j.contains("min_samples_per_voxel"))
        r.min_samples_per_voxel = float(rd.number(j["min_samples_per_voxel"], "/min_samples_per_voxel"));
    if (j.contains("max_samples_per_voxel"))
        r.max_samples_per_voxel = float(rd.number(j["max_samples_per_voxel"], "/max_samples_per_voxel"));
    if (j.contains("fewer_samples_below"))
        r.fewer_samples_below = float(rd.number(j["fewer_samples_below"], "/fewer_samples_below"));
    if (j.contains("sort")) {
        const std::string sort = rd.string(j["sort"], "/sort");
        d.sort = rd.parsed("/sort", [&] { return parse_sort_method(sort); });
    }
    if (j.contains("opaque")) r.opaque = rd.boolean(j["opaque"], "/opaque");
    if (j.contains("unlit")) r.unlit = rd.boolean(j["unlit"], "/unlit");
    if (j.contains("background")) {
        // [r, g, b] (opaque) or [r, g, b, a]
        const json& bj = j["background"];
        const auto b = rd.numbers(bj, bj.is_array() && bj.size() == 3 ? 3 : 4, "/background");
        r.background = glm::vec4(b[0], b[1], b[2], b.size() == 4 ? b[3] : 1.0f);
    }
    if (j.contains("base_color")) r.base_colour = rd.vec3(j["base_color"], "/base_color");
    if (j.contains("draw_base")) r.draw_base = rd.boolean(j["draw_base"], "/draw_base");
    if (j.contains("filter")) {
        const std::string filter = rd.string(j["filter"], "/filter");
        d.filter = rd.parsed("/filter", [&] { return parse_mip_filter(filter); });
    }
    if (j.contains("lod_bias")) r.lod_bias = float(rd.number(j["lod_bias"], "/lod_bias"));
    if (j.contains("mip_level")) r.mip_level = std::max(-1, rd.integer(j["mip_level"], "/mip_level"));
    if (j.contains("shadows")) {
        const json& sh = j["shadows"];
        ShadowSettings& ss = r.shadows;
        if (sh.is_string()) {
            ss.mode = rd.shadow_mode(sh, "/shadows");
        } else {
            rd.keys(sh, "/shadows",
                    {"mode", "resolution", "threshold", "bias", "slope_bias", "layers", "medium_stride",
                     "medium_tolerance"});
            if (sh.contains("mode")) ss.mode = rd.shadow_mode(sh["mode"], "/shadows/mode");
            if (sh.contains("resolution"))
                ss.resolution = rd.integer(sh["resolution"], "/shadows/resolution");
            if (sh.contains("threshold"))
                ss.threshold = float(rd.number(sh["threshold"], "/shadows/threshold"));
            if (sh.contains("bias")) ss.bias = float(rd.number(sh["bias"], "/shadows/bias"));
            if (sh.contains("slope_bias"))
                ss.slope_bias = float(rd.number(sh["slope_bias"], "/shadows/slope_bias"));
            if (sh.contains("layers")) ss.layers = rd.integer(sh["layers"], "/shadows/layers");
            if (sh.contains("medium_stride"))
                ss.medium_stride = rd.integer(sh["medium_stride"], "/shadows/medium_stride");
            if (sh.contains("medium_tolerance"))
                ss.medium_tolerance = float(rd.number(sh["medium_tolerance"], "/shadows/medium_tolerance"));
        }
        rd.parsed("/shadows", [&] { return check_shadow_settings(ss), 0; });
    }
    if (j.contains("ambient")) {
        r.ambient = rd.number_or_vec3(j["ambient"], "/ambient");
        if (!(r.ambient.x >= 0.0f && r.ambient.y >= 0.0f && r.ambient.z >= 0.0f))
            rd.fail("/ambient", "must not be negative");
    }
    if (j.contains("base_texture")) {
        d.base_texture = rd.string(j["base_texture"], "/base_texture");
        d.base_texture = relative_to(path, d.base_texture);
    }
    if (j.contains("objects")) {
        const json& os = j["objects"];
        if (!os.is_array()) rd.fail("/objects", "expected an array of objects");
        d.objects.clear();
        for (size_t i = 0; i < os.size(); ++i) {
            const std::string where = "/objects/" + std::to_string(i);
            const json& o = os[i];
            ObjectDescription od;
            if (o.is_string()) {
                od.mesh = relative_to(path, rd.string(o, where));
            } else {
                rd.keys(o, where, {"mesh", "scale", "rotate", "translate", "color", "texture"});
                if (!o.contains("mesh")) rd.fail(where, "an object needs a mesh");
                od.mesh = relative_to(path, rd.string(o["mesh"], where + "/mesh"));
                if (o.contains("scale")) {
                    od.scale = rd.number_or_vec3(o["scale"], where + "/scale");
                    if (!(od.scale.x > 0.0f && od.scale.y > 0.0f && od.scale.z > 0.0f))
                        rd.fail(where + "/scale", "must be positive");
                }
                if (o.contains("rotate")) od.rotate = rd.vec3(o["rotate"], where + "/rotate");
                if (o.contains("translate")) od.translate = rd.vec3(o["translate"], where + "/translate");
                if (o.contains("color")) od.colour = rd.vec3(o["color"], where + "/color");
                if (o.contains("texture"))
                    od.texture = relative_to(path, rd.string(o["texture"], where + "/texture"));
            }
            d.objects.push_back(od);
        }
    }
    if (j.contains("time")) d.time = float(rd.number(j["time"], "/time"));
    if (j.contains("animation")) {
        const json& a = j["animation"];
        AnimationDescription& an = d.animation;
        rd.keys(a, "/animation",
                {"duration", "deform", "amplitude", "wavelength", "period", "axis", "thickness_amplitude",
                 "thickness_period", "drift", "sway", "sway_period", "texture_keys", "orbit", "recede",
                 "mesh_animation", "mesh_fps"});
        auto num = [&](const char* key, float& out) {
            if (a.contains(key)) out = float(rd.number(a[key], std::string("/animation/") + key));
        };
        num("duration", an.duration);
        if (a.contains("deform")) {
            const std::string k = rd.string(a["deform"], "/animation/deform");
            an.deform = rd.parsed("/animation/deform", [&] { return parse_deform(k); });
        }
        num("amplitude", an.amplitude), num("wavelength", an.wavelength), num("period", an.period);
        if (a.contains("axis")) an.axis = rd.vec3(a["axis"], "/animation/axis");
        num("thickness_amplitude", an.thickness_amplitude), num("thickness_period", an.thickness_period);
        if (a.contains("drift")) {
            const auto v = rd.numbers(a["drift"], 2, "/animation/drift");
            an.drift = glm::vec2(v[0], v[1]);
        }
        num("sway", an.sway), num("sway_period", an.sway_period);
        num("orbit", an.orbit), num("recede", an.recede);
        num("mesh_fps", an.mesh_fps);
        if (a.contains("mesh_animation")) {
            const json& m = a["mesh_animation"];
            an.mesh_animation = m.is_number_integer() ? std::to_string(m.get<long long>())
                                                      : rd.string(m, "/animation/mesh_animation");
        }
        if (a.contains("texture_keys")) {
            const json& ks = a["texture_keys"];
            if (!ks.is_array()) rd.fail("/animation/texture_keys", "expected an array");
            for (size_t i = 0; i < ks.size(); ++i) {
                const std::string where = "/animation/texture_keys/" + std::to_string(i);
                rd.keys(ks[i], where, {"key", "rate", "mean", "amplitude", "period"});
                AnimationDescription::TextureKey k;
                if (!ks[i].contains("key")) rd.fail(where, "needs a key");
                k.key = rd.string(ks[i]["key"], where + "/key");
                for (auto [name, out] :
                     {std::pair{"rate", &k.rate}, std::pair{"mean", &k.mean},
                      std::pair{"amplitude", &k.amplitude}, std::pair{"period", &k.period}})
                    if (ks[i].contains(name)) *out = float(rd.number(ks[i][name], where + "/" + name));
                an.texture_keys.push_back(k);
            }
        }
    }
    if (j.contains("paper")) {
        const json& p = j["paper"];
        PaperFigures& paper = d.paper;
        rd.keys(p, "/paper", {"triangles", "samples", "fps", "texture"});
        if (p.contains("triangles")) paper.triangles = rd.integer(p["triangles"], "/paper/triangles");
        if (p.contains("samples")) paper.samples = rd.integer(p["samples"], "/paper/samples");
        if (p.contains("fps")) paper.fps = rd.number(p["fps"], "/paper/fps");
        if (p.contains("texture")) paper.texture = rd.string(p["texture"], "/paper/texture");
    }
}

}  // namespace meso
