// Shadow maps: their views fitted to the scene, their look-up with percentage-closer filtering and a
// slope-scaled bias, and the colour textures of opaque surfaces.
#include "meso/shadow.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "meso/error.h"
#include "meso/render.h"
#include "meso/shading_math.h"
#include "meso/visibility.h"

namespace meso {

ShadowMode parse_shadow_mode(const std::string& text) {
    if (text == "auto") return ShadowMode::Auto;
    if (text == "none") return ShadowMode::None;
    if (text == "depth") return ShadowMode::Depth;
    if (text == "transmittance") return ShadowMode::Transmittance;
    throw Error("shadows", "unknown mode '" + text + "' (auto, none, depth or transmittance)");
}

const char* to_string(ShadowMode mode) {
    switch (mode) {
        case ShadowMode::Auto:
            return "auto";
        case ShadowMode::None:
            return "none";
        case ShadowMode::Depth:
            return "depth";
        case ShadowMode::Transmittance:
            return "transmittance";
    }
    return "?";
}

float depth_pass_termination(float threshold, float termination) {
    const float keep = 1.0f - threshold;
    return std::min(termination, 1.0f - keep * keep);
}

void check_shadow_settings(const ShadowSettings& s) {
    if (s.resolution != 0 && (s.resolution < 16 || s.resolution > 4096))
        throw Error("shadows/resolution",
                    "must be 0 (from the frame) or in [16, 4096], got " + std::to_string(s.resolution));
    if (!(s.threshold > 0.0f && s.threshold < 1.0f)) throw Error("shadows/threshold", "must be in (0, 1)");
    if (!(s.bias >= 0.0f && s.bias <= 100.0f)) throw Error("shadows/bias", "must be in [0, 100] texels");
    if (!(s.slope_bias >= 0.0f && s.slope_bias <= 100.0f))
        throw Error("shadows/slope_bias", "must be in [0, 100] texels");
    if (s.medium_stride < 1 || s.medium_stride > 64)
        throw Error("shadows/medium_stride", "must be in [1, 64], got " + std::to_string(s.medium_stride));
    if (!(s.medium_tolerance >= 0.0f && s.medium_tolerance <= 0.1f))
        throw Error("shadows/medium_tolerance", "must be in [0, 0.1]");
    if (s.layers < 2 || s.layers > 64)
        throw Error("shadows/layers", "must be in [2, 64], got " + std::to_string(s.layers));
}

float ShadowMap::visibility(glm::vec3 p, glm::vec3 normal, glm::vec3 to_light, bool surface) const {
    size_t face = 0;
    if (views.size() == 6) {  // the cube's face: the axis p lies farthest along, from the light
        const glm::vec3 q = p - light_position, a = glm::abs(q);
        face = a.x >= a.y && a.x >= a.z ? (q.x >= 0.0f ? 0 : 1)
               : a.y >= a.z             ? (q.y >= 0.0f ? 2 : 3)
                                        : (q.z >= 0.0f ? 4 : 5);
    }
    const ShadowView& v = views[face];
    const Camera& c = v.camera;
    const ScreenPoint s = project(c, p);
    if (!c.is_orthographic() && !(s.z > 0.0f)) return 1.0f;
    // Far outside the view (or not a number): nothing of the scene there (the views hold all of it).
    if (!(std::abs(s.x) <= 1e6f) || !(std::abs(s.y) <= 1e6f)) return 1.0f;
    const float t = c.is_orthographic() ? s.z : glm::length(p - c.eye);
    const float texel = c.is_orthographic() ? c.ortho_height / float(c.height) : t * c.pixel_angle();
    float b = bias;
    // A surface's taps compare at its own plane's depth there: t changes by gx, gy per texel across
    // (clamped at grazing angles), so a tilted surface is not shadowed by its own depths nearby.
    float gx = 0.0f, gy = 0.0f;
    if (surface && glm::dot(normal, normal) > 0.0f) {
        normal = glm::normalize(normal);  // (a texture's normals may be shorter: object_normal)
        const float cs = std::clamp(std::abs(glm::dot(normal, to_light)), 0.1f, 1.0f);
        b += slope_bias * std::sqrt(1.0f - cs * cs) / cs;
        const glm::vec3 rd = c.is_orthographic() ? c.f : glm::normalize(p - c.eye);
        float nf = glm::dot(normal, rd);
        nf = nf >= 0.0f ? std::max(nf, 0.1f) : std::min(nf, -0.1f);
        gx = -texel * glm::dot(normal, c.r) / nf, gy = texel * glm::dot(normal, c.u) / nf;
    }
    const float t_open = t - texel * b;
    float open = 0.0f, tau = 0.0f;
    // The taps: n x n texels from (x0, y0), weights wx, wy; a surface's depths moved by its plane (dx
    // gx + dy gy at a tap dx, dy texels from the point). Indices clamped to the view once.
    float wx[3], wy[3];
    int x0, y0, n;
    if (!surface) {  // bilinear
        x0 = int(std::floor(s.x)), y0 = int(std::floor(s.y)), n = 2;
        const float fx = s.x - float(x0), fy = s.y - float(y0);
        wx[0] = 1.0f - fx, wx[1] = fx, wy[0] = 1.0f - fy, wy[1] = fy;
    } else {
        // 3 x 3 texels weighted by a quadratic B-spline (a box of one texel convolved with the bilinear
        // tent): smooth as the point moves, as percentage-closer filtering should be.
        const int xc = int(std::floor(s.x + 0.5f)), yc = int(std::floor(s.y + 0.5f));
        const float dx = s.x - float(xc), dy = s.y - float(yc);
        wx[0] = 0.5f * (0.5f - dx) * (0.5f - dx), wx[1] = 0.75f - dx * dx,
        wx[2] = 0.5f * (0.5f + dx) * (0.5f + dx);
        wy[0] = 0.5f * (0.5f - dy) * (0.5f - dy), wy[1] = 0.75f - dy * dy,
        wy[2] = 0.5f * (0.5f + dy) * (0.5f + dy);
        x0 = xc - 1, y0 = yc - 1, n = 3;
    }
    const int W = c.width, H = c.height;
    size_t col[3], row[3];
    float dtx[3], dty[3];
    for (int i = 0; i < n; ++i) {
        col[i] = size_t(std::clamp(x0 + i, 0, W - 1)),
        row[i] = size_t(std::clamp(y0 + i, 0, H - 1)) * size_t(W);
        dtx[i] = (float(x0 + i) - s.x) * gx, dty[i] = (float(y0 + i) - s.y) * gy;
    }
    if (v.layer_data.empty()) {  // opaque stops only (depth mode, or no medium anywhere)
        for (int j = 0; j < n; ++j) {
            float o = 0.0f;
            for (int i = 0; i < n; ++i)
                o += t_open + dty[j] + dtx[i] > v.texels[row[j] + col[i]].opaque ? 0.0f : wx[i];
            open += wy[j] * o;
        }
        return open;
    }
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i) {
            const float dt = dtx[i] + dty[j], w = wx[i] * wy[j];
            float o, d;
            v.texel_at(row[j] + col[i], t_open + dt, t + dt, o, d);
            open += w * o, tau += w * o * d;
        }
    if (!(open > 0.0f)) return 0.0f;
    return tau > 0.0f ? open * shading::fast_exp2(-1.44269504f * tau / open) : open;
}

