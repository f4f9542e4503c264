// Scenes and their policies (DESIGN section 15): what makes any mesh render something sensible with no
// options, kept out of the command so that the viewer and library users get the same.
#include "meso/scene.h"

#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "core/parallel.h"
#include "core/position_key.h"
#include "meso/error.h"
#include "meso/image.h"
#include "render/shading.h"
#include "volume/procedural.h"

namespace meso {

namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

template <typename... Args>
std::string strf(const char* format, Args... args) {
    char buffer[1024];
    std::snprintf(buffer, sizeof buffer, format, args...);
    return buffer;
}

// For each vertex of the mapped mesh, the file's vertex at the same rest position (the mapping moves
// none; it copies some at uv seams).
std::vector<uint32_t> follow_sources(const std::vector<glm::vec3>& mesh, const std::vector<glm::vec3>& source,
                                     const std::string& name) {
    std::unordered_map<PositionKey, uint32_t, PositionHash> at;
    for (size_t i = 0; i < source.size(); ++i) at.emplace(PositionKey::of(source[i]), uint32_t(i));
    std::vector<uint32_t> out(mesh.size());
    for (size_t i = 0; i < mesh.size(); ++i) {
        const auto it = at.find(PositionKey::of(mesh[i]));
        if (it == at.end()) throw Error(name, "a vertex of the processed mesh follows none of the file's");
        out[i] = it->second;
    }
    return out;
}

// The mesh's vertices where the file's motion has them at `time`: turned Y-up as the mesh was, each
// copy following its source, each midpoint of a refinement the middle of its edge.
std::vector<glm::vec3> file_pose(const Scene& sc, float time) {
    std::vector<glm::vec3> p = sc.motion->positions(time);
    if (sc.motion_z_up)
        for (glm::vec3& v : p) v = glm::vec3(v.x, v.z, -v.y);
    const size_t n = sc.motion_source.size();
    std::vector<glm::vec3> out(n + sc.motion_midpoints.size());
    for (size_t i = 0; i < n; ++i) out[i] = p[sc.motion_source[i]];
    for (size_t k = 0; k < sc.motion_midpoints.size(); ++k)
        out[n + k] = 0.5f * (out[sc.motion_midpoints[k][0]] + out[sc.motion_midpoints[k][1]]);
    return out;
}

// Before a fit of the default thickness: edges longer than twice the thickness are split, so that the
// fitted thickness (per vertex, tapering at a slope of one half) can thin around a conflict and keep
// the rest of a large triangle (a ground plane of two triangles, a wall) at full thickness. A mesh
// with a thickness asked for keeps its triangles (the paper's scenes keep their counts).
void refine_for_fit(Scene& sc, float h) {
    const size_t before = sc.mesh.triangle_count();
    // (A mesh file's motion moves each midpoint with its edge's ends.)
    const size_t added = refine_long_edges(sc.mesh, 2.0f * h, std::max<size_t>(4 * before, 200000),
                                           sc.motion ? &sc.motion_midpoints : nullptr);
    if (added)
        sc.notes.push_back({SceneNote::Kind::Detail,
                            strf("mesh %s: split its long edges for the fitted shell: %zu -> %zu triangles",
                                 sc.description.mesh.c_str(), before, sc.mesh.triangle_count())});
}

// The shell with today's thickness policy; fills sc.shell, sc.shell_options and the summary's note on
// how the thickness was chosen.
std::string build_shell_policy(const SceneDescription& d, const Bounds& bounds, Scene& sc) {
    const float fraction = d.default_mesh() ? 0.12f : 0.05f;
    const bool per_tile = sc.tile_size > 0.0f;
    const float first = per_tile ? kThicknessPerTile * sc.tile_size : fraction * bounds.radius;
    float h = d.thickness ? *d.thickness : first;
    sc.shell_options.thickness = h;
    sc.shell_options.tiling = sc.tiling;
    sc.shell_options.fit_thickness = d.fit_thickness;
    if (sc.shell_options.fit_thickness && !d.thickness) refine_for_fit(sc, h);
    // A default thickness that folds the shell in a tight concavity is thinned there (fit_thickness),
    // and halved only if even that fails; a thickness the user asked for is never changed without
    // fit_thickness: that fold is an error.
    std::string reduced;
    for (int attempt = 0;; ++attempt) {
        try {
            sc.shell = build_shell(sc.mesh, sc.shell_options);
            break;
        } catch (const Error& e) {
            const bool folded = e.input() == "shell" && e.problem().rfind("folded", 0) == 0;
            if (!folded || d.thickness || attempt == 6) {
                if (e.input() != "shell") throw;
                throw Error(d.mesh + ": shell", e.problem());  // name the mesh the shell was built from
            }
            if (!sc.shell_options.fit_thickness) {
                sc.shell_options.fit_thickness = true;
                refine_for_fit(sc, h);  // only a default thickness gets here
                reduced = per_tile ? strf(" (%g of the tile, fitted where the shell would fold)",
                                          double(kThicknessPerTile))
                                   : strf(" (%g%% of the bounding radius, fitted where the shell would fold)",
                                          double(fraction) * 100.0);
                continue;
            }
            reduced = strf(" (reduced from %g, where even the fitted shell folded)",
                           double(first));  // only a default thickness gets here
            h *= 0.5f;
            sc.shell_options.thickness = h;
        }
    }
    if (d.thickness) return "";
    if (!reduced.empty()) return reduced;
    if (per_tile) return strf(" (%g of the tile)", double(kThicknessPerTile));
    return d.default_mesh() ? " (default scene: 12% of the radius)" : " (5% of the bounding radius)";
}

void add_shell_notes(const SceneDescription& d, const std::string& how, Scene& sc) {
    auto note = [&](SceneNote::Kind k, std::string text) { sc.notes.push_back({k, std::move(text)}); };
    for (const auto& w : sc.shell.warnings) note(SceneNote::Kind::Warning, d.mesh + ": " + w);
    const ShellStats& st = sc.shell.stats;
    if (st.thinned_vertices)
        note(SceneNote::Kind::Summary,
             strf("shell thinned over %.1f%% of the area, where it would fold or run into another sheet "
                  "(there to %.0f%% of the thickness on average, %.1f%% at least; %zu of %u vertices)",
                  100.0 * double(st.thinned_area_fraction), 100.0 * double(st.thinned_mean_scale),
                  100.0 * double(st.min_thickness_scale), st.thinned_vertices, sc.shell.base_vertex_count));
    if (st.intersecting_tet_pairs)
        note(SceneNote::Kind::Warning,
             d.mesh + ": " + std::to_string(st.intersecting_tet_pairs) +
                 " pairs of tets intersect where the mesh's own surfaces meet or cross (no thickness "
                 "parts them); the visibility order is approximate where they overlap");
    const std::string mapping =
        sc.tile_size > 0.0f ? strf("tile %g%s", double(sc.tile_size), d.tile_size ? "" : " (area / 72)")
                            : strf("tiling %gx%g", double(sc.tiling.x), double(sc.tiling.y));
    const std::string stretch =
        sc.uv_stretch.measured ? strf("; uv %s: density spread %.2f, anisotropy %.2f", sc.uv_source.c_str(),
                                      double(sc.uv_stretch.density_spread), double(sc.uv_stretch.anisotropy))
                               : "";
    note(SceneNote::Kind::Summary,
         strf("mesh %s: %zu triangles -> shell: %zu tets, thickness %g%s, %s%s (%.1f ms)", d.mesh.c_str(),
              sc.shell.stats.triangles, sc.shell.tet_count(), double(sc.shell_options.thickness), how.c_str(),
              mapping.c_str(), stretch.c_str(), sc.ms_shell));
}

// The eye of an orbit (ViewDescription::orbit) around target, at the framing distance by default.
glm::vec3 orbit_eye(const ViewDescription& v, glm::vec3 target, float framing_distance) {
    const glm::vec3 o = *v.orbit;  // checked by check_view
    const glm::vec3 u = glm::normalize(v.up);
    const glm::vec3 ref = std::abs(u.z) < 0.9f ? glm::vec3(0.0f, 0.0f, 1.0f) : glm::vec3(1.0f, 0.0f, 0.0f);
    const glm::vec3 f0 = glm::normalize(ref - glm::dot(ref, u) * u), r0 = glm::cross(u, f0);
    const float az = glm::radians(o.x), el = glm::radians(o.y);
    const float dist = o.z > 0.0f ? o.z : framing_distance;
    return target + dist * (std::cos(el) * (std::sin(az) * r0 + std::cos(az) * f0) + std::sin(el) * u);
}

Camera scene_camera(const ViewDescription& v, const Bounds& shell_bounds) {
    const Camera framed =
        frame_sphere(shell_bounds.centre, shell_bounds.radius, v.fov_degrees, v.width, v.height);
    if (v.orbit) {
        ViewDescription w = v;
        const glm::vec3 target = v.target ? *v.target : shell_bounds.centre;
        w.eye = orbit_eye(v, target, glm::length(framed.eye - framed.target));
        w.target = target, w.orbit.reset();
        return scene_camera(w, shell_bounds);
    }
    if (v.orthographic) {
        // The sphere fits the narrower side of the image, as the perspective framing does.
        const float aspect = float(v.width) / float(v.height);
        const float fit = 2.04f * std::max(shell_bounds.radius, 1e-6f) / std::min(aspect, 1.0f);
        return Camera::orthographic(v.eye ? *v.eye : framed.eye, v.target ? *v.target : shell_bounds.centre,
                                    v.up, v.ortho_height ? *v.ortho_height : fit, v.width, v.height);
    }
    if (!v.eye && !v.target) {
        if (v.up == glm::vec3(0.0f, 1.0f, 0.0f)) return framed;
        return Camera::look_at(framed.eye, framed.target, v.up, v.fov_degrees, v.width, v.height);
    }
    return Camera::look_at(v.eye ? *v.eye : framed.eye, v.target ? *v.target : shell_bounds.centre, v.up,
                           v.fov_degrees, v.width, v.height);
}

// The texture mapping (SceneDescription's rules): fills sc.tiling, tile_size, uv_source, uv_stretch.
void choose_mapping(const SceneDescription& d, bool generator, Scene& sc) {
    auto note = [&](SceneNote::Kind k, std::string text) { sc.notes.push_back({k, std::move(text)}); };
    const bool counted = (d.uv && *d.uv != UvMode::Auto) ||
                         (!d.uv && !d.tile_size && (generator || (d.tiling && sc.mesh.has_uv())));
    if (counted) {
        if (d.uv) {
            generate_uv(sc.mesh, *d.uv);
            sc.uv_source = to_string(*d.uv);
        } else if (!sc.mesh.has_uv()) {
            generate_uv(sc.mesh, UvMode::Spherical);
            sc.uv_source = "spherical";
            note(SceneNote::Kind::Detail, d.mesh + " has no uv; generated spherical uv");
        } else {
            sc.uv_source = generator ? "generator's" : "file's";
        }
        sc.tiling = d.tiling ? *d.tiling : kDefaultTiling;
        sc.uv_stretch = measure_uv(sc.mesh, sc.tiling);
        return;
    }
    // In object units: the file's (or generator's) uv rescaled chart by chart if it is usable, else
    // an atlas.
    bool atlas = d.uv == UvMode::Auto;
    if (!atlas && !sc.mesh.has_uv()) {
        atlas = true;
        note(SceneNote::Kind::Summary, "mesh " + d.mesh + " has no uv: generated an atlas (--uv auto)");
    }
    if (!atlas) {
        TriangleMesh rescaled = sc.mesh;
        const size_t charts = normalize_uv_density(rescaled);
        const UvStretch st = measure_uv(rescaled);
        if (st.density_spread <= kMaxUvStretch && st.anisotropy <= kMaxUvStretch &&
            st.degenerate_fraction < 0.01f) {
            sc.mesh = std::move(rescaled);
            sc.uv_source = charts > 1 ? strf("file's, %zu charts at one density", charts) : "file's";
            sc.uv_stretch = st;
        } else {
            atlas = true;
            note(SceneNote::Kind::Summary,
                 strf("mesh %s: its uv is too stretched for a texture (density spread %.1f, anisotropy %.1f, "
                      "%.0f%% of the area degenerate; at most %g): generated an atlas instead (--uv auto)",
                      d.mesh.c_str(), double(st.density_spread), double(st.anisotropy),
                      100.0 * double(st.degenerate_fraction), double(kMaxUvStretch)));
        }
    }
    if (atlas) {
        const size_t charts = generate_uv_atlas(sc.mesh, d.view.up);
        sc.uv_source = strf("auto, %zu charts", charts);
        sc.uv_stretch = measure_uv(sc.mesh);
    }
    sc.tile_size =
        d.tile_size ? *d.tile_size : float(std::sqrt(surface_area(sc.mesh) / double(kDefaultTiles)));
    if (!(sc.tile_size > 0.0f) || !std::isfinite(sc.tile_size))
        throw Error(d.mesh, "no usable triangle (no surface area)");
    sc.tiling = glm::vec2(d.tiling ? *d.tiling : glm::vec2(1.0f)) / sc.tile_size;
}

// Everything about the view that can be checked before the mesh is known.
void check_view(const ViewDescription& v) {
    // A camera of this size and field of view (its own checks, named by key).
    (void)Camera::look_at(glm::vec3(0, 0, 1), glm::vec3(0.0f), glm::vec3(0, 1, 0), v.fov_degrees, v.width,
                          v.height);
    auto finite3 = [](glm::vec3 x) { return std::isfinite(x.x) && std::isfinite(x.y) && std::isfinite(x.z); };
    if (v.eye && !finite3(*v.eye)) throw Error("camera/eye", "must be finite");
    if (v.target && !finite3(*v.target)) throw Error("camera/target", "must be finite");
    if (!finite3(v.up) || !(glm::length(v.up) > 0.0f))
        throw Error("camera/up", "must be finite and not zero");
    if (v.eye && v.target && *v.eye == *v.target) throw Error("camera/eye", "coincides with the target");
    if (v.orbit) {
        if (v.eye) throw Error("camera/orbit", "give an eye or an orbit, not both");
        if (!(std::abs(v.orbit->y) < 90.0f))
            throw Error("camera/orbit", "elevation must be in (-90, 90) degrees");
        if (!finite3(*v.orbit) || !(std::abs(v.orbit->x) <= 1e6f))
            throw Error("camera/orbit", "must be finite");
    }
    if (v.ortho_height && !(*v.ortho_height > 0.0f && std::isfinite(*v.ortho_height)))
        throw Error("camera/ortho_height", "must be positive");
}

// sqrt(spp) when spp is a square in [1, 256], else 0.
int spp_side(int spp) {
    for (int k = 1; k <= 16; ++k)
        if (k * k == spp) return k;
    return 0;
}

void check_settings(const RenderSettings& s) {
    if (spp_side(s.spp) == 0)
        throw Error("spp", "must be a square in [1, 256] (1, 4, 9, 16, ...: a k x k grid), got " +
                               std::to_string(s.spp));
    if (s.mip_level < -1)
        throw Error("mip_level",
                    "must be -1 (chosen per segment) or a level, got " + std::to_string(s.mip_level));
    if (s.samples < 1 || s.samples > 4096) throw Error("samples", "must be in [1, 4096]");
    if (!(s.lod_bias >= -16.0f && s.lod_bias <= 16.0f))
        throw Error("lod_bias", "must be in [-16, 16] levels");
    if (!(s.min_samples_per_voxel >= 0.0f && s.min_samples_per_voxel <= 64.0f))
        throw Error("min_samples_per_voxel", "must be in [0, 64]");
    if (!(s.max_samples_per_voxel >= 0.0f && s.max_samples_per_voxel <= 64.0f))
        throw Error("max_samples_per_voxel", "must be in [0, 64] (0: no ceiling)");
    if (s.max_samples_per_voxel > 0.0f && s.min_samples_per_voxel > s.max_samples_per_voxel)
        throw Error("max_samples_per_voxel",
                    strf("%g is below the floor, min_samples_per_voxel = %g", double(s.max_samples_per_voxel),
                         double(s.min_samples_per_voxel)));
    if (!(s.fewer_samples_below >= 0.0f && s.fewer_samples_below <= 1.0f))
        throw Error("fewer_samples_below", "must be a transmittance in [0, 1] (0: N samples everywhere)");
    shading::shade_params(s);  // the lights the shaders hold (at most MESO_MAX_LIGHTS)
    if (!(s.background.w >= 0.0f && s.background.w <= 1.0f))
        throw Error("background", "alpha must be in [0, 1]");
}

constexpr float kTwoPi = 6.28318531f;

// A texture spec with `key` set to `value` (replacing the spec's own).
std::string with_key(const std::string& spec, const std::string& key, float value) {
    std::string out;
    size_t start = 0;
    bool first = true;
    while (start <= spec.size()) {
        const size_t end = std::min(spec.find(':', start), spec.size());
        const std::string token = spec.substr(start, end - start);
        if (first || token.rfind(key + "=", 0) != 0) out += (first ? "" : ":") + token;
        first = false;
        start = end + 1;
    }
    return out + ":" + key + "=" + strf("%.9g", double(value));
}

std::string animated_texture(const SceneDescription& d, float time) {
    std::string spec = d.texture;
    for (const auto& k : d.animation.texture_keys)
        spec =
            with_key(spec, k.key, k.rate * time + k.mean + k.amplitude * std::sin(kTwoPi * time / k.period));
    return spec;
}

SurfaceTexture image_texture(const std::string& path) {
    const Framebuffer img = read_image(path);
    SurfaceTexture t;
    t.width = img.width, t.height = img.height;
    t.texels.resize(img.pixels.size());
    for (size_t i = 0; i < img.pixels.size(); ++i) {
        const glm::vec4 p = img.pixels[i];
        t.texels[i] = p.w > 0.0f ? glm::vec3(p) / p.w : glm::vec3(0.0f);  // straight colour
    }
    t.build_mips();
    return t;
}

// "earth" or "earth:seed=N" (the base texture's procedural Earth); false for anything else.
bool earth_spec(const std::string& spec, uint64_t& seed) {
    if (spec == "earth") return seed = 1, true;
    if (spec.rfind("earth:", 0) != 0) return false;
    const Params p = Params::parse(spec);
    p.check_keys({{"seed", "1", "random seed"}});
    seed = uint64_t(p.get_int("seed", 1, 0, 1 << 30));
    return true;
}

// The scene's objects (ObjectDescription), each a mesh placed in the shell's coordinates.
void build_objects(const SceneDescription& d, const LoadOptions& load, Scene& sc) {
    const Bounds b = compute_bounds(sc.shell.vertices);
    for (size_t i = 0; i < d.objects.size(); ++i) {
        const ObjectDescription& od = d.objects[i];
        const std::string key = "objects/" + std::to_string(i);
        OpaqueObject o;
        o.name = od.mesh;
        o.colour = od.colour;
        TriangleMesh m;
        if (od.mesh == "ground") {
            m = make_plane(4.0f * b.radius, 8);
            for (glm::vec3& p : m.positions)
                p += glm::vec3(b.centre.x, b.lo.y - 1e-3f * b.radius, b.centre.z);
        } else {
            m = make_mesh(od.mesh, load);  // its errors name the file
        }
        compute_normals(m);
        const glm::vec3 r = glm::radians(od.rotate);
        auto rot = [&](glm::vec3 v) {
            v = {v.x, std::cos(r.x) * v.y - std::sin(r.x) * v.z, std::sin(r.x) * v.y + std::cos(r.x) * v.z};
            v = {std::cos(r.y) * v.x + std::sin(r.y) * v.z, v.y, -std::sin(r.y) * v.x + std::cos(r.y) * v.z};
            return glm::vec3(std::cos(r.z) * v.x - std::sin(r.z) * v.y,
                             std::sin(r.z) * v.x + std::cos(r.z) * v.y, v.z);
        };
        for (glm::vec3& p : m.positions) p = rot(p * od.scale) + od.translate;
        for (glm::vec3& n : m.normals) {
            const glm::vec3 q = rot(n / od.scale);
            n = glm::length(q) > 0.0f ? glm::normalize(q) : n;
        }
        o.positions = std::move(m.positions), o.normals = std::move(m.normals), o.uvs = std::move(m.uvs);
        o.indices = std::move(m.indices);
        if (!od.texture.empty()) {
            if (o.uvs.empty()) throw Error(key + "/texture", od.mesh + " has no uv to map a texture by");
            try {
                o.texture = std::make_shared<SurfaceTexture>(image_texture(od.texture));
            } catch (const Error& e) {
                throw Error(key + "/texture", e.what());
            }
        }
        sc.objects.push_back(std::move(o));
    }
}

}  // namespace

