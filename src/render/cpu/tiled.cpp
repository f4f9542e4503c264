#include "render/cpu/tiled.h"

#include <atomic>
#include <chrono>

#include <glm/matrix.hpp>
#include <glm/vector_relational.hpp>

#include "core/parallel.h"
#include "meso/error.h"
#include "render/cpu/march.h"
#include "render/cpu/simd8.h"

namespace meso::cpu {

TetSetup tet_setup(const Shell& shell, const Camera& cam, uint32_t t, glm::vec3 res, bool frame) {
    TetSetup ts;
    const glm::vec3 eye = cam.eye;
    glm::vec3 p[4];
    for (int c = 0; c < 4; ++c) p[c] = shell.vertex(uint32_t(t), c);
    for (int f = 0; f < 4; ++f) {
        ts.n[size_t(f)] = shell.planes[t][f].n;
        ts.num[size_t(f)] = shell.planes[t][f].d - glm::dot(shell.planes[t][f].n, eye);
    }
    const TexMap& m = shell.maps[t];
    ts.A = m.A;
    ts.eye_tex = m.A * eye + m.b;
    // Footprint across the surface only (u and v): along w the N samples of the ray already
    // integrate, and counting w would blur u and v wherever the shell is seen obliquely. fr and fu are
    // how far one object unit along the camera's right and up moves the level-0 voxel coordinates.
    const glm::vec3 fr = res * (m.A * cam.r), fu = res * (m.A * cam.u);
    ts.lod_scale = shading::voxel_footprint_scale(glm::vec2(fr), glm::vec2(fu));
    ts.x0 = p[0];
    if (frame) {
        const glm::mat3 E(p[1] - p[0], p[2] - p[0], p[3] - p[0]);
        ts.B = std::abs(glm::determinant(E)) > 0.0f ? glm::inverse(E) : glm::mat3(0.0f);
        for (int c = 0; c < 4; ++c) ts.vn[size_t(c)] = shell.normals[shell.tets[t][c]];
        ts.grad_w = glm::length(glm::vec3(m.A[0].z, m.A[1].z, m.A[2].z));
    }
    float zmin, zmax;
    ts.hull = screen_hull(cam, p, 4, zmin, zmax);
    // The margin: the corners' depths and the pixel's limit depth are each a few roundings off, and
    // tet_segment's entry more (a quotient of plane terms); 1e-4 relative is far above all of them.
    ts.z_near = ts.hull.projected ? zmin * (1.0f - 1e-4f) - 1e-6f * zmax : -INFINITY;
    return ts;
}

ScreenHull screen_hull(const Camera& cam, const glm::vec3* p, int n, float& zmin, float& zmax) {
    ScreenHull h;
    zmin = INFINITY, zmax = -INFINITY;
    for (int c = 0; c < 4; ++c) {  // as pixel_rect projects them
        const ScreenPoint s = project(cam, p[std::min(c, n - 1)]);
        zmin = std::min(zmin, s.z), zmax = std::max(zmax, s.z);
        h.sx[size_t(c)] = s.x, h.sy[size_t(c)] = s.y;
    }
    // (An orthographic projection holds at any depth; a perspective one only well in front of the eye.)
    h.projected = zmax > 0.0f && (cam.is_orthographic() || zmin > 1e-4f * zmax);
    return h;
}

void TiledRenderer::prepare_frame(const FrameInput& in) {
    const Shell& shell = in.shell;
    const Camera& cam = in.camera;
    const RenderSettings& s = in.settings;
    const size_t T = shell.tet_count();
    const VolumeLevel& l0 = in.volume.base();
    const glm::vec3 res(float(l0.nx), float(l0.ny), float(l0.nz));
    tets_.resize(T);
    if (s.opaque) {  // (what tet_may_hold_surface and tet_may_be_dense keep)
        const MemoKey key{shell.geometry_revision, in.volume.revision, s.samples};
        if (dense_memo_.size() != T || shell.geometry_revision == 0 || in.volume.revision == 0 ||
            !(key == memo_key_)) {
            if (dense_memo_.size() != T) dense_memo_ = std::vector<std::atomic<uint32_t>>(T);
            for (auto& m : dense_memo_) m.store(0, std::memory_order_relaxed);
            memo_key_ = key;
        } else {  // the levels' bits hold; the view's go
            for (auto& m : dense_memo_)
                m.store(m.load(std::memory_order_relaxed) & 0x3fffffffu, std::memory_order_relaxed);
        }
    }
    shade_params_ = shading::shade_params(s);
    shadows_ = shading::light_shadows(in.shadows, s.lights.size());
    map_lights_ = ortho_lights_ = 0;
    for (int li = 0; li < shade_params_.light_count; ++li) {
        const ShadowMap* m = shadows_.map[li];
        if (!m) continue;
        map_lights_ |= 1u << li;
        if (kPackets &&  // (a build without AVX2 has no 8-lane look-ups: every light lane by lane)
            shade_params_.lights[li].type < 0.5f && m->views.size() == 1 &&
            m->views[0].camera.is_orthographic()) {
            ortho_lights_ |= 1u << li;
            const Camera& lc = m->views[0].camera;
            map_texels_per_unit_[size_t(li)] = float(lc.height) / lc.ortho_height;
        }
    }
    termination_depth_ = -std::log1p(-std::min(s.termination, 0.999999f));
    k_unoriented_ = s.ambient, directional_lights_ = true;
    for (const Light& l : s.lights) {
        directional_lights_ = directional_lights_ && l.type == Light::Type::Directional;
        k_unoriented_ += l.colour;
    }
    unoriented_light_ = !shadows_.any && directional_lights_;
    bin_items(tet_bins_, cam, T, tet_sequence(in), [&](size_t t, PixelRect& rect) {
        tets_[t] = tet_setup(shell, cam, uint32_t(t), res, !s.unlit);
        glm::vec3 p[4];
        for (int c = 0; c < 4; ++c) p[c] = shell.vertex(uint32_t(t), c);
        return pixel_rect(cam, p, 4, rect);
    });
    // The opaque surfaces: the base's triangles, then each object's.
    const size_t B = s.draw_base ? shell.base_triangles.size() : 0;
    size_t total = B;
    std::vector<size_t> first(in.objects.size());
    for (size_t o = 0; o < in.objects.size(); ++o)
        first[o] = total, total += in.objects[o].indices.size() / 3;
    base_.resize(total);
    surface_object_.resize(total);
    const bool base_uv = B && s.base_texture && s.base_texture->mapping == SurfaceTexture::Mapping::Uv;
    bool any_uv = base_uv;
    for (const OpaqueObject& o : in.objects) any_uv = any_uv || (o.texture && !o.uvs.empty());
    surface_uv_.assign(any_uv ? total : 0, {});
    if (base_uv) {  // the base corners' texture coordinates (SurfaceTexture::lookup scales them)
        const std::vector<std::array<glm::vec2, 3>> uv = base_triangle_uvs(shell);
        std::copy(uv.begin(), uv.end(), surface_uv_.begin());
    }
    bin_items(base_bins_, cam, total, nullptr, [&](size_t b, PixelRect& rect) {
        glm::vec3 p[3], n[3];
        if (b < B) {
            surface_object_[b] = -1;
            const auto& tri = shell.base_triangles[b];
            for (int k = 0; k < 3; ++k)
                p[k] = shell.vertices[tri[size_t(k)]], n[k] = shell.normals[tri[size_t(k)]];
        } else {
            const size_t o = size_t(std::upper_bound(first.begin(), first.end(), b) - first.begin()) - 1;
            const OpaqueObject& obj = in.objects[o];
            surface_object_[b] = int32_t(o);
            const size_t f = b - first[o];
            for (int k = 0; k < 3; ++k) {
                const uint32_t v = obj.indices[3 * f + size_t(k)];
                p[k] = obj.positions[v];
                n[k] = obj.normals.empty() ? glm::vec3(0.0f) : obj.normals[v];
                if (obj.texture && !obj.uvs.empty()) surface_uv_[b][size_t(k)] = obj.uvs[v];
            }
            if (obj.normals.empty()) n[0] = n[1] = n[2] = glm::cross(p[1] - p[0], p[2] - p[0]);
        }
        float zmin, zmax;
        base_[b] = {
            cam.eye - p[0], p[1] - p[0], p[2] - p[0], n[0], n[1], n[2], screen_hull(cam, p, 3, zmin, zmax)};
        return pixel_rect(cam, p, 3, rect);
    });
}

void TiledRenderer::start_tile(const Camera& cam, const PixelRect& tr, TileScratch& sc) const {
    const int tw = tr.x1 - tr.x0 + 1;
    sc.ortho = cam.is_orthographic();
    sc.rect = tr;
    sc.light_pass = false;  // (render_shadow_view sets it after)
    for (int y = tr.y0; y <= tr.y1; ++y) {
        const size_t row = size_t(y - tr.y0) * size_t(tw);
        int x = tr.x0;
#if defined(MESO_SIMD8)
        // 8 pixels of the row at once: Camera::ray_dir and ray_origin's operations, in their order (an
        // orthographic offset as x r + y u, rounded otherwise than ray_origin(x, y) - eye).
        const float W = float(cam.width), H = float(cam.height);
        const float half_h = 0.5f * cam.ortho_height, yk = sc.ortho ? half_h : cam.k;
        const float yv = (1.0f - 2.0f * (float(y) + 0.5f) / H) * yk;
        const __m256 ramp = _mm256_setr_ps(0.5f, 1.5f, 2.5f, 3.5f, 4.5f, 5.5f, 6.5f, 7.5f);
        for (; x + 7 <= tr.x1; x += 8) {
            const size_t i = row + size_t(x - tr.x0);
            const __m256 xv = _mm256_mul_ps(
                _mm256_mul_ps(_mm256_sub_ps(_mm256_div_ps(_mm256_mul_ps(set8(2.0f),
                                                                        _mm256_add_ps(set8(float(x)), ramp)),
                                                          set8(W)),
                                            set8(1.0f)),
                              set8(cam.aspect)),
                set8(yk));
            auto along = [&](float f, float r, float u) {  // f + x r + y u, or (orthographic) x r + y u
                const __m256 xr = _mm256_mul_ps(xv, set8(r));
                return _mm256_add_ps(sc.ortho ? xr : _mm256_add_ps(set8(f), xr), set8(yv * u));
            };
            __m256 dx = along(cam.f.x, cam.r.x, cam.u.x), dy = along(cam.f.y, cam.r.y, cam.u.y),
                   dz = along(cam.f.z, cam.r.z, cam.u.z);
            if (sc.ortho) {
                _mm256_storeu_ps(&sc.off_x[i], dx), _mm256_storeu_ps(&sc.off_y[i], dy),
                    _mm256_storeu_ps(&sc.off_z[i], dz);
                dx = set8(cam.f.x), dy = set8(cam.f.y), dz = set8(cam.f.z);
            } else {
                const __m256 inv = _mm256_div_ps(
                    set8(1.0f),
                    _mm256_sqrt_ps(_mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)),
                                                 _mm256_mul_ps(dz, dz))));
                dx = _mm256_mul_ps(dx, inv), dy = _mm256_mul_ps(dy, inv), dz = _mm256_mul_ps(dz, inv);
            }
            _mm256_storeu_ps(&sc.dir_x[i], dx), _mm256_storeu_ps(&sc.dir_y[i], dy),
                _mm256_storeu_ps(&sc.dir_z[i], dz);
            _mm256_storeu_ps(&sc.depth_per_t[i],
                             _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dx, set8(cam.f.x)),
                                                         _mm256_mul_ps(dy, set8(cam.f.y))),
                                           _mm256_mul_ps(dz, set8(cam.f.z))));
        }