glm::vec2 SurfaceTexture::texel_coords(glm::vec2 uv, glm::vec3 position) const {
    if (mapping == Mapping::Spherical) {
        const glm::vec3 q = position - centre;
        const float l = glm::length(q);
        const glm::vec3 d = l > 0.0f ? q / l : glm::vec3(0.0f, 1.0f, 0.0f);
        const float u = std::atan2(-d.z, d.x) * (0.5f / 3.14159265f);
        return {(u - std::floor(u)) * float(width),
                std::acos(std::clamp(d.y, -1.0f, 1.0f)) * (1.0f / 3.14159265f) * float(height)};
    }
    const glm::vec2 q = uv * uv_scale;
    return {(q.x - std::floor(q.x)) * float(width),
            (1.0f - (q.y - std::floor(q.y))) * float(height)};  // v up
}

namespace {

// Bilinear read of one level at level-0 texel coordinates c (x wraps; y wraps or clamps).
glm::vec3 bilinear(const glm::vec3* texels, int width, int height, glm::vec2 c, bool wrap_y) {
    const float x = c.x - 0.5f, y = c.y - 0.5f;
    const float fx0 = std::floor(x), fy0 = std::floor(y);
    const float fx = x - fx0, fy = y - fy0;
    int i0 = int(fx0) % width, j0 = int(fy0), j1 = j0 + 1;
    if (i0 < 0) i0 += width;
    const int i1 = i0 + 1 == width ? 0 : i0 + 1;
    if (wrap_y) {
        j0 %= height;
        if (j0 < 0) j0 += height;
        j1 = j0 + 1 == height ? 0 : j0 + 1;
    } else {
        j0 = std::clamp(j0, 0, height - 1), j1 = std::clamp(j1, 0, height - 1);
    }
    const glm::vec3* r0 = texels + size_t(j0) * size_t(width);
    const glm::vec3* r1 = texels + size_t(j1) * size_t(width);
    return (1.0f - fy) * ((1.0f - fx) * r0[i0] + fx * r0[i1]) + fy * ((1.0f - fx) * r1[i0] + fx * r1[i1]);
}

// One side's box filter from n texels to m (m = max(1, n / 2)): output i covers [i n / m, (i + 1) n / m)
// of the input; each input texel's weight is the length of it that lies there, over n / m.
struct BoxTap {
    int first, count;
    float w[4];
};
std::vector<BoxTap> box_taps(int n, int m) {
    std::vector<BoxTap> taps(static_cast<size_t>(m));
    const double scale = double(n) / double(m);
    for (int i = 0; i < m; ++i) {
        const double a = i * scale, b = (i + 1) * scale;
        BoxTap& t = taps[size_t(i)];
        t.first = int(std::floor(a)), t.count = 0;
        for (int k = t.first; k < n && double(k) < b && t.count < 4; ++k)
            t.w[t.count++] = float((std::min(b, double(k + 1)) - std::max(a, double(k))) / scale);
    }
    return taps;
}

}  // namespace