AnimationDescription::Deform parse_deform(const std::string& text) {
    if (text == "none") return AnimationDescription::Deform::None;
    if (text == "wave") return AnimationDescription::Deform::Wave;
    if (text == "breathe") return AnimationDescription::Deform::Breathe;
    if (text == "bend") return AnimationDescription::Deform::Bend;
    throw Error("animation/deform", "unknown deformation '" + text + "' (none, wave, breathe, bend)");
}

SurfaceTexture make_earth_texture(int width, uint64_t seed) {
    SurfaceTexture t;
    t.width = width, t.height = width / 2;
    t.mapping = SurfaceTexture::Mapping::Spherical;
    t.texels.resize(size_t(t.width) * size_t(t.height));
    // Value noise in a box around the unit sphere (the lattice's period is never reached).
    const procedural::PeriodicNoise noise(64, 64, 64, seed), detail(64, 64, 64, seed + 7);
    const glm::vec3 deep(0.02f, 0.07f, 0.22f), shallow(0.05f, 0.22f, 0.42f), lowland(0.16f, 0.33f, 0.09f),
        desert(0.58f, 0.48f, 0.3f), mountain(0.3f, 0.27f, 0.2f), ice(0.86f, 0.9f, 0.95f);
    parallel_for(size_t(t.height), [&](size_t row) {
        const float lat = 3.14159265f * (0.5f - (float(row) + 0.5f) / float(t.height));  // +pi/2 at the top
        for (int x = 0; x < t.width; ++x) {
            const float lon = kTwoPi * (float(x) + 0.5f) / float(t.width);
            // u = atan2(-z, x) / 2 pi (SurfaceTexture's Spherical mapping)
            const glm::vec3 d(std::cos(lat) * std::cos(lon), std::sin(lat), -std::cos(lat) * std::sin(lon));
            const glm::vec3 q = 24.0f + 2.6f * d;                  // continents a few thousand km across
            const float h = noise.fbm(q.x, q.y, q.z, 7) - 0.565f;  // elevation about sea level 0: most is sea
            const glm::vec3 qd = 24.0f + 5.0f * d;
            const float dry = detail.fbm(qd.x, qd.y, qd.z, 4);
            const float polar = std::abs(d.y);
            glm::vec3 c;
            if (h < 0.0f) {
                c = glm::mix(shallow, deep, std::clamp(-h * 10.0f, 0.0f, 1.0f));
            } else {
                const float e = std::clamp((h - 0.07f) * 6.0f, 0.0f, 0.8f);
                // Deserts away from the equator's rain belt and the poles, where the detail noise is dry.
                const float belt = 1.0f - std::abs(polar - 0.4f) * 3.0f;
                const glm::vec3 land = glm::mix(
                    lowland, desert, std::clamp((dry - 0.55f) * 6.0f * std::max(belt, 0.0f), 0.0f, 1.0f));
                c = glm::mix(land, mountain, e);
            }
            const float ice_line = 0.93f - 0.05f * (detail.at(qd.x * 2.0f, qd.y * 2.0f, qd.z * 2.0f) - 0.5f) -
                                   (h > 0.0f ? 0.05f : 0.0f);
            if (polar > ice_line) c = ice;
            t.texels[row * size_t(t.width) + size_t(x)] = c;
        }
    });
    t.build_mips();
    return t;
}