#endif
        for (; x <= tr.x1; ++x) {
            const size_t i = row + size_t(x - tr.x0);
            const glm::vec3 d = cam.ray_dir(x, y);
            sc.dir_x[i] = d.x, sc.dir_y[i] = d.y, sc.dir_z[i] = d.z;
            if (sc.ortho) {
                const glm::vec3 off = cam.ray_origin(x, y) - cam.eye;
                sc.off_x[i] = off.x, sc.off_y[i] = off.y, sc.off_z[i] = off.z;
            }
            sc.depth_per_t[i] = glm::dot(d, cam.f);
        }
    }
    const size_t n = size_t(tw) * size_t(tr.y1 - tr.y0 + 1);
    std::fill_n(sc.colour.begin(), n, glm::vec3(0.0f));
    std::fill_n(sc.alpha.begin(), n, 0.0f);
    std::fill_n(sc.t_limit.begin(), n, INFINITY);
    std::fill_n(sc.base_hit.begin(), n, uint8_t(0));
}

#if defined(MESO_SIMD8)
namespace {

// raster_base's Moller-Trumbore for 8 pixels of a row (i0 the first), its operations and tests lane by
// lane: the lanes whose ray meets triangle b before their limit take it as their nearest surface.
void base_pixels8(const BaseSetup& bs, uint32_t b, size_t i0, int count, TileScratch& sc) {
    using V = __m256;
    // The first `count` lanes only (a row's last few pixels; the others neither read nor written).
    const __m256i lanes =
        _mm256_cmpgt_epi32(_mm256_set1_epi32(count), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
    auto load = [&](const std::array<float, kTilePixels>& a) { return _mm256_maskload_ps(&a[i0], lanes); };
    const V dx = load(sc.dir_x), dy = load(sc.dir_y), dz = load(sc.dir_z);
    auto dot3 = [](V ax, V ay, V az, V bx, V by, V bz) {
        return _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(ax, bx), _mm256_mul_ps(ay, by)),
                             _mm256_mul_ps(az, bz));
    };
    const V e1x = set8(bs.e1.x), e1y = set8(bs.e1.y), e1z = set8(bs.e1.z);
    const V e2x = set8(bs.e2.x), e2y = set8(bs.e2.y), e2z = set8(bs.e2.z);
    // p = d x e2
    const V px = _mm256_sub_ps(_mm256_mul_ps(dy, e2z), _mm256_mul_ps(dz, e2y)),
            py = _mm256_sub_ps(_mm256_mul_ps(dz, e2x), _mm256_mul_ps(dx, e2z)),
            pz = _mm256_sub_ps(_mm256_mul_ps(dx, e2y), _mm256_mul_ps(dy, e2x));
    const V det = dot3(e1x, e1y, e1z, px, py, pz);
    V keep = _mm256_and_ps(_mm256_castsi256_ps(lanes), _mm256_cmp_ps(det, _mm256_setzero_ps(), _CMP_NEQ_UQ));
    const V inv = _mm256_div_ps(set8(1.0f), det);
    V ox = set8(bs.v0_to_eye.x), oy = set8(bs.v0_to_eye.y), oz = set8(bs.v0_to_eye.z);
    if (sc.ortho)
        ox = _mm256_add_ps(ox, load(sc.off_x)), oy = _mm256_add_ps(oy, load(sc.off_y)),
        oz = _mm256_add_ps(oz, load(sc.off_z));
    const V u = _mm256_mul_ps(dot3(ox, oy, oz, px, py, pz), inv);
    keep = _mm256_and_ps(keep, _mm256_and_ps(_mm256_cmp_ps(u, _mm256_setzero_ps(), _CMP_NLT_UQ),
                                             _mm256_cmp_ps(u, set8(1.0f), _CMP_NGT_UQ)));
    // q = (v0 to origin) x e1
    const V qx = _mm256_sub_ps(_mm256_mul_ps(oy, e1z), _mm256_mul_ps(oz, e1y)),
            qy = _mm256_sub_ps(_mm256_mul_ps(oz, e1x), _mm256_mul_ps(ox, e1z)),
            qz = _mm256_sub_ps(_mm256_mul_ps(ox, e1y), _mm256_mul_ps(oy, e1x));
    const V v = _mm256_mul_ps(dot3(dx, dy, dz, qx, qy, qz), inv);
    keep = _mm256_and_ps(keep, _mm256_and_ps(_mm256_cmp_ps(v, _mm256_setzero_ps(), _CMP_NLT_UQ),
                                             _mm256_cmp_ps(_mm256_add_ps(u, v), set8(1.0f), _CMP_NGT_UQ)));
    const V t = _mm256_mul_ps(dot3(e2x, e2y, e2z, qx, qy, qz), inv);
    keep = _mm256_and_ps(keep, _mm256_and_ps(_mm256_cmp_ps(t, _mm256_setzero_ps(), _CMP_GT_OQ),
                                             _mm256_cmp_ps(t, load(sc.t_limit), _CMP_NGE_UQ)));
    const unsigned hit = bits_of(keep);
    if (!hit) return;
    _mm256_maskstore_ps(&sc.t_limit[i0], _mm256_castps_si256(keep), t);
    alignas(32) float us[8], vs[8];
    _mm256_store_ps(us, u), _mm256_store_ps(vs, v);
    for (unsigned rest = hit; rest; rest &= rest - 1) {
        const int k = __builtin_ctz(rest);
        sc.base_hit[i0 + size_t(k)] = 1;
        sc.surface[i0 + size_t(k)] = b;
        sc.bary[i0 + size_t(k)] = glm::vec2(us[k], vs[k]);
    }
}

}  // namespace
#endif