void SurfaceTexture::build_mips() {
    mips.clear();
    if (width <= 0 || height <= 0 || texels.size() != size_t(width) * size_t(height)) return;
    int w = width, h = height;
    const std::vector<glm::vec3>* src = &texels;
    while (w > 1 || h > 1) {
        const int mw = std::max(1, w / 2), mh = std::max(1, h / 2);
        const std::vector<BoxTap> tx = box_taps(w, mw), ty = box_taps(h, mh);
        Level l{mw, mh, std::vector<glm::vec3>(size_t(mw) * size_t(mh))};
        for (int j = 0; j < mh; ++j)
            for (int i = 0; i < mw; ++i) {
                glm::vec3 sum(0.0f);
                for (int b = 0; b < ty[size_t(j)].count; ++b)
                    for (int a = 0; a < tx[size_t(i)].count; ++a)
                        sum += ty[size_t(j)].w[b] * tx[size_t(i)].w[a] *
                               (*src)[size_t(ty[size_t(j)].first + b) * size_t(w) +
                                      size_t(tx[size_t(i)].first + a)];
                l.texels[size_t(j) * size_t(mw) + size_t(i)] = sum;
            }
        mips.push_back(std::move(l));
        src = &mips.back().texels;
        w = mw, h = mh;
    }
}

glm::vec3 SurfaceTexture::lookup(glm::vec2 uv, glm::vec3 position, float lod) const {
    return sample(texel_coords(uv, position), lod);
}

glm::vec3 SurfaceTexture::sample(glm::vec2 c, float lod) const {
    if (width <= 0 || height <= 0 || texels.size() != size_t(width) * size_t(height)) return glm::vec3(0.0f);
    const bool wrap_y = mapping != Mapping::Spherical;
    const float l = lod > 0.0f ? std::min(lod, float(mips.size())) : 0.0f;  // (NaN: level 0)
    const int k = int(l);
    const float frac = l - float(k);
    auto level = [&](int j) {
        if (j == 0) return bilinear(texels.data(), width, height, c, wrap_y);
        const Level& m = mips[size_t(j) - 1];
        return bilinear(m.texels.data(), m.width, m.height,
                        c * glm::vec2(float(m.width) / float(width), float(m.height) / float(height)),
                        wrap_y);
    };
    const glm::vec3 a = level(k);
    return frac > 0.0f ? a + frac * (level(k + 1) - a) : a;
}

double Renderer::render_shadow_view(const FrameInput&, bool, ShadowView&) {
    throw Error("shadows", std::string("the ") + name() + " renderer draws no shadow maps");
}

ShadowMode shadow_mode(const RenderSettings& s, size_t light) {
    if (s.unlit) return ShadowMode::None;
    ShadowMode m =
        light < s.lights.size() && s.lights[light].shadows ? *s.lights[light].shadows : s.shadows.mode;
    if (m == ShadowMode::Auto) m = s.opaque ? ShadowMode::Depth : ShadowMode::Transmittance;
    return m;
}

int shadow_map_resolution(const ShadowSettings& s, int frame_side) {
    // The frame's own side up to 256, half of it beyond (at most 2048).
    return s.resolution ? s.resolution
                        : std::clamp(std::max(frame_side / 2, std::min(frame_side, 256)), 64, 2048);
}