std::vector<glm::vec3> deform_positions(const AnimationDescription& a, const TriangleMesh& rest, float time) {
    std::vector<glm::vec3> p = rest.positions;
    if (a.deform == AnimationDescription::Deform::None || a.amplitude == 0.0f) return p;
    const Bounds b = compute_bounds(rest.positions);
    const float phase = kTwoPi * time / a.period;
    const glm::vec3 axis = glm::normalize(a.axis);
    switch (a.deform) {
        case AnimationDescription::Deform::None:
            break;
        case AnimationDescription::Deform::Breathe:
            for (glm::vec3& q : p) q = b.centre + (q - b.centre) * (1.0f + a.amplitude * std::sin(phase));
            break;
        case AnimationDescription::Deform::Wave: {
            // Along the angle-weighted normals of the welded surface (as the shell's): duplicates along
            // a seam move together.
            uint32_t count = 0;
            const std::vector<uint32_t> weld = weld_by_position(rest.positions, &count);
            std::vector<glm::vec3> welded_positions(count);
            for (size_t i = 0; i < weld.size(); ++i) welded_positions[weld[i]] = rest.positions[i];
            std::vector<uint32_t> welded_indices(rest.indices.size());
            for (size_t k = 0; k < rest.indices.size(); ++k) welded_indices[k] = weld[rest.indices[k]];
            const std::vector<glm::vec3> n = angle_weighted_normals(welded_positions, welded_indices);
            for (size_t i = 0; i < p.size(); ++i) {
                const float s = glm::dot(rest.positions[i] - b.centre, axis);
                p[i] += n[weld[i]] * (a.amplitude * std::sin(kTwoPi * s / a.wavelength - phase));
            }
            break;
        }
        case AnimationDescription::Deform::Bend: {
            // Along the box's longest extent across the axis; bent towards n = axis x e.
            glm::vec3 e(0.0f);
            float best = -1.0f;
            for (int k = 0; k < 3; ++k) {
                glm::vec3 unit(0.0f);
                unit[k] = 1.0f;
                const glm::vec3 across = unit - glm::dot(unit, axis) * axis;
                const float ext = (b.hi[k] - b.lo[k]) * glm::length(across);
                if (ext > best && glm::length(across) > 1e-3f) best = ext, e = glm::normalize(across);
            }
            const glm::vec3 n = glm::cross(axis, e);
            const float half = 0.5f * std::max(best, 1e-6f);
            const float kappa =
                a.amplitude * std::sin(phase) / half;  // curvature: the end turns by amplitude
            if (std::abs(kappa) < 1e-9f) break;
            const float R = 1.0f / kappa;
            for (glm::vec3& q : p) {
                const glm::vec3 r = q - b.centre;
                const float x = glm::dot(r, e), y = glm::dot(r, n), z = glm::dot(r, axis);
                const float phi = kappa * x;
                q = b.centre + z * axis + (R - y) * std::sin(phi) * e + (R - (R - y) * std::cos(phi)) * n;
            }
            break;
        }
    }
    return p;
}