void TiledRenderer::raster_base(size_t tile, const PixelRect& tr, TileScratch& sc) const {
    const int tw = tr.x1 - tr.x0 + 1;
    // Moller-Trumbore against each binned triangle; the nearest hit is the pixel's limit.
    [[maybe_unused]] auto base_pixel = [&](uint32_t b, size_t i) {
        const BaseSetup& bs = base_[b];
        const glm::vec3 d = sc.dir(i);
        const glm::vec3 p = glm::cross(d, bs.e2);
        const float det = glm::dot(bs.e1, p);
        if (det == 0.0f) return;
        const float inv = 1.0f / det;
        const glm::vec3 v0_to_origin = sc.ortho ? bs.v0_to_eye + sc.off(i) : bs.v0_to_eye;
        const float u = glm::dot(v0_to_origin, p) * inv;
        if (u < 0.0f || u > 1.0f) return;
        const glm::vec3 q = glm::cross(v0_to_origin, bs.e1);
        const float v = glm::dot(d, q) * inv;
        if (v < 0.0f || u + v > 1.0f) return;
        const float t = glm::dot(bs.e2, q) * inv;
        if (!(t > 0.0f) || t >= sc.t_limit[i]) return;
        sc.t_limit[i] = t;
        sc.base_hit[i] = 1;
        sc.surface[i] = b;
        sc.bary[i] = glm::vec2(u, v);
    };
    // Each row of a triangle's rectangle narrowed to its projected span, as the tets' rows.
    for (uint32_t k = base_bins_.offsets[tile]; k < base_bins_.offsets[tile + 1]; ++k) {
        const uint32_t b = base_bins_.items[k];
        const PixelRect& r = base_bins_.rects[b];
        for (int y = std::max(r.y0, tr.y0); y <= std::min(r.y1, tr.y1); ++y) {
            int x0 = std::max(r.x0, tr.x0), x1 = std::min(r.x1, tr.x1);
            if (!row_span(base_[b].hull, y, x0, x1)) continue;
            const size_t row = size_t(y - tr.y0) * size_t(tw) - size_t(tr.x0);
            int x = x0;
#if defined(MESO_SIMD8)
            for (; x <= x1; x += 8) base_pixels8(base_[b], b, row + size_t(x), std::min(8, x1 - x + 1), sc);
#else
            for (; x <= x1; ++x) base_pixel(b, row + size_t(x));
#endif
        }
    }
    // The tile's far depth: infinite where a pixel has no base; else its deepest limit (4 maxima in
    // flight, not one chain of 1024).
    const size_t n = size_t(tw) * size_t(tr.y1 - tr.y0 + 1);
    uint8_t all = 1;
    for (size_t i = 0; i < n; ++i) all &= sc.base_hit[i];
    sc.far_depth = INFINITY;
    if (all) {
        float m[4] = {0.0f, 0.0f, 0.0f, 0.0f};
        size_t i = 0;
        for (; i + 4 <= n; i += 4)
            for (size_t j = 0; j < 4; ++j) m[j] = std::max(m[j], sc.limit_depth(i + j));
        for (; i < n; ++i) m[0] = std::max(m[0], sc.limit_depth(i));
        sc.far_depth = std::max(std::max(m[0], m[1]), std::max(m[2], m[3]));
    }
}

