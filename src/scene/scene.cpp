// Scenes and their policies (DESIGN section 15): what makes any mesh render something sensible with no
// options, kept out of the command so that the viewer and library users get the same.
#include "meso/scene.h"

#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "meso/error.h"
#include "render/shading.h"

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

// Before a fit of the default thickness: edges longer than twice the thickness are split, so that the
// fitted thickness (per vertex, tapering at a slope of one half) can thin around a conflict and keep
// the rest of a large triangle (a ground plane of two triangles, a wall) at full thickness. A mesh
// with a thickness asked for keeps its triangles (the paper's scenes keep their counts).
void refine_for_fit(Scene& sc, float h) {
    const size_t before = sc.mesh.triangle_count();
    const size_t added = refine_long_edges(sc.mesh, 2.0f * h, std::max<size_t>(4 * before, 200000));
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
    if (!(s.min_samples_per_voxel >= 0.0f && s.min_samples_per_voxel <= 64.0f))
        throw Error("min_samples_per_voxel", "must be in [0, 64]");
    shading::shade_params(s);  // the lights the shaders hold (at most MESO_MAX_LIGHTS)
    if (!(s.background.w >= 0.0f && s.background.w <= 1.0f))
        throw Error("background", "alpha must be in [0, 1]");
}

}  // namespace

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

    LoadOptions load;
    if (d.max_memory) load.max_memory = d.max_memory;
    MeshFileInfo info;
    if (progress) progress("loading " + d.mesh, -1.0f, "");
    sc.mesh = make_mesh(d.mesh, load, &info);
    const bool file = !is_mesh_generator_spec(d.mesh);
    const bool z_up = d.up_axis == SceneDescription::UpAxis::Z ||
                      (d.up_axis == SceneDescription::UpAxis::Auto && file && info.up_axis == 'z');
    if (z_up) {
        z_up_to_y_up(sc.mesh);
        sc.notes.push_back({SceneNote::Kind::Summary,
                            "mesh " + d.mesh + ": Z-up" +
                                (d.up_axis == SceneDescription::UpAxis::Z ? std::string(" (--up-axis z)")
                                                                          : " by " + info.up_axis_source) +
                                ": turned Y-up (--up-axis y keeps it as it is)"});
    }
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
    sc.shell_options.progress = progress;
    const auto t0 = Clock::now();
    const std::string how = build_shell_policy(d, compute_bounds(sc.mesh.positions), sc);
    sc.ms_shell = ms_since(t0);
    add_shell_notes(d, how, sc);

    sc.shell_options.progress = nullptr;  // the scene outlives the caller's callback
    if (progress) progress("generating the texture", -1.0f, "");
    TextureContext tc;
    tc.thickness = sc.shell_options.thickness;
    tc.unit_length = d.unit_length ? *d.unit_length : 0.0f;
    sc.volume = make_texture(d.texture, tc);
    const VolumeLevel& l0 = sc.volume.base();
    sc.camera = scene_camera(d.view, compute_bounds(sc.shell.vertices));

    sc.settings = d.render;
    sc.settings.unit_length = d.unit_length ? *d.unit_length : sc.shell_options.thickness / float(l0.nz);
    if (sc.settings.lights.empty()) sc.settings.lights.push_back(default_key_light(sc.camera));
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

FrameResult render_frame(const Scene& sc, const RenderSettings& settings, VisibilitySorter& sorter,
                         Renderer& renderer, Framebuffer& out) {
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
    std::span<const uint32_t> order, exact;
    if (renderer.needs_order(settings)) {
        const auto t0 = Clock::now();
        f.order = &sorter.sort(sc.shell, fine, sc.description.sort);
        f.sort_ms = ms_since(t0);
        order = f.order->back_to_front, exact = f.order->stats.cycle_tets;
    }
    if (side == 1) {
        f.stats = renderer.render({sc.shell, sc.volume, c, order, settings, exact}, out);
        return f;
    }
    Framebuffer big;
    f.stats = renderer.render({sc.shell, sc.volume, fine, order, settings, exact}, big);
    out.resize(c.width, c.height);
    const float weight = 1.0f / float(side * side);
    for (int y = 0; y < c.height; ++y)
        for (int x = 0; x < c.width; ++x) {
            glm::vec4 sum(0.0f);
            for (int b = 0; b < side; ++b)
                for (int a = 0; a < side; ++a) sum += big.at(x * side + a, y * side + b);
            out.at(x, y) = sum * weight;
        }
    return f;
}

}  // namespace meso