namespace {

TextureContext texture_context(const SceneDescription& d, float thickness) {
    TextureContext tc;
    tc.thickness = thickness;
    tc.unit_length = d.unit_length ? *d.unit_length : 0.0f;
    tc.filter = d.filter;
    return tc;
}

// The mesh, thickness and texture mapping at `time` (pose_scene without the volume).
void pose_geometry(Scene& sc, float time) {
    const AnimationDescription& a = sc.description.animation;
    TriangleMesh rest = sc.mesh;
    rest.positions = sc.rest_positions;
    if (sc.motion) rest.positions = file_pose(sc, time);
    sc.mesh.positions = deform_positions(a, rest, time);
    const float k = 1.0f + a.thickness_amplitude * std::sin(kTwoPi * time / a.thickness_period);
    sc.shell_options.thickness = sc.rest_thickness * k;
    sc.shell_options.vertex_thickness = sc.rest_vertex_thickness;
    for (float& h : sc.shell_options.vertex_thickness) h *= k;
    const glm::vec2 drift = a.drift * time;
    const float sway = a.sway * std::sin(kTwoPi * time / a.sway_period);
    auto move_uvw = [&] {
        for (auto& tet : sc.shell.uvw)
            for (glm::vec3& c : tet) c += glm::vec3(drift.x + sway * c.z, drift.y, 0.0f);
    };
    sc.shell.uvw = sc.rest_uvw;
    move_uvw();
    try {
        update_shell_geometry(sc.shell, sc.mesh.positions, sc.shell_options);
    } catch (const Error& e) {
        if (!sc.motion || sc.description.thickness || e.input() != "shell" ||
            e.problem().rfind("folded", 0) != 0)
            throw;
        // A pose of the file's motion folds the shell fitted at another: fitted again at this one.
        ShellOptions o = sc.shell_options;
        o.fit_thickness = true;
        o.vertex_thickness.clear();
        sc.shell = build_shell(sc.mesh, o);
        move_uvw();
    }
}

// The camera at `time`: the rest view turned about its up axis through the target and moved away.
Camera posed_camera(const Scene& sc, float time) {
    const AnimationDescription& a = sc.description.animation;
    if (!a.moves_camera()) return sc.rest_camera;
    const float scale = 1.0f + a.recede * time;
    if (!(scale > 0.0f))
        throw Error("animation/recede", strf("brings the eye to the target at %g s", double(time)));
    return turned_camera(sc.rest_camera, a.orbit * time, scale);
}

}  // namespace