void TiledRenderer::base_normals(const PixelRect& tr, TileScratch& sc) const {
    // The normal of each pixel's nearest hit, once (a closed base is hit twice or more a pixel).
    for (size_t i = 0, n = size_t(tr.x1 - tr.x0 + 1) * size_t(tr.y1 - tr.y0 + 1); i < n; ++i) {
        if (!sc.base_hit[i]) continue;
        const BaseSetup& bs = base_[sc.surface[i]];
        const glm::vec3 d = sc.dir(i);
        const float u = sc.bary[i].x, v = sc.bary[i].y;
        glm::vec3 nb = (1.0f - u - v) * bs.n0 + u * bs.n1 + v * bs.n2;
        if (glm::dot(nb, d) > 0.0f) nb = -nb;  // two-sided
        const float l2 = glm::dot(nb, nb);
        sc.base_normal[i] = l2 > 0.0f ? nb / std::sqrt(l2) : -d;
    }
}

glm::vec3 TiledRenderer::surface_albedo(const FrameInput& in, const TileScratch& sc, size_t i) const {
    const RenderSettings& s = in.settings;
    const uint32_t b = sc.surface[i];
    const int32_t o = surface_object_[b];
    const SurfaceTexture* tex = o < 0 ? s.base_texture.get() : in.objects[size_t(o)].texture.get();
    if (!tex) return o < 0 ? s.base_colour : in.objects[size_t(o)].colour;
    const bool uv_mapped = !surface_uv_.empty() && tex->mapping == SurfaceTexture::Mapping::Uv;
    glm::vec2 uv(0.0f);
    if (uv_mapped) {
        const auto& c = surface_uv_[b];
        uv = (1.0f - sc.bary[i].x - sc.bary[i].y) * c[0] + sc.bary[i].x * c[1] + sc.bary[i].y * c[2];
    }
    const glm::vec3 p = in.camera.eye + sc.off(i) + sc.t_limit[i] * sc.dir(i);
    // A forced level (or no pyramid) needs no footprint.
    if (tex->mips.empty() || s.mip_level >= 0) return tex->lookup(uv, p, float(std::max(s.mip_level, 0)));
    // The footprint: where the rays of the next pixel along x and along y meet the triangle's plane,
    // and how far the texture coordinates move there (OpenGL's derivatives, taken exactly).
    const BaseSetup& bs = base_[b];
    const Camera& cam = in.camera;
    const int tw = sc.rect.x1 - sc.rect.x0 + 1;
    const int px = sc.rect.x0 + int(i % size_t(tw)), py = sc.rect.y0 + int(i / size_t(tw));
    const glm::vec3 nf = glm::cross(bs.e1, bs.e2);
    // r = a e1 + b e2 on the triangle (its Gram matrix g, once a pixel), so uv moves by a (uv1 - uv0) +
    // b (uv2 - uv0).
    const float g11 = glm::dot(bs.e1, bs.e1), g12 = glm::dot(bs.e1, bs.e2), g22 = glm::dot(bs.e2, bs.e2),
                det = g11 * g22 - g12 * g12;
    // (A neighbour's ray that misses the plane, grazing it: the coarsest level.)
    bool grazing = false;
    auto moved = [&](int x, int y) {
        const glm::vec3 o1 = cam.ray_origin(x, y), d1 = cam.ray_dir(x, y);
        const float t1 = glm::dot(nf, p - o1) / glm::dot(nf, d1);
        const glm::vec3 r = o1 + t1 * d1 - p;
        if (!(t1 > 0.0f) || !std::isfinite(glm::dot(r, r))) return grazing = true, glm::vec2(0.0f);
        if (uv_mapped) {
            const float r1 = glm::dot(bs.e1, r), r2 = glm::dot(bs.e2, r);
            const float a = (r1 * g22 - r2 * g12) / det, bb = (r2 * g11 - r1 * g12) / det;
            const auto& c = surface_uv_[b];
            const glm::vec2 d = (a * (c[1] - c[0]) + bb * (c[2] - c[0])) * tex->uv_scale *
                                glm::vec2(float(tex->width), -float(tex->height));
            return std::isfinite(d.x) && std::isfinite(d.y) ? d : (grazing = true, glm::vec2(0.0f));
        }
        return shading::spherical_texel_move(p - tex->centre, r, float(tex->width), float(tex->height));
    };
    const glm::vec2 dx = moved(px + 1, py), dy = moved(px, py + 1);
    if (grazing) return tex->lookup(uv, p, float(tex->mips.size()));
    // The footprint's taps along its longer side (shading::surface_taps; surface.frag's the same).
    const glm::vec4 taps = shading::surface_taps(dx, dy, s.lod_bias, s.mip_level);
    const glm::vec2 c = tex->texel_coords(uv, p), major(taps.x, taps.y);
    const int n = int(taps.z);
    glm::vec3 sum(0.0f);
    for (int k = 0; k < n; ++k) sum += tex->sample(c + ((float(k) + 0.5f) / float(n) - 0.5f) * major, taps.w);
    return sum / float(n);
}