std::vector<ShadowMap> render_shadow_maps(const FrameInput& f, int frame_side, Renderer& renderer,
                                          VisibilitySorter& sorter) {
    const RenderSettings& s = f.settings;
    std::vector<ShadowMap> maps;
    if (s.unlit || s.lights.empty()) return maps;
    check_shadow_settings(s.shadows);
    bool any = false;
    for (size_t l = 0; l < s.lights.size(); ++l) any = any || shadow_mode(s, l) != ShadowMode::None;
    if (!any) return maps;
    // The bounds of everything that casts or receives: the shell and the objects.
    glm::vec3 lo(INFINITY), hi(-INFINITY);
    auto grow = [&](const std::vector<glm::vec3>& ps) {
        for (const glm::vec3& p : ps) lo = glm::min(lo, p), hi = glm::max(hi, p);
    };
    grow(f.shell.vertices);
    for (const OpaqueObject& o : f.objects) grow(o.positions);
    if (!(lo.x <= hi.x)) return maps;
    const glm::vec3 centre = 0.5f * (lo + hi);
    float radius = 0.0f;
    auto reach = [&](const std::vector<glm::vec3>& ps) {
        for (const glm::vec3& p : ps) radius = std::max(radius, glm::length(p - centre));
    };
    reach(f.shell.vertices);
    for (const OpaqueObject& o : f.objects) reach(o.positions);
    radius = std::max(radius * 1.02f, 1e-6f * (1.0f + glm::length(centre)));
    const int res = shadow_map_resolution(s.shadows, frame_side);

    RenderSettings pass = s;  // opacity only
    pass.unlit = true;
    pass.lights.clear();
    pass.spp = 1;
    pass.blend_levels = false;  // one level a sample: half the reads (docs/design-notes.md, "Shadow maps")
    RenderSettings depth_pass = pass;  // a depth map needs a ray only until it passes the threshold
    depth_pass.termination = depth_pass_termination(s.shadows.threshold, pass.termination);
    auto up_for = [](glm::vec3 dir) {
        return std::abs(dir.y) < 0.9f ? glm::vec3(0.0f, 1.0f, 0.0f) : glm::vec3(0.0f, 0.0f, 1.0f);
    };
    for (size_t li = 0; li < s.lights.size(); ++li) {
        const ShadowMode mode = shadow_mode(s, li);
        if (mode == ShadowMode::None) continue;
        const Light& l = s.lights[li];
        ShadowMap m;
        m.light = int(li);
        m.mode = mode;
        m.bias = s.shadows.bias, m.slope_bias = s.shadows.slope_bias;
        std::vector<Camera> cams;
        if (l.type == Light::Type::Directional) {
            const glm::vec3 d = glm::normalize(l.vector);
            const Camera c0 =
                Camera::orthographic(centre + 2.0f * radius * d, centre, up_for(d), 2.0f * radius, res, res);
            // Texel centres shifted off the grid a fitted view would put them on (by 0.318 and 0.207 of
            // a texel): a light along a mesh's axes (straight above a plane) would otherwise send rays
            // exactly along its faces and edges, where the per-tet ray test may count a stretch in two
            // tets or in none.
            const float texel = 2.0f * radius / float(res);
            const glm::vec3 shift = texel * (0.3183099f * c0.r + 0.2071068f * c0.u);
            cams.push_back(
                Camera::orthographic(c0.eye + shift, centre + shift, c0.up, 2.0f * radius, res, res));
        } else {
            m.point = true;
            m.light_position = l.vector;
            const float dist = glm::length(l.vector - centre);
            if (dist >
                1.3f * radius) {  // outside: one view of the bounds (a field of view under 100 degrees)
                const float fov = 2.0f * std::asin(radius / dist) * (180.0f / 3.14159265f) * 1.04f;
                const glm::vec3 d = glm::normalize(centre - l.vector);
                cams.push_back(Camera::look_at(l.vector, centre, up_for(d), fov, res, res));
            } else {  // inside or near: a cube, each face a little wider than 90 degrees for the filter
                const float fov = 2.0f * std::atan(1.0f + 4.0f / float(res)) * (180.0f / 3.14159265f);
                const glm::vec3 axes[6] = {{1, 0, 0},  {-1, 0, 0}, {0, 1, 0},
                                           {0, -1, 0}, {0, 0, 1},  {0, 0, -1}};
                for (const glm::vec3& a : axes)
                    cams.push_back(Camera::look_at(l.vector, l.vector + a, up_for(a), fov, res, res));
            }
        }
        const auto t0 = std::chrono::steady_clock::now();
        double once = 0.0;
        for (const Camera& cam : cams) {
            ShadowView v;
            // The light's own visibility order, where the renderer marches in one.
            std::span<const uint32_t> order, exact;
            if (renderer.needs_order(pass)) {
                const VisibilityOrder& o = sorter.sort(f.shell, cam, SortMethod::Sxmpvo);
                order = o.back_to_front, exact = o.stats.cycle_tets;
            }
            const RenderSettings& light_pass = mode == ShadowMode::Depth ? depth_pass : pass;
            const FrameInput in{f.shell, f.volume, cam, order, light_pass, exact, f.objects, {}};
            once += renderer.render_shadow_view(in, mode == ShadowMode::Transmittance, v);
            m.views.push_back(std::move(v));
        }
        m.ms =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() - once;
        m.ms_first_use = once;
        maps.push_back(std::move(m));
    }
    return maps;
}

}  // namespace meso