double pose_scene(Scene& sc, float time) {
    const auto t0 = Clock::now();
    const AnimationDescription& a = sc.description.animation;
    if (!std::isfinite(time)) throw Error("time", "must be finite");
    sc.time = time;
    if (!sc.animated()) return ms_since(t0);
    sc.camera = posed_camera(sc, time);
    pose_geometry(sc, time);
    if (!a.texture_keys.empty()) {
        sc.volume = make_texture(animated_texture(sc.description, time),
                                 texture_context(sc.description, sc.rest_thickness));
        pack_volume(sc.volume);
    }
    return ms_since(t0);
}

RenderSettings default_scene_settings() {
    RenderSettings s;
    s.background = glm::vec4(0.06f, 0.06f, 0.08f, 1.0f);
    s.base_colour = glm::vec3(0.3f, 0.22f, 0.15f);
    return s;
}

Light default_key_light(const Camera& camera) {
    Light key;
    key.vector = glm::normalize(0.55f * camera.r + 0.75f * camera.u - 0.45f * camera.f);
    key.colour = glm::vec3(1.0f);
    return key;
}

Scene build_scene(const SceneDescription& d, const Progress& progress) {
    Scene sc;
    sc.description = d;
    if (d.tiling)
        for (float t : {d.tiling->x, d.tiling->y})
            if (!(std::abs(t) <= 1e6f) || t == 0.0f) throw Error("tiling", "must be non-zero and finite");
    if (d.tile_size && !(*d.tile_size > 0.0f && *d.tile_size < 1e30f))
        throw Error("tile_size", "must be a positive number");
    if (d.unit_length && !(*d.unit_length > 0.0f && std::isfinite(*d.unit_length)))
        throw Error("unit_length", "must be positive");
    check_settings(d.render);
    check_view(d.view);
    if (d.thickness && !(*d.thickness > 0.0f && std::isfinite(*d.thickness)))
        throw Error("thickness", "must be a positive number, got " + strf("%g", double(*d.thickness)));
    // The texture's keys and values, before the mesh and shell, which may take seconds.
    const TextureShape shape = check_texture_spec(d.texture);
    if (d.render.mip_level >= shape.level_count())
        throw Error("mip_level", strf("must be below %d (the texture's mip levels), got %d",
                                      shape.level_count(), d.render.mip_level));

    const AnimationDescription& anim = d.animation;
    if (!(anim.duration >= 0.0f && anim.duration < 1e7f)) throw Error("animation/duration", "must be >= 0");
    for (const float period : {anim.period, anim.thickness_period, anim.sway_period})
        if (!(period > 0.0f && std::isfinite(period))) throw Error("animation", "periods must be positive");
    if (!(anim.wavelength > 0.0f && std::isfinite(anim.wavelength)))
        throw Error("animation/wavelength", "must be positive");
    if (!(glm::length(anim.axis) > 0.0f)) throw Error("animation/axis", "must not be zero");
    if (!(std::abs(anim.thickness_amplitude) < 1.0f))
        throw Error("animation/thickness_amplitude", "must be in (-1, 1): the shell keeps a height");
    for (const auto& k : anim.texture_keys) {
        if (!(k.period > 0.0f)) throw Error("animation/texture_keys", "periods must be positive");
        (void)check_texture_spec(with_key(d.texture, k.key, k.mean));  // a key the texture has
    }
    if (!std::isfinite(d.time)) throw Error("time", "must be finite");
    uint64_t earth_seed = 0;
    const bool earth = earth_spec(d.base_texture, earth_seed);
    if (!d.base_texture.empty() && !earth && !std::filesystem::exists(d.base_texture))
        throw Error(d.base_texture, "no such file (base_texture: a PNG, JPEG or EXR image, or earth)");
    for (size_t i = 0; i < d.objects.size(); ++i)
        if (d.objects[i].mesh.empty()) throw Error("objects/" + std::to_string(i) + "/mesh", "is empty");

    LoadOptions load;
    if (d.max_memory) load.max_memory = d.max_memory;
    MeshFileInfo info;
    if (d.mesh_data) {
        validate(*d.mesh_data, d.mesh);
        sc.mesh = *d.mesh_data;
    } else {
        if (progress) progress("loading " + d.mesh, -1.0f, "");
        sc.mesh = make_mesh(d.mesh, load, &info);
        MotionOptions mo;
        mo.animation = anim.mesh_animation, mo.fps = anim.mesh_fps, mo.load = load;
        sc.motion = load_mesh_motion(d.mesh, mo);
    }
    const bool file = !is_mesh_generator_spec(d.mesh);
    const bool z_up = d.up_axis == SceneDescription::UpAxis::Z ||
                      (d.up_axis == SceneDescription::UpAxis::Auto && file && info.up_axis == 'z');
    sc.motion_z_up = z_up;
    if (z_up) {
        z_up_to_y_up(sc.mesh);
        sc.notes.push_back({SceneNote::Kind::Summary,
                            "mesh " + d.mesh + ": Z-up" +
                                (d.up_axis == SceneDescription::UpAxis::Z ? std::string(" (--up-axis z)")
                                                                          : " by " + info.up_axis_source) +
                                ": turned Y-up (--up-axis y keeps it as it is)"});
    }
    const std::vector<glm::vec3> source_positions = sc.motion ? sc.mesh.positions : std::vector<glm::vec3>{};
    // The shell grows along the normals the winding gives: wind every part outward first.
    const Orientation turned = orient_outward(sc.mesh);
    if (turned.reversed_triangles)
        sc.notes.push_back(
            {SceneNote::Kind::Summary,
             strf("mesh %s: %zu of %zu triangles faced inward (%zu of %zu parts); reversed them so "
                  "that the shell grows outward",
                  d.mesh.c_str(), turned.reversed_triangles, sc.mesh.triangle_count(), turned.parts_changed,
                  turned.parts)});
    if (progress) progress("mapping the texture", -1.0f, "");
    choose_mapping(d, !file, sc);
    if (sc.motion) {
        // The uv comes from the file's own pose; the shell is built (and fitted) at the pose of the
        // scene's time, which may fold where the file's pose did not.
        sc.motion_source = follow_sources(sc.mesh.positions, source_positions, d.mesh);
        sc.notes.push_back({SceneNote::Kind::Summary, "mesh " + d.mesh + ": " + sc.motion->description()});
        sc.mesh.positions = file_pose(sc, d.time);
        validate(sc.mesh, d.mesh + " at " + strf("%g s", double(d.time)));
        if (!sc.mesh.normals.empty()) compute_normals(sc.mesh);
    }
    sc.shell_options.progress = progress;
    const auto t0 = Clock::now();
    const std::string how = build_shell_policy(d, compute_bounds(sc.mesh.positions), sc);
    sc.ms_shell = ms_since(t0);
    add_shell_notes(d, how, sc);

    sc.shell_options.progress = nullptr;  // the scene outlives the caller's callback
    sc.rest_positions = sc.mesh.positions;
    sc.rest_uvw = sc.shell.uvw;
    sc.rest_thickness = sc.shell_options.thickness;
    sc.rest_vertex_thickness = sc.shell_options.vertex_thickness;
    if (!d.objects.empty()) {
        if (progress) progress("loading the objects", -1.0f, "");
        build_objects(d, load, sc);
    }
    if (progress) progress("generating the texture", -1.0f, "");
    sc.volume = make_texture(anim.texture_keys.empty() ? d.texture : animated_texture(d, d.time),
                             texture_context(d, sc.shell_options.thickness));
    const VolumeLevel& l0 = sc.volume.base();
    const std::string name = d.texture.substr(0, d.texture.find(':'));
    const bool from_file = is_texture_file(name);
    glm::vec4 lo(INFINITY), hi(-INFINITY);  // (a file's texture: what its floats hold, for the note)
    if (from_file)
        for (const glm::vec4& t : l0.rgba) lo = glm::min(lo, t), hi = glm::max(hi, t);
    pack_volume(sc.volume);  // the words the renderers read, not the floats (a few MB, or hundreds)
    if (from_file) {
        // A texture from a file: its size, memory and what it holds, for the user to check.
        const size_t bytes = volume_bytes(sc.volume);
        sc.notes.push_back(
            {SceneNote::Kind::Summary,
             strf("texture %s: %dx%dx%d, %d levels, %.1f MB; alpha per L0 in [%.4g, %.4g], "
                  "colour in [%.3g, %.3g]",
                  name.c_str(), l0.nx, l0.ny, l0.nz, sc.volume.level_count(), double(bytes) / 1048576.0,
                  double(lo.w), double(hi.w), double(std::min({lo.x, lo.y, lo.z})),
                  double(std::max({hi.x, hi.y, hi.z})))});
    }
    sc.camera = scene_camera(d.view, compute_bounds(sc.shell.vertices));
    sc.rest_camera = sc.camera;

    sc.settings = d.render;
    sc.settings.unit_length = d.unit_length ? *d.unit_length : sc.shell_options.thickness / float(l0.nz);
    if (sc.settings.lights.empty()) sc.settings.lights.push_back(default_key_light(sc.camera));
    if (!d.base_texture.empty()) {
        SurfaceTexture t;
        if (earth) {
            t = make_earth_texture(2048, earth_seed);
            t.centre = compute_bounds(sc.mesh.positions).centre;
        } else {
            t = image_texture(d.base_texture);
            t.uv_scale = 1.0f / sc.tiling;
        }
        sc.settings.base_texture = std::make_shared<SurfaceTexture>(std::move(t));
    }
    sc.time = d.time;
    if (sc.animated()) {
        pose_geometry(sc, d.time);  // the texture is made for d.time already
        sc.camera = posed_camera(sc, d.time);
        std::string what;
        auto add = [&](const std::string& w) { what += (what.empty() ? "" : ", ") + w; };
        static const char* kDeform[] = {"none", "wave", "breathe", "bend"};
        if (anim.deform != AnimationDescription::Deform::None)
            add(strf("%s (amplitude %g, period %g s)", kDeform[int(anim.deform)], double(anim.amplitude),
                     double(anim.period)));
        if (anim.thickness_amplitude != 0.0f)
            add(strf("thickness +-%g%%", 100.0 * double(anim.thickness_amplitude)));
        if (anim.drift != glm::vec2(0.0f))
            add(strf("drift %g,%g tiles/s", double(anim.drift.x), double(anim.drift.y)));
        if (anim.sway != 0.0f) add(strf("sway %g tiles", double(anim.sway)));
        for (const auto& k : anim.texture_keys) add("texture key " + k.key);
        if (sc.motion) add("the mesh file's motion");
        if (anim.orbit != 0.0f) add(strf("camera orbiting %g degrees/s", double(anim.orbit)));
        if (anim.recede != 0.0f) add(strf("camera receding %g/s", double(anim.recede)));
        sc.notes.push_back({SceneNote::Kind::Summary,
                            strf("animation: %s; %g s long, posed at %g s (--frames A:B, --time T)",
                                 what.c_str(), double(sc.duration()), double(d.time))});
    }
    sc.notes.push_back({SceneNote::Kind::Detail,
                        strf("texture %s: %dx%dx%d, %d mip levels, L0 %g", d.texture.c_str(), l0.nx, l0.ny,
                             l0.nz, sc.volume.level_count(), double(sc.settings.unit_length))});
    return sc;
}