glm::vec3 TiledRenderer::surface_colour(const FrameInput& in, const TileScratch& sc, size_t i) const {
    const RenderSettings& s = in.settings;
    const glm::vec3 albedo = surface_albedo(in, sc, i);
    if (s.unlit) return albedo;
    const glm::vec3 d = sc.dir(i), pos = in.camera.eye + sc.off(i) + sc.t_limit[i] * d;
    const glm::vec3 n = sc.base_normal[i];
    shading::LightTerms t;
    if (shadows_.any) {
        float vis[MESO_MAX_LIGHTS];
        shadows_.visibility(shade_params_, pos, n, true, vis);
        t = shading::blinn_phong_shadowed(shade_params_, pos, n, -d, vis);
    } else {
        t = shading::blinn_phong(shade_params_, pos, n, -d);
    }
    return albedo * t.diffuse + t.specular;
}

void TiledRenderer::base_colours8(const FrameInput& in, const PixelRect& tr, TileScratch& sc) const {
    sc.base_shaded = false;
#if defined(MESO_SIMD8)
    // surface_colour of 8 hits at once: shade8 with the base's unit normal as the texture normal in the
    // identity frame is blinn_phong's Lambert and highlight (a normal of length 1 spreads nothing), and
    // its surface look-ups are surface_colour's (8 lanes where a map is one orthographic view, else
    // visibility_of lane by lane).
    if (in.settings.unlit || sc.light_pass) return;
    const size_t n = size_t(tr.x1 - tr.x0 + 1) * size_t(tr.y1 - tr.y0 + 1);
    Lanes3 albedo, nrm, origin, dir, gw, out;
    alignas(32) float t[8], one[8];
    std::fill_n(one, 8, 1.0f);
    for (int k = 0; k < 8; ++k) gw.set(k, glm::vec3(0.0f, 0.0f, 1.0f));
    size_t idx[8];
    int k = 0;
    auto flush = [&] {
        for (int j = k; j < 8; ++j)  // (unused lanes: a copy of the first)
            albedo.set(j, albedo.get(0)), nrm.set(j, nrm.get(0)), origin.set(j, origin.get(0)),
                dir.set(j, dir.get(0)), t[j] = t[0];
        shade8(shade_params_, glm::vec3(1, 0, 0), glm::vec3(0, 1, 0), gw, albedo, one, nrm, t, origin, dir,
               out, shadows_, true);
        for (int j = 0; j < k; ++j) sc.base_colour[idx[j]] = out.get(j);
        k = 0;
    };
    for (size_t i = 0; i < n; ++i) {
        if (!sc.base_hit[i]) continue;
        albedo.set(k, surface_albedo(in, sc, i)), nrm.set(k, sc.base_normal[i]);
        origin.set(k, in.camera.eye + sc.off(i)), dir.set(k, sc.dir(i)), t[k] = sc.t_limit[i];
        idx[k++] = i;
        if (k == 8) flush();
    }
    if (k) flush();
    sc.base_shaded = true;
#else
    (void)in, (void)tr, (void)sc;
#endif
}

void TiledRenderer::finish_tile(const FrameInput& in, const PixelRect& tr, const TileScratch& sc,
                                TileCounters& counters, Framebuffer& out) const {
    const RenderSettings& s = in.settings;
    const glm::vec3 bg = glm::vec3(s.background) * s.background.w;
    const int tw = tr.x1 - tr.x0 + 1;
    for (int y = tr.y0; y <= tr.y1; ++y)
        for (int x = tr.x0; x <= tr.x1; ++x) {
            const size_t i = size_t(y - tr.y0) * size_t(tw) + size_t(x - tr.x0);
            shading::Accum acc{sc.colour[i], sc.alpha[i]};
            if (acc.alpha > 0.0f) ++counters.covered;
            if (sc.base_hit[i]) acc.add(sc.base_shaded ? sc.base_colour[i] : surface_colour(in, sc, i), 1.0f);
            if (s.shell_layers) {
                const size_t o = size_t(y) * size_t(out.width) + size_t(x);
                out.shell_layer[o] = glm::vec4(sc.colour[i], sc.alpha[i]);
                out.opacity[o] = acc.alpha;
            }
            acc.add(bg, s.background.w);
            out.at(x, y) = glm::vec4(acc.colour, acc.alpha);
        }
}

double TiledRenderer::begin_frame(const FrameInput& in) {
    check_frame_input(in);
    // The caches of this volume's texels, built when a renderer first draws it (texels.h).
    if (!cache_ || cache_->revision != in.volume.revision || in.volume.revision == 0 ||
        &cache_->levels.front().texels != &in.volume.levels.front()) {
        const auto t0 = std::chrono::steady_clock::now();
        cache_ = volume_cache(in.volume);
        return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    }
    return 0.0;
}

// dense_memo_: bits 2k, 2k + 1 for level k < kMemoLevels (1: may hold, 2: holds none), bits 30, 31 for
// tet_may_hold_surface (the same).
constexpr int kMemoLevels = 15;

bool TiledRenderer::tet_may_hold_surface(const FrameInput& in, uint32_t t) const {
    const uint32_t known = dense_memo_[t].load(std::memory_order_relaxed) >> 30;
    if (known) return known == 1u;
    const Camera& cam = in.camera;
    // A sample's level of detail grows with its distance along the ray (segment_lod): the tet's lie
    // between its nearest corner's depth and its farthest corner's distance.
    float near = INFINITY, far = 0.0f;
    for (int c = 0; c < 4; ++c) {
        const glm::vec3 d = in.shell.vertex(t, c) - cam.eye;
        near = std::min(near, glm::dot(d, cam.f)), far = std::max(far, glm::length(d));
    }
    bool may = !cam.is_orthographic() && !(near > 0.0f);  // (a tet across the eye's plane: keep it)
    if (!may) {
        if (cam.is_orthographic()) near = far = 1.0f;  // (one footprint everywhere)
        const int last = in.volume.level_count() - 1;
        // The packets' levels and the next (a blend), with a margin for their faster log2.
        const int k0 = std::clamp(int(std::floor(segment_lod(in, tets_[t], near) - 1e-3f)), 0, last),
                  k1 = std::min(int(std::floor(segment_lod(in, tets_[t], far) + 1e-3f)) + 1, last);
        for (int k = k0; k <= k1 && !may; ++k) may = tet_may_be_dense(in, t, k);
    }
    dense_memo_[t].fetch_or((may ? 1u : 2u) << 30, std::memory_order_relaxed);
    return may;
}

bool TiledRenderer::tet_may_be_dense(const FrameInput& in, uint32_t t, int level) const {
    if (level >= kMemoLevels) return true;
    const uint32_t shift = 2 * uint32_t(level),
                   known = dense_memo_[t].load(std::memory_order_relaxed) >> shift & 3u;
    if (known) return known == 1u;
    // The tet is the hull of its corners, and its map is linear: its texture box is its corners' box.
    const std::array<glm::vec3, 4>& c = in.shell.uvw[t];
    glm::vec3 lo = c[0], hi = c[0], reach = glm::abs(c[0]);
    for (int k = 1; k < 4; ++k)
        lo = glm::min(lo, c[k]), hi = glm::max(hi, c[k]), reach = glm::max(reach, glm::abs(c[k]));
    // What the rounding of a ray's samples may move them out of the tet by (packet_may_hold's pad).
    const glm::vec3 pad = (reach + 1.0f) * (float(in.settings.samples + 8) * 4.8e-7f) + 1e-6f * (hi - lo);
    const bool may = box_maybe_dense(cache_->levels[size_t(level)], lo - pad, hi + pad);
    dense_memo_[t].fetch_or((may ? 1u : 2u) << shift, std::memory_order_relaxed);
    return may;
}