double update_scene_geometry(Scene& sc) {
    const auto t0 = Clock::now();
    update_shell_geometry(sc.shell, sc.mesh.positions, sc.shell_options);
    return ms_since(t0);
}

FrameResult render_frame(const Scene& sc, VisibilitySorter& sorter, Renderer& renderer, Framebuffer& out) {
    return render_frame(sc, sc.settings, sorter, renderer, out);
}

namespace {
// What a frame's shadow maps depend on, as text (ShadowCache::key); empty where it cannot be known.
std::string shadow_key(const Scene& sc, const RenderSettings& s, const Renderer& renderer) {
    if (sc.shell.geometry_revision == 0 || sc.volume.revision == 0) return "";
    std::string k =
        strf("%s %llu %llu %zu %zu|%d %d %d %.9g %.9g %.9g %d|", renderer.name(),
             (unsigned long long)sc.shell.geometry_revision, (unsigned long long)sc.volume.revision,
             sc.objects.size(), size_t(std::max(sc.camera.width, sc.camera.height)), int(s.opaque),
             int(s.unlit), int(s.shadows.mode), double(s.shadows.threshold), double(s.shadows.bias),
             double(s.shadows.slope_bias), s.shadows.layers * 100000 + s.shadows.resolution);
    // The light pass marches as the frame does.
    k += strf("%d %.9g %.9g %.9g %d %.9g %.9g|", s.samples, double(s.min_samples_per_voxel),
              double(s.max_samples_per_voxel), double(s.fewer_samples_below), s.mip_level, double(s.lod_bias),
              double(s.termination));
    for (size_t l = 0; l < s.lights.size(); ++l) {
        const Light& L = s.lights[l];
        k += strf("%d %.9g %.9g %.9g %d;", int(L.type), double(L.vector.x), double(L.vector.y),
                  double(L.vector.z), int(shadow_mode(s, l)));
    }
    for (const OpaqueObject& o : sc.objects)
        k += strf("%p %zu;", static_cast<const void*>(o.positions.data()), o.positions.size());
    return k;
}
}  // namespace

FrameResult render_frame(const Scene& sc, const RenderSettings& settings, VisibilitySorter& sorter,
                         Renderer& renderer, Framebuffer& out, ShadowCache* cache) {
    const int side = spp_side(settings.spp);
    if (side == 0) check_settings(settings);  // throws, naming spp
    // With spp > 1, the view at side times the resolution, then each side x side block averaged.
    const Camera& c = sc.camera;
    const int W = c.width * side, H = c.height * side;
    if (W > kMaxImageSide || H > kMaxImageSide || long(W) * long(H) > kMaxImagePixels)
        throw Error("spp", strf("%d rays per pixel of a %dx%d image make %dx%d, beyond the largest image",
                                settings.spp, c.width, c.height, W, H));
    const Camera fine = side == 1 ? c
                        : c.is_orthographic()
                            ? Camera::orthographic(c.eye, c.target, c.up, c.ortho_height, W, H)
                            : Camera::look_at(c.eye, c.target, c.up, c.fov_degrees, W, H);
    FrameResult f;
    // The lights' shadow maps, from the same shell, texture, objects and renderer.
    const auto ts = Clock::now();
    const std::string key = cache ? shadow_key(sc, settings, renderer) : "";
    std::vector<ShadowMap> made;
    double once = 0.0;
    if (!cache || key.empty() || key != cache->key) {
        made = render_shadow_maps({sc.shell, sc.volume, c, {}, settings, {}, sc.objects, {}},
                                  std::max(c.width, c.height), renderer, sorter);
        for (const ShadowMap& m : made) once += m.ms_first_use;
        f.shadow_ms = made.empty() ? 0.0 : ms_since(ts) - once;
        if (cache) cache->maps = std::move(made), cache->key = key;
    }
    const std::vector<ShadowMap>& shadows = cache ? cache->maps : made;
    f.shadow_maps = shadows.size();
    std::span<const uint32_t> order, exact;
    if (renderer.needs_order(settings)) {
        const auto t0 = Clock::now();
        f.order = &sorter.sort(sc.shell, fine, sc.description.sort);
        f.sort_ms = ms_since(t0);
        order = f.order->back_to_front, exact = f.order->stats.cycle_tets;
    }
    if (side == 1) {
        f.stats = renderer.render({sc.shell, sc.volume, c, order, settings, exact, sc.objects, shadows}, out);
        f.stats.ms_first_use += once;
        return f;
    }
    Framebuffer big;
    f.stats = renderer.render({sc.shell, sc.volume, fine, order, settings, exact, sc.objects, shadows}, big);
    f.stats.ms_first_use += once;
    out = box_downsample(big, side);
    return f;
}