RenderStats TiledRenderer::render(const FrameInput& in, Framebuffer& out) {
    const Camera& cam = in.camera;
    const double first_use_ms = begin_frame(in);
    const auto start = std::chrono::steady_clock::now();
    out.resize(cam.width, cam.height);
    if (in.settings.shell_layers) {
        out.shell_layer.assign(out.pixels.size(), glm::vec4(0.0f));
        out.opacity.assign(out.pixels.size(), 0.0f);
    }
    prepare_frame(in);
    std::atomic<uint64_t> segments{0}, samples{0}, covered{0}, tests{0};
    parallel_for(size_t(tet_bins_.tile_count()), [&](size_t tile) {
        TileScratch& sc = scratch_.local();
        TileCounters counters;
        const PixelRect tr = tet_bins_.tile_rect(int(tile), cam.width, cam.height);
        start_tile(cam, tr, sc);
        raster_base(tile, tr, sc);  // the base surface first: its depth clips the shell (visual masking)
        march_tile(in, tile, tr, sc, counters);
        base_normals(tr, sc);  // (of the hits the march left visible: opaque matter hides the rest)
        base_colours8(in, tr, sc);
        finish_tile(in, tr, sc, counters, out);
        segments += counters.segments;
        samples += counters.samples;
        covered += counters.covered;
        tests += counters.tests;
    });
    RenderStats st;
    st.segments = segments;
    st.samples = samples;
    st.covered_pixels = covered;
    st.pixel_tests = tests;
    st.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    st.ms_first_use = first_use_ms;
    st.texture_bytes = volume_bytes(in.volume) + volume_cache_bytes(*cache_);
    st.texture_voxels = in.volume.base().voxel_count();
    return st;
}

LayerRange resample_layers(const glm::vec2* nodes, size_t count, int L, float* layer) {
    const float tau_end = nodes[count - 1].y;
    size_t last = count - 1;
    while (last > 0 && nodes[last - 1].y >= tau_end - 0.01f) --last;
    if (last == 0) {
        // A faint ray (all of it within 0.01 of its end): the layers would collapse onto the first node,
        // a range below a float's step at its depth, where two maps of one ray read apart; they span
        // instead to where it reaches 99% of its optical depth.
        last = count - 1;
        while (last > 0 && nodes[last - 1].y >= 0.99f * tau_end) --last;
    }
    const float t0 = nodes[0].x, t1 = std::max(nodes[last].x, t0 * (1.0f + 1e-6f) + 1e-12f);
    const float spacing = (t1 - t0) / float(L - 1);
    // Layer l at t = t0 + l spacing lies between nodes m - 1 and m, m the first past node 0 at or after
    // t (at most count - 1). A merge of the two sorted lists mispredicts a branch a layer or so (it
    // was a third of a light pass's layer making); 8 layers at a time instead count, for each node,
    // the layers it lies before, with no branch on the data.
    int l = 0;
#if defined(MESO_SIMD8)
    const __m256 lane = _mm256_setr_ps(0, 1, 2, 3, 4, 5, 6, 7), one = _mm256_set1_ps(1.0f),
                 zero = _mm256_setzero_ps();
    const long long* pairs = reinterpret_cast<const long long*>(nodes);
    for (; l + 8 <= L; l += 8) {  // (a chunk may reach layer L - 1, written last)
        const __m256 t = _mm256_fmadd_ps(_mm256_add_ps(_mm256_set1_ps(float(l)), lane),
                                         _mm256_set1_ps(spacing), _mm256_set1_ps(t0));
        __m256i m = _mm256_set1_epi32(1);  // 1 + the nodes past node 0 before t
        for (size_t j = 1; j + 1 < count; ++j)
            m = _mm256_sub_epi32(
                m, _mm256_castps_si256(_mm256_cmp_ps(_mm256_set1_ps(nodes[j].x), t, _CMP_LT_OQ)));
        // a = nodes[m - 1], b = nodes[m]: one 16-byte read a lane would straddle; two 8-byte gathers.
        const __m256i m0 = _mm256_sub_epi32(m, _mm256_set1_epi32(1));
        auto gather = [&](__m256i idx, __m256& x, __m256& y) {  // nodes[idx] as x and y
            const __m256 p0 = _mm256_castsi256_ps(
                             _mm256_i32gather_epi64(pairs, _mm256_castsi256_si128(idx), 8)),
                         p1 = _mm256_castsi256_ps(
                             _mm256_i32gather_epi64(pairs, _mm256_extracti128_si256(idx, 1), 8));
            x = _mm256_castpd_ps(
                _mm256_permute4x64_pd(_mm256_castps_pd(_mm256_shuffle_ps(p0, p1, _MM_SHUFFLE(2, 0, 2, 0))),
                                      _MM_SHUFFLE(3, 1, 2, 0)));
            y = _mm256_castpd_ps(
                _mm256_permute4x64_pd(_mm256_castps_pd(_mm256_shuffle_ps(p0, p1, _MM_SHUFFLE(3, 1, 3, 1))),
                                      _MM_SHUFFLE(3, 1, 2, 0)));
        };
        __m256 ax, ay, bx, by;
        gather(m0, ax, ay);
        gather(m, bx, by);
        const __m256 dx = _mm256_sub_ps(bx, ax);
        const __m256 f = _mm256_blendv_ps(
            one,
            _mm256_min_ps(
                _mm256_max_ps(_mm256_div_ps(_mm256_sub_ps(t, ax),
                                            _mm256_blendv_ps(one, dx, _mm256_cmp_ps(dx, zero, _CMP_GT_OQ))),
                              zero),
                one),
            _mm256_cmp_ps(bx, ax, _CMP_GT_OQ));
        _mm256_storeu_ps(layer + l, _mm256_fmadd_ps(f, _mm256_sub_ps(by, ay), ay));
    }
#endif
    for (size_t m = 1; l < L - 1; ++l) {
        const float t = t0 + float(l) * spacing;
        while (m + 1 < count && nodes[m].x < t) ++m;
        const glm::vec2 a = nodes[m - 1], b = nodes[m];
        const float f = b.x > a.x ? std::clamp((t - a.x) / (b.x - a.x), 0.0f, 1.0f) : 1.0f;
        layer[l] = a.y + f * (b.y - a.y);
    }
    layer[L - 1] = tau_end;
    return {t0, spacing};
}