FrameResult render_frame_passes(const Scene& sc, const RenderSettings& settings, VisibilitySorter& sorter,
                                Renderer& renderer, Framebuffer& out, RenderPasses& passes,
                                ShadowCache* cache) {
    RenderSettings layered = settings;
    layered.shell_layers = true;
    FrameResult f = render_frame(sc, layered, sorter, renderer, out, cache);
    const size_t n = out.pixels.size();
    if (out.shell_layer.size() != n || out.opacity.size() != n)
        throw Error("passes", strf("the %s renderer does not give the shell-alone layers (the cpu one does)",
                                   renderer.name()));
    // The depth: where each centre ray's accumulated opacity passes 0.5, or its opaque stop.
    const Camera& c = sc.camera;
    RenderSettings depth = settings;
    depth.shadows.threshold = 0.5f;
    depth.termination = depth_pass_termination(depth.shadows.threshold, depth.termination);
    std::span<const uint32_t> order, exact;
    if (renderer.needs_order(settings)) {  // the frame's own order where it was of this view (spp 1)
        const VisibilityOrder& o =
            f.order && spp_side(settings.spp) == 1 ? *f.order : sorter.sort(sc.shell, c, sc.description.sort);
        order = o.back_to_front, exact = o.stats.cycle_tets;
    }
    ShadowView view;
    renderer.render_shadow_view({sc.shell, sc.volume, c, order, depth, exact, sc.objects, {}}, false, view);
    passes.width = c.width, passes.height = c.height;
    passes.depth.assign(n, INFINITY);
    passes.normal.assign(n, glm::vec3(0.0f));
    std::vector<glm::vec3> point(n, glm::vec3(NAN));
    for (int y = 0; y < c.height; ++y)
        for (int x = 0; x < c.width; ++x) {
            const size_t i = size_t(y) * size_t(c.width) + size_t(x);
            const float t = view.texels[i].opaque;
            if (!std::isfinite(t)) continue;
            const glm::vec3 d = c.ray_dir(x, y);
            passes.depth[i] = t * glm::dot(d, c.f);
            point[i] = c.ray_origin(x, y) + t * d;
        }
    // The normal from the point and its neighbours: along each axis the neighbour nearer in depth (the
    // same surface, where the other is across an edge).
    auto toward = [&](int x, int y, int dx, int dy, glm::vec3& e) {
        const size_t i = size_t(y) * size_t(c.width) + size_t(x);
        float best = INFINITY;
        for (const int s : {1, -1}) {
            const int nx = x + s * dx, ny = y + s * dy;
            if (nx < 0 || ny < 0 || nx >= c.width || ny >= c.height) continue;
            const size_t j = size_t(ny) * size_t(c.width) + size_t(nx);
            const float gap = std::abs(passes.depth[j] - passes.depth[i]);
            if (std::isfinite(passes.depth[j]) && gap < best)
                best = gap, e = float(s) * (point[j] - point[i]);
        }
        return std::isfinite(best);
    };
    for (int y = 0; y < c.height; ++y)
        for (int x = 0; x < c.width; ++x) {
            const size_t i = size_t(y) * size_t(c.width) + size_t(x);
            if (!std::isfinite(passes.depth[i])) continue;
            const glm::vec3 to_eye = -c.ray_dir(x, y);
            glm::vec3 ex(0.0f), ey(0.0f), nrm = to_eye;
            if (toward(x, y, 1, 0, ex) && toward(x, y, 0, 1, ey)) {
                const glm::vec3 cr = glm::cross(ex, ey);
                if (glm::dot(cr, cr) > 0.0f) nrm = glm::normalize(cr);
            }
            passes.normal[i] = glm::dot(nrm, to_eye) < 0.0f ? -nrm : nrm;
        }
    passes.opacity = out.opacity;
    passes.shell = out.shell_layer;
    return f;
}

}  // namespace meso