double TiledRenderer::render_shadow_view(const FrameInput& in, bool transmittance, ShadowView& out) {
    const Camera& cam = in.camera;
    const RenderSettings& s = in.settings;
    const double first_use_ms = begin_frame(in);
    prepare_frame(in);
    const int W = cam.width, H = cam.height, L = s.shadows.layers;
    out.camera = cam;
    out.layers = transmittance ? L : 0;
    out.texels.assign(size_t(W) * size_t(H), ShadowTexel{});
    // Depth mode's stop: the optical depth where the accumulated opacity reaches the threshold.
    const float tau_threshold = -std::log1p(-std::min(s.shadows.threshold, 0.999999f));
    const size_t tiles = size_t(tet_bins_.tile_count());
    std::vector<std::vector<float>> records(tiles);  // each tile's, moved into layer_data below
    parallel_for(tiles, [&](size_t tile) {
        TileScratch& sc = scratch_.local();
        TileCounters counters;
        const PixelRect tr = tet_bins_.tile_rect(int(tile), W, H);
        const int tw = tr.x1 - tr.x0 + 1;
        const size_t n = size_t(tw) * size_t(tr.y1 - tr.y0 + 1);
        start_tile(cam, tr, sc);
        sc.light_pass = true;
        raster_base(tile, tr, sc);
        std::vector<OpticalDepth>& od = optical_.local();
        od.resize(size_t(kTilePixels));
        for (size_t i = 0; i < n; ++i) od[i].clear();
        sc.capture = s.opaque ? nullptr : od.data();
        march_tile(in, tile, tr, sc, counters);
        sc.capture = nullptr, sc.light_pass = false;
        std::vector<float>& rec = records[tile];
        if (transmittance) rec.reserve(n * size_t(L));
        std::vector<glm::vec2>& nodes = nodes_.local();
        std::vector<glm::vec3>& sorted = sorted_.local();
        for (size_t i = 0; i < n; ++i) {
            const int x = tr.x0 + int(i % size_t(tw)), y = tr.y0 + int(i / size_t(tw));
            const size_t k = size_t(y) * size_t(W) + size_t(x);
            // The base, an object or (opaque mode) the texture's surface stops the light.
            if (sc.base_hit[i] || sc.alpha[i] >= 1.0f) out.texels[k].opaque = sc.t_limit[i];
            const size_t count = od[i].nodes(nodes, sorted);
            if (count == 0) continue;
            if (!transmittance) {  // the paper's depth: where the opacity first reaches the threshold
                for (size_t m = 1; m < count; ++m)
                    if (nodes[m].y >= tau_threshold) {
                        const glm::vec2 a = nodes[m - 1], b = nodes[m];
                        const float f = b.y > a.y ? (tau_threshold - a.y) / (b.y - a.y) : 1.0f;
                        out.texels[k].opaque = std::min(out.texels[k].opaque, a.x + f * (b.x - a.x));
                        break;
                    }
                continue;
            }
            // The layers (past their range, the last value: exact to 1% of transmittance).
            out.texels[k].record = int32_t(rec.size());  // offset within the tile's records, for now
            rec.resize(rec.size() + size_t(L));
            const LayerRange r = resample_layers(nodes.data(), count, L, rec.data() + rec.size() - size_t(L));
            out.texels[k].start = r.start, out.texels[k].inv_spacing = 1.0f / r.spacing;
        }
    });
    if (!transmittance) return first_use_ms;
    std::vector<size_t> base(tiles + 1, 0);
    for (size_t t = 0; t < tiles; ++t) base[t + 1] = base[t] + records[t].size();
    out.layer_data.resize(base[tiles]);
    parallel_for(tiles, [&](size_t tile) {
        std::copy(records[tile].begin(), records[tile].end(), out.layer_data.begin() + ptrdiff_t(base[tile]));
        const PixelRect tr = tet_bins_.tile_rect(int(tile), W, H);
        for (int y = tr.y0; y <= tr.y1; ++y)
            for (int x = tr.x0; x <= tr.x1; ++x) {
                int32_t& r = out.texels[size_t(y) * size_t(W) + size_t(x)].record;
                if (r >= 0) r += int32_t(base[tile]);
            }
    });
    return first_use_ms;
}

}  // namespace meso::cpu
