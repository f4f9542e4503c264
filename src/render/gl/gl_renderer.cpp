// The OpenGL 4.5 core renderer: the paper's GPU pipeline (its sections 4.2-4.3, DESIGN section 5). The
// tets are drawn in visibility order, front to back, one fragment a pixel a tet (the faces a ray enters
// by); the fragment finds its segment from the tet's planes, marches it with the CPU renderer's rules
// (the shared maths of meso/shading_math.h, compiled into the shaders), and the framebuffer's blend
// (1 - dst alpha, 1) composites the segments. The opaque surfaces (base, objects) are drawn first; the
// shell's segments stop at their depth; the background last. Opaque mode is a depth test over each
// segment's first alpha of 1/2. Headless through EGL (surfaceless on Mesa, the device platform on a GPU's
// driver), or in the caller's current context (the viewer's window).
#include "render/gl/gl_renderer.h"

#include <dlfcn.h>
#include <epoxy/egl.h>
#include <epoxy/gl.h>
#include <glm/geometric.hpp>

#include <algorithm>
#include <cfloat>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "meso/error.h"
#include "render/gl/gl_layout.h"
#include "render/gl/gl_shaders.h"
#include "render/shading.h"

namespace meso {
namespace gl {
namespace {

std::string hex(unsigned v) {
    char b[16];
    std::snprintf(b, sizeof b, "0x%04x", v);
    return b;
}

bool has_extension(const char* list, const char* name) {
    if (!list) return false;
    const size_t n = std::strlen(name);
    for (const char* p = list; (p = std::strstr(p, name)) != nullptr; p += n)
        if ((p == list || p[-1] == ' ') && (p[n] == ' ' || p[n] == '\0')) return true;
    return false;
}

// A context with no window: EGL's surfaceless platform (Mesa: llvmpipe here, or a GPU's Mesa driver),
// else its device platform (NVIDIA's driver), else the default display; OpenGL 4.5 core, current with
// no surface (the renderer draws into framebuffers of its own).
class HeadlessContext {
  public:
    HeadlessContext() {
        // epoxy aborts where it cannot load libEGL: find out first, and say so.
        if (!dlopen("libEGL.so.1", RTLD_LAZY | RTLD_GLOBAL))
            throw Error("gl", "no OpenGL: libEGL.so.1 is not installed (Debian: libegl1 and libegl-mesa0)");
        const char* client = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
        const bool platforms = has_extension(client, "EGL_EXT_platform_base");
        if (platforms && has_extension(client, "EGL_MESA_platform_surfaceless"))
            try_display(
                eglGetPlatformDisplayEXT(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr));
        if (!display_ && platforms && has_extension(client, "EGL_EXT_platform_device")) {
            EGLDeviceEXT devices[16];
            EGLint count = 0;
            if (eglQueryDevicesEXT(16, devices, &count))
                for (EGLint i = 0; i < count && !display_; ++i)
                    try_display(eglGetPlatformDisplayEXT(EGL_PLATFORM_DEVICE_EXT, devices[i], nullptr));
        }
        if (!display_) try_display(eglGetDisplay(EGL_DEFAULT_DISPLAY));
        if (!display_)
            throw Error("gl", "no EGL display could be opened (EGL error " + hex(eglGetError()) + ")");
        if (!eglBindAPI(EGL_OPENGL_API)) throw Error("gl", "EGL has no desktop OpenGL");
        EGLConfig config = EGL_NO_CONFIG_KHR;
        if (!has_extension(eglQueryString(display_, EGL_EXTENSIONS), "EGL_KHR_no_config_context")) {
            const EGLint want[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE};
            EGLint n = 0;
            if (!eglChooseConfig(display_, want, &config, 1, &n) || n < 1)
                throw Error("gl", "EGL has no configuration for OpenGL");
        }
        const EGLint attributes[] = {EGL_CONTEXT_MAJOR_VERSION,
                                     4,
                                     EGL_CONTEXT_MINOR_VERSION,
                                     5,
                                     EGL_CONTEXT_OPENGL_PROFILE_MASK,
                                     EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                                     EGL_NONE};
        context_ = eglCreateContext(display_, config, EGL_NO_CONTEXT, attributes);
        if (context_ == EGL_NO_CONTEXT)
            throw Error("gl",
                        "no OpenGL 4.5 core context could be made (EGL error " + hex(eglGetError()) + ")");
        make_current();
    }
    ~HeadlessContext() {
        // (The display is the process's, shared with any other context: it is not terminated.)
        eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
        eglDestroyContext(display_, context_);
    }
    HeadlessContext(const HeadlessContext&) = delete;
    HeadlessContext& operator=(const HeadlessContext&) = delete;
    void make_current() {
        if (eglGetCurrentContext() == context_) return;
        if (!eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, context_))
            throw Error(
                "gl", "the OpenGL context could not be made current (EGL error " + hex(eglGetError()) + ")");
    }

  private:
    void try_display(EGLDisplay d) {
        EGLint major = 0, minor = 0;
        if (d != EGL_NO_DISPLAY && eglInitialize(d, &major, &minor)) display_ = d;
    }
    EGLDisplay display_ = EGL_NO_DISPLAY;
    EGLContext context_ = EGL_NO_CONTEXT;
};

// A shader's or program's info log (`get` is glGetShaderiv or glGetProgramiv, `log` the matching
// glGet*InfoLog).
template <typename Get, typename Log>
std::string info_log(GLuint object, Get get, Log log) {
    GLint n = 0;
    get(object, GL_INFO_LOG_LENGTH, &n);
    std::string text(size_t(std::max(n, 1)), '\0');
    log(object, n, nullptr, text.data());
    return text.c_str();
}

GLuint compile(GLenum stage, std::initializer_list<const char*> parts, const char* what,
               const std::string& defines = "") {
    std::vector<const char*> sources{"#version 450 core\n", defines.c_str()};
    for (const char* p : parts) sources.push_back(p), sources.push_back("\n");
    const GLuint s = glCreateShader(stage);
    glShaderSource(s, GLsizei(sources.size()), sources.data(), nullptr);
    glCompileShader(s);
    GLint ok = 0;
    glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
    if (!ok) {
        const std::string log = info_log(s, glGetShaderiv, glGetShaderInfoLog);
        glDeleteShader(s);
        throw Error("gl", std::string(what) + " does not compile: " + log);
    }
    return s;
}

// A program of the compiled stages (deleted here, linked or not).
GLuint link(std::initializer_list<GLuint> stages, const char* what) {
    const GLuint p = glCreateProgram();
    for (const GLuint st : stages) glAttachShader(p, st);
    glLinkProgram(p);
    for (const GLuint st : stages) glDeleteShader(st);
    GLint ok = 0;
    glGetProgramiv(p, GL_LINK_STATUS, &ok);
    if (!ok) {
        const std::string log = info_log(p, glGetProgramiv, glGetProgramInfoLog);
        glDeleteProgram(p);
        throw Error("gl", std::string(what) + " does not link: " + log);
    }
    return p;
}

// A buffer that grows to what it is asked to hold (contents replaced).
struct Buffer {
    GLuint name = 0;
    size_t capacity = 0;
    // (At least 16 bytes are kept, so that an empty array still binds; only `bytes` are read.)
    void upload(const void* data, size_t bytes) {
        if (!name) glCreateBuffers(1, &name);
        const size_t size = std::max<size_t>(bytes, 16);
        if (size > capacity) {
            glNamedBufferData(name, GLsizeiptr(size), nullptr, GL_DYNAMIC_DRAW);
            capacity = size;
        }
        if (data && bytes) glNamedBufferSubData(name, 0, GLsizeiptr(bytes), data);
    }
    void release() {
        if (name) glDeleteBuffers(1, &name);
        name = 0, capacity = 0;
    }
};

// A vertex of an opaque surface: position, normal, uv.
struct SurfaceVertex {
    glm::vec3 p, n;
    glm::vec2 uv;
};

// A draw of the opaque surfaces: a run of vertices and its albedo.
struct SurfaceDraw {
    GLuint buffer = 0;  // its vertices' buffer
    GLint first = 0;
    GLsizei count = 0;
    glm::vec3 albedo{0.0f};
    const SurfaceTexture* texture = nullptr;
};

class GlRenderer final : public Renderer {
  public:
    explicit GlRenderer(bool use_current_context) {
        if (!use_current_context) context_ = std::make_unique<HeadlessContext>();
        if (epoxy_gl_version() < 45)
            throw Error("gl", "OpenGL 4.5 is needed, the context has " +
                                  std::to_string(epoxy_gl_version() / 10) + "." +
                                  std::to_string(epoxy_gl_version() % 10));
        description_ = std::string("OpenGL ") + reinterpret_cast<const char*>(glGetString(GL_VERSION)) +
                       ", " + reinterpret_cast<const char*>(glGetString(GL_RENDERER));
        composite_ =
            link({compile(GL_VERTEX_SHADER, {kShadingMath, kCommon, kFullscreenVert}, "fullscreen.vert"),
                  compile(GL_FRAGMENT_SHADER, {kShadingMath, kCommon, kCompositeFrag}, "composite.frag")},
                 "the composite program");
        glCreateVertexArrays(1, &empty_vao_);
        glCreateVertexArrays(1, &surface_vao_);
        const GLuint offsets[3] = {offsetof(SurfaceVertex, p), offsetof(SurfaceVertex, n),
                                   offsetof(SurfaceVertex, uv)};
        for (GLuint a = 0; a < 3; ++a) {  // (the buffer is bound per draw)
            glEnableVertexArrayAttrib(surface_vao_, a);
            glVertexArrayAttribFormat(surface_vao_, a, a == 2 ? 2 : 3, GL_FLOAT, GL_FALSE, offsets[a]);
            glVertexArrayAttribBinding(surface_vao_, a, 0);
        }
        const GLuint dummy_texels[4] = {0, 0, 0, 0};
        glCreateTextures(GL_TEXTURE_3D, 1, &dummy3d_);
        glTextureStorage3D(dummy3d_, 1, GL_RGBA8, 1, 1, 1);
        glTextureSubImage3D(dummy3d_, 0, 0, 0, 0, 1, 1, 1, GL_RGBA, GL_UNSIGNED_BYTE, dummy_texels);
        glCreateTextures(GL_TEXTURE_2D, 1, &dummy2d_);
        glTextureStorage2D(dummy2d_, 1, GL_RGBA8, 1, 1);
        glTextureSubImage2D(dummy2d_, 0, 0, 0, 1, 1, GL_RGBA, GL_UNSIGNED_BYTE, dummy_texels);
        check("setting up");
    }
    ~GlRenderer() override {
        try {
            if (context_) context_->make_current();
        } catch (const Error&) {
            return;  // (nothing can be freed without the context)
        }
        for (Buffer* b :
             {&frame_buf_, &shade_buf_, &planes_, &maps_, &corners_, &positions_, &normals_, &order_,
              &surface_vbo_, &shadow_maps_, &shadow_views_, &shadow_texels_, &shadow_layers_})
            b->release();
        for (auto& [key, v] : variants_) glDeleteProgram(v.surface), glDeleteProgram(v.shell);
        glDeleteProgram(composite_);
        if (nodes_) glDeleteProgram(nodes_);
        if (exact_) glDeleteProgram(exact_);
        glDeleteVertexArrays(1, &empty_vao_);
        glDeleteVertexArrays(1, &surface_vao_);
        release_volume();
        release_targets();
        for (auto& [k, t] : surface_textures_) glDeleteTextures(1, &t.name);
        glDeleteTextures(1, &dummy3d_);
        glDeleteTextures(1, &dummy2d_);
    }

    const char* name() const override { return "gl"; }
    // The light's view of a shadow map, by the CPU renderer for now (the maps' texels are the CPU
    // renderer's; the GL renderer reads them at every sample and surface, as the CPU renderer does).
    // The light's view of a shadow map (render/cpu/tiled.cpp's, the same texels): the opaque surfaces'
    // and (opaque mode) the texture's first stop; semi-transparent, every segment's optical depths into
    // per-texel lists, then shadow_nodes.comp makes each texel's depth-mode stop or layers. Where a
    // texel's ray crosses more segments than the compute pass keeps, the CPU renderer draws the view.
    double render_shadow_view(const FrameInput& in, bool transmittance, ShadowView& out) override {
        const RenderSettings& s = in.settings;
        const Camera& cam = in.camera;
        const size_t T = in.shell.tet_count(), W = size_t(cam.width), H = size_t(cam.height);
        const int L = s.shadows.layers;
        const double once = begin_pass(in);
        draw_surfaces(in);
        const bool capture = !s.opaque;
        size_t words = std::max<size_t>(capture_words_.capacity / 4, W * H * 16);
        for (int attempt = 0;; ++attempt) {
            if (capture) {
                const uint32_t none = ~0u, zero = 0;
                capture_heads_.upload(nullptr, W * H * 4);
                glClearNamedBufferData(capture_heads_.name, GL_R32UI, GL_RED_INTEGER, GL_UNSIGNED_INT, &none);
                capture_words_.upload(nullptr, 4 * (words + 1));
                glNamedBufferSubData(capture_words_.name, 0, 4, &zero);
                glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 12, capture_heads_.name);
                glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 13, capture_words_.name);
            }
            capturing_ = capture;
            const Variant& v = frame_variant(in);
            glUseProgram(v.shell);
            glUniform1ui(glGetUniformLocation(v.shell, "u_capture_capacity"), GLuint(words));
            draw_shell(in, T);
            capturing_ = false;
            if (!capture) break;
            uint32_t used = 0;
            glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT | GL_BUFFER_UPDATE_BARRIER_BIT);
            glGetNamedBufferSubData(capture_words_.name, 0, 4, &used);
            if (used <= words) break;
            if (attempt > 0 || used > (size_t(1) << 28)) return cpu_view(in, transmittance, out);
            words = size_t(used) + size_t(used) / 8;  // grown to what it needed, and drawn again
        }
        out.camera = cam;
        out.layers = transmittance ? L : 0;
        out.texels.assign(W * H, ShadowTexel{});
        out.layer_data.clear();
        // The opaque stops: the surfaces' t, and the texture's hit in opaque mode.
        std::vector<float> surface(W * H), shell(W * H);
        glGetTextureImage(surface_limit_, 0, GL_RED, GL_FLOAT, GLsizei(4 * W * H), surface.data());
        if (s.opaque) glGetTextureImage(shell_t_, 0, GL_RED, GL_FLOAT, GLsizei(4 * W * H), shell.data());
        std::vector<glm::vec4> nodes;
        std::vector<float> layers;
        if (capture) {
            if (!nodes_)
                nodes_ = link({compile(GL_COMPUTE_SHADER, {kShadowNodes}, "shadow_nodes.comp")},
                              "the shadow-map program");
            node_texels_.upload(nullptr, W * H * 16);
            node_layers_.upload(nullptr, transmittance ? W * H * size_t(L) * 4 : 4);
            glUseProgram(nodes_);
            glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 12, capture_heads_.name);
            glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 13, capture_words_.name);
            glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 14, node_texels_.name);
            glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 15, node_layers_.name);
            glUniform1i(glGetUniformLocation(nodes_, "u_texels"), GLint(W * H));
            glUniform1i(glGetUniformLocation(nodes_, "u_layers"), L);
            glUniform1i(glGetUniformLocation(nodes_, "u_transmittance"), transmittance ? 1 : 0);
            glUniform1f(glGetUniformLocation(nodes_, "u_tau_threshold"),
                        float(-std::log1p(-std::min(double(s.shadows.threshold), 0.999999))));
            glDispatchCompute(GLuint((W * H + 63) / 64), 1, 1);
            glMemoryBarrier(GL_BUFFER_UPDATE_BARRIER_BIT);
            nodes.resize(W * H);
            glGetNamedBufferSubData(node_texels_.name, 0, GLsizeiptr(W * H * 16), nodes.data());
            if (transmittance) {
                layers.resize(W * H * size_t(L));
                glGetNamedBufferSubData(node_layers_.name, 0, GLsizeiptr(layers.size() * 4), layers.data());
            }
            for (const glm::vec4& n : nodes)
                if (n.w < 0.0f) return cpu_view(in, transmittance, out);  // a texel past kMaxRecords
        }
        check("drawing a shadow map");
        for (size_t k = 0; k < W * H; ++k) {
            ShadowTexel& tx = out.texels[k];
            const size_t g = (H - 1 - k / W) * W + k % W;  // (GL's rows go up from the bottom)
            if (surface[g] < FLT_MAX) tx.opaque = surface[g];
            if (s.opaque && shell[g] < FLT_MAX) tx.opaque = std::min(tx.opaque, shell[g]);
            if (!capture) continue;
            const glm::vec4 n = nodes[k];
            if (!transmittance) {
                tx.opaque = std::min(tx.opaque, n.x);
            } else if (n.w > 0.0f) {
                tx.record = int32_t(out.layer_data.size());
                tx.start = n.y, tx.inv_spacing = n.z;
                out.layer_data.insert(out.layer_data.end(), layers.begin() + ptrdiff_t(k * size_t(L)),
                                      layers.begin() + ptrdiff_t((k + 1) * size_t(L)));
            }
        }
        return once;
    }
    double cpu_view(const FrameInput& in, bool transmittance, ShadowView& out) {
        if (!cpu_) cpu_ = make_cpu_renderer();
        return cpu_->render_shadow_view(in, transmittance, out);
    }
    std::string description() const override { return "gl: " + description_; }
    // Every program of the variant with every feature but opaque mode, and the composite.
    std::vector<GLuint> programs() {
        const Variant& v = variant(false, false, true, true);
        return {v.shell, v.surface, composite_};
    }
    void make_current() {
        if (context_) context_->make_current();
    }

    RenderStats render(const FrameInput& in, Framebuffer& out) override {
        RenderStats stats;
        const auto t0 = std::chrono::steady_clock::now();
        stats.ms_first_use = begin_pass(in);
        upload_shadows(in);
        draw_surfaces(in);
        draw_shell(in, in.shell.tet_count());
        draw_composite();
        out.resize(in.camera.width, in.camera.height);
        read_back(out);
        if (in.settings.shell_layers) read_layers(out);
        check("rendering");
        stats.ms = ms_since(t0) - stats.ms_first_use;
        stats.texture_bytes = texture_bytes_;
        stats.texture_voxels = in.volume.base().voxel_count();
        // (segments, samples and covered pixels are not counted: RenderStats says so for GL)
        return stats;
    }

  private:
    static double ms_since(std::chrono::steady_clock::time_point t) {
        return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
    }
    void check(const char* what) {
        const GLenum e = glGetError();
        if (e != GL_NO_ERROR) throw Error("gl", std::string(what) + ": GL error " + hex(e));
    }

    // What a frame and a shadow map's light view both do first: the checks, the context, the uploads (the
    // texture's first use timed apart: returned), the order, the targets. Shadows are read by render only.
    double begin_pass(const FrameInput& in) {
        check_frame_input(in);
        const size_t T = in.shell.tet_count();
        if (!in.settings.opaque && in.back_to_front.size() != T)
            throw Error("order", "has " + std::to_string(in.back_to_front.size()) + " entries for " +
                                     std::to_string(T) + " tets");
        if (T * 12 > size_t(INT32_MAX) || T * 96 > size_t(1) << 31)
            throw Error("shell", std::to_string(T) + " tets are more than the gl renderer draws");
        if (in.volume.level_count() > kMaxLevels)
            throw Error("texture", std::to_string(in.volume.level_count()) + " mip levels (at most " +
                                       std::to_string(kMaxLevels) + ")");
        make_current();
        const auto t0 = std::chrono::steady_clock::now();
        upload_volume(in.volume);
        const double once = ms_since(t0);
        upload_shell(in.shell);
        upload_surfaces(in);
        upload_frame(in);
        upload_order(in, T);
        any_shadows_ = false;
        resize_targets(in.camera.width, in.camera.height);
        return once;
    }

    // The texture's levels as three mip-mapped 3D textures (the pyramid halves each axis down to 1, as
    // GL's mip chain does), from the packed words the CPU renderer samples (pack_level), so that both
    // backends read the same texels: straight colour (8 bits) and alpha (16) in 16 bits, normals in 8
    // (signed; their length is the coherence the shading reads), emission as RGB9_E5 (4 bytes). u and v
    // repeat, w clamps, as trilinear_cell; each level is read on its own (no filtering between levels: the
    // two-level rule corrects each level's opacity before the blend).
    void upload_volume(const Volume& v) {
        if (volume_revision_ == v.revision && v.revision != 0 && volume_base_ == &v.levels.front()) return;
        release_volume();
        const VolumeLevel& l0 = v.base();
        const GLsizei levels = GLsizei(v.level_count());
        auto make = [&](GLenum format) {
            GLuint t = 0;
            glCreateTextures(GL_TEXTURE_3D, 1, &t);
            glTextureStorage3D(t, levels, format, l0.nx, l0.ny, l0.nz);
            glTextureParameteri(t, GL_TEXTURE_MIN_FILTER, GL_LINEAR_MIPMAP_NEAREST);
            glTextureParameteri(t, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
            glTextureParameteri(t, GL_TEXTURE_WRAP_S, GL_REPEAT);
            glTextureParameteri(t, GL_TEXTURE_WRAP_T, GL_REPEAT);
            glTextureParameteri(t, GL_TEXTURE_WRAP_R, GL_CLAMP_TO_EDGE);
            glTextureParameteri(t, GL_TEXTURE_MAX_LEVEL, levels - 1);
            return t;
        };
        rgba_tex_ = make(GL_RGBA16);
        normal_tex_ = make(GL_RGBA8_SNORM);
        const bool glow = v.emissive();
        if (glow) emission_tex_ = make(GL_RGB9_E5);
        texture_bytes_ = 0;
        std::vector<uint16_t> rgba;
        std::vector<int8_t> normals;
        std::vector<uint64_t> own_words;  // (an unpacked volume's level packed, as the CPU caches do)
        std::vector<uint32_t> own_emission;
        for (GLint k = 0; k < levels; ++k) {
            const VolumeLevel& l = v.levels[size_t(k)];
            const size_t n = l.voxel_count();
            if (!l.packed()) pack_level(l, own_words, own_emission);
            const uint64_t* words = l.packed() ? l.words.data() : own_words.data();
            rgba.resize(4 * n), normals.resize(4 * n);
            for (size_t i = 0; i < n; ++i) {
                const uint64_t w = words[i];
                auto byte = [&](int b) { return uint16_t(w >> (8 * b) & 0xffu); };
                for (int c3 = 0; c3 < 3; ++c3)
                    rgba[4 * i + size_t(c3)] = uint16_t(257 * byte(c3));  // c / 255
                rgba[4 * i + 3] = uint16_t(texel_alpha16(w));
                for (int c3 = 0; c3 < 3; ++c3) normals[4 * i + size_t(c3)] = int8_t(int(byte(4 + c3)) - 128);
                normals[4 * i + 3] = 0;
            }
            glTextureSubImage3D(rgba_tex_, k, 0, 0, 0, l.nx, l.ny, l.nz, GL_RGBA, GL_UNSIGNED_SHORT,
                                rgba.data());
            glTextureSubImage3D(normal_tex_, k, 0, 0, 0, l.nx, l.ny, l.nz, GL_RGBA, GL_BYTE, normals.data());
            texture_bytes_ += 12 * n;
            if (glow) {
                // (RGB9_E5 words as they are: GL's own layout; a level without emission glows nowhere.)
                const std::vector<uint32_t>& src = l.packed() ? l.emission9e5 : own_emission;
                const uint32_t* em = src.data();
                if (src.size() < n) own_emission.assign(n, 0u), em = own_emission.data();
                glTextureSubImage3D(emission_tex_, k, 0, 0, 0, l.nx, l.ny, l.nz, GL_RGB,
                                    GL_UNSIGNED_INT_5_9_9_9_REV, em);
                texture_bytes_ += 4 * n;
            }
        }
        volume_revision_ = v.revision, volume_base_ = &v.levels.front();
        level_count_ = v.level_count();
        layer_length_.assign(v.levels.size(), 1.0f);
        for (size_t k = 0; k < v.levels.size(); ++k) layer_length_[k] = v.levels[k].layer_length;
        check("uploading the texture");
    }
    void release_volume() {
        for (GLuint* t : {&rgba_tex_, &normal_tex_, &emission_tex_})
            if (*t) glDeleteTextures(1, t), *t = 0;
        volume_revision_ = 0, volume_base_ = nullptr;
    }

    // The tets' planes, maps and corners, the shell's vertices and normals: topology once, geometry
    // when it changes (update_shell_geometry gives a new revision; a deforming mesh re-uploads planes,
    // maps, positions and normals, not the corners).
    void upload_shell(const Shell& shell) {
        const size_t T = shell.tet_count();
        const bool topology = shell.revision == 0 || shell.revision != topology_revision_ || T != tets_;
        const bool geometry =
            topology || shell.geometry_revision == 0 || shell.geometry_revision != geometry_revision_;
        if (topology) {
            std::vector<glm::uvec4> c(T);
            for (size_t t = 0; t < T; ++t)
                c[t] = glm::uvec4(shell.tets[t][0], shell.tets[t][1], shell.tets[t][2], shell.tets[t][3]);
            corners_.upload(c.data(), c.size() * sizeof(glm::uvec4));
            std::vector<uint32_t> identity(T);
            for (size_t t = 0; t < T; ++t) identity[t] = uint32_t(t);
            identity_ = std::move(identity);
            topology_revision_ = shell.revision, tets_ = T;
        }
        if (!geometry) return;
        std::vector<glm::vec4> planes(4 * T);
        std::vector<GlTetMaps> maps(T);
        for (size_t t = 0; t < T; ++t) {
            for (int f = 0; f < 4; ++f)
                planes[4 * t + size_t(f)] = glm::vec4(shell.planes[t][f].n, shell.planes[t][f].d);
            const TexMap& m = shell.maps[t];
            for (int c = 0; c < 3; ++c) maps[t].a[c] = glm::vec4(m.A[c], m.b[c]);
            // The barycentric matrix of the smooth shading frame (render/cpu/tiled.cpp tet_setup).
            const glm::vec3 p0 = shell.vertex(uint32_t(t), 0);
            const glm::mat3 E(shell.vertex(uint32_t(t), 1) - p0, shell.vertex(uint32_t(t), 2) - p0,
                              shell.vertex(uint32_t(t), 3) - p0);
            const glm::mat3 B = std::abs(glm::determinant(E)) > 0.0f ? glm::inverse(E) : glm::mat3(0.0f);
            for (int c = 0; c < 3; ++c) maps[t].b[c] = glm::vec4(B[c], 0.0f);
        }
        planes_.upload(planes.data(), planes.size() * sizeof(glm::vec4));
        maps_.upload(maps.data(), maps.size() * sizeof(GlTetMaps));
        std::vector<glm::vec4> p(shell.vertices.size()), n(shell.vertices.size());
        for (size_t i = 0; i < p.size(); ++i) {
            p[i] = glm::vec4(shell.vertices[i], 1.0f);
            n[i] = glm::vec4(i < shell.normals.size() ? shell.normals[i] : glm::vec3(0.0f), 0.0f);
        }
        positions_.upload(p.data(), p.size() * sizeof(glm::vec4));
        normals_.upload(n.data(), n.size() * sizeof(glm::vec4));
        geometry_revision_ = shell.geometry_revision;
        check("uploading the shell");
    }

    // The base's triangles and each object's, one vertex a corner (the base's uv from the tets over it,
    // as the CPU renderer takes them), drawn in runs with their albedo.
    void upload_surfaces(const FrameInput& in) {
        const RenderSettings& s = in.settings;
        const Shell& shell = in.shell;
        const bool base = s.draw_base && !shell.base_triangles.empty();
        const bool base_uv = base && s.base_texture && s.base_texture->mapping == SurfaceTexture::Mapping::Uv;
        draws_.clear();
        // The base's vertices are made again only when the shell's geometry or the need for uv changes;
        // the objects' (a caller's arrays, which it may change in place) every frame.
        if (base) {
            const size_t B = shell.base_triangles.size();
            const int key = base_uv ? 2 : 1;
            if (shell.geometry_revision == 0 || shell.geometry_revision != base_revision_ ||
                key != base_key_) {
                const std::vector<std::array<glm::vec2, 3>> uv =
                    base_uv ? base_triangle_uvs(shell) : std::vector<std::array<glm::vec2, 3>>(B);
                std::vector<SurfaceVertex> v;
                v.reserve(3 * B);
                for (size_t b = 0; b < B; ++b)
                    for (int k = 0; k < 3; ++k) {
                        const uint32_t i = shell.base_triangles[b][size_t(k)];
                        v.push_back({shell.vertices[i], shell.normals[i], uv[b][size_t(k)]});
                    }
                base_vbo_.upload(v.data(), v.size() * sizeof(SurfaceVertex));
                base_revision_ = shell.geometry_revision, base_key_ = key;
            }
            draws_.push_back({base_vbo_.name, 0, GLsizei(3 * B), s.base_colour, s.base_texture.get()});
        }
        std::vector<SurfaceVertex>& v = object_vertices_;
        v.clear();
        for (const OpaqueObject& o : in.objects) {
            const GLint first = GLint(v.size());
            for (size_t f = 0; f + 2 < o.indices.size(); f += 3) {
                glm::vec3 p[3], n[3];
                glm::vec2 uv[3] = {glm::vec2(0.0f), glm::vec2(0.0f), glm::vec2(0.0f)};
                for (int k = 0; k < 3; ++k) {
                    const uint32_t i = o.indices[f + size_t(k)];
                    p[k] = o.positions[i];
                    n[k] = o.normals.empty() ? glm::vec3(0.0f) : o.normals[i];
                    if (!o.uvs.empty()) uv[k] = o.uvs[i];
                }
                if (o.normals.empty()) n[0] = n[1] = n[2] = glm::cross(p[1] - p[0], p[2] - p[0]);
                for (int k = 0; k < 3; ++k) v.push_back({p[k], n[k], uv[k]});
            }
            draws_.push_back(
                {0, first, GLsizei(v.size()) - first, o.colour,
                 o.texture && (!o.uvs.empty() || o.texture->mapping == SurfaceTexture::Mapping::Spherical)
                     ? o.texture.get()
                     : nullptr});
        }
        if (!v.empty()) surface_vbo_.upload(v.data(), v.size() * sizeof(SurfaceVertex));
        for (SurfaceDraw& d : draws_)
            if (!d.buffer) d.buffer = surface_vbo_.name;
        // The colour textures they read, kept while they are drawn.
        for (auto& [k, t] : surface_textures_) t.used = false;
        for (const SurfaceDraw& d : draws_)
            if (d.texture) surface_texture(*d.texture).used = true;
        for (auto it = surface_textures_.begin(); it != surface_textures_.end();)
            if (!it->second.used)
                glDeleteTextures(1, &it->second.name), it = surface_textures_.erase(it);
            else
                ++it;
    }
    struct SurfaceTex {
        GLuint name = 0;
        const glm::vec3* data = nullptr;
        bool used = false;
    };
    SurfaceTex& surface_texture(const SurfaceTexture& st) {
        SurfaceTex& t = surface_textures_[&st];
        if (t.name && t.data == st.texels.data()) return t;
        if (t.name) glDeleteTextures(1, &t.name);
        glCreateTextures(GL_TEXTURE_2D, 1, &t.name);
        const bool ok =
            st.width > 0 && st.height > 0 && st.texels.size() == size_t(st.width) * size_t(st.height);
        // Its own pyramid, level for level the CPU renderer's (not glGenerateMipmap's, whose odd sides
        // are the driver's choice).
        const int levels = ok ? st.level_count() : 1;
        glTextureStorage2D(t.name, levels, GL_RGB32F, ok ? st.width : 1, ok ? st.height : 1);
        const glm::vec3 black(0.0f);
        glTextureSubImage2D(t.name, 0, 0, 0, ok ? st.width : 1, ok ? st.height : 1, GL_RGB, GL_FLOAT,
                            ok ? static_cast<const void*>(st.texels.data()) : &black);
        for (int k = 1; k < levels; ++k) {
            const SurfaceTexture::Level& l = st.mips[size_t(k) - 1];
            glTextureSubImage2D(t.name, k, 0, 0, l.width, l.height, GL_RGB, GL_FLOAT, l.texels.data());
        }
        glTextureParameteri(t.name, GL_TEXTURE_MAX_LEVEL, levels - 1);
        glTextureParameteri(t.name, GL_TEXTURE_MIN_FILTER, levels > 1 ? GL_LINEAR_MIPMAP_LINEAR : GL_LINEAR);
        glTextureParameteri(t.name, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
        glTextureParameteri(t.name, GL_TEXTURE_WRAP_S, GL_REPEAT);
        glTextureParameteri(t.name, GL_TEXTURE_WRAP_T,
                            st.mapping == SurfaceTexture::Mapping::Spherical ? GL_CLAMP_TO_EDGE : GL_REPEAT);
        t.data = st.texels.data();
        return t;
    }

    void upload_frame(const FrameInput& in) {
        const RenderSettings& s = in.settings;
        const Camera& c = in.camera;
        const VolumeLevel& l0 = in.volume.base();
        GlFrame f{};
        f.eye_ortho = glm::vec4(c.eye, c.ortho_height);
        f.f_aspect = glm::vec4(c.f, c.aspect);
        f.r_k = glm::vec4(c.r, c.k);
        f.u_unit = glm::vec4(c.u, s.unit_length);
        f.res_bias = glm::vec4(float(l0.nx), float(l0.ny), float(l0.nz), s.lod_bias);
        f.background = s.background;
        f.base_term = glm::vec4(s.base_colour, s.termination);
        f.size_samples = glm::ivec4(c.width, c.height, s.samples, s.mip_level);
        f.flags = glm::ivec4(level_count_ - 1, in.volume.emissive() ? 1 : 0, 0, int(in.shell.tet_count()));
        // The depth buffer's scale: the farthest shell vertex from the eye.
        float far = 0.0f;
        for (const glm::vec3& p : in.shell.vertices) far = std::max(far, glm::length(p - c.eye));
        f.lod = glm::vec4(in.volume.finer_levels, s.min_samples_per_voxel, std::max(far, 1e-6f),
                          s.blend_levels ? 0.0f : 1.0f);
        f.density = glm::vec4(s.opaque ? 0.0f : s.max_samples_per_voxel, 0.0f, 0.0f, 0.0f);
        for (size_t k = 0; k < layer_length_.size() && k < size_t(kMaxLevels); ++k)
            f.layer_length[k] = layer_length_[k];
        frame_buf_.upload(&f, sizeof f);
        const shading::ShadeParams sp = shading::shade_params(s);
        shade_buf_.upload(&sp, sizeof sp);
    }

    // The frame's shadow maps, in the layout of render/gl/shaders/shadow.glsl (ShadowTexel is already
    // its GlShadowTexel: a float, an int, two floats).
    void upload_shadows(const FrameInput& in) {
        static_assert(sizeof(ShadowTexel) == 16 && offsetof(ShadowTexel, record) == 4);
        GlShadowMap maps[MESO_MAX_LIGHTS] = {};
        std::vector<GlShadowView> views;
        std::vector<ShadowTexel> texels;
        std::vector<float> layers;
        any_shadows_ = false;
        for (const ShadowMap& m : in.shadows) {
            if (m.light < 0 || m.light >= MESO_MAX_LIGHTS || size_t(m.light) >= in.settings.lights.size() ||
                m.views.empty())
                continue;
            GlShadowMap& g = maps[m.light];
            g.position_bias = glm::vec4(m.light_position, m.bias);
            g.params = glm::vec4(m.slope_bias, float(m.views.front().layers), 0.0f, 0.0f);
            g.views = glm::ivec4(int(views.size()), int(m.views.size()), 0, 0);
            for (const ShadowView& v : m.views) {
                const Camera& c = v.camera;
                if (v.texels.size() != size_t(c.width) * size_t(c.height))
                    throw Error("shadows", "a view's texels do not match its size");
                GlShadowView gv{};
                gv.eye_ortho = glm::vec4(c.eye, c.ortho_height);
                gv.f_aspect = glm::vec4(c.f, c.aspect);
                gv.r_k = glm::vec4(c.r, c.k);
                gv.u_angle = glm::vec4(c.u, c.pixel_angle());
                gv.size = glm::ivec4(c.width, c.height, int(texels.size()), int(layers.size()));
                views.push_back(gv);
                texels.insert(texels.end(), v.texels.begin(), v.texels.end());
                layers.insert(layers.end(), v.layer_data.begin(), v.layer_data.end());
            }
            any_shadows_ = true;
        }
        if (texels.size() > size_t(INT32_MAX) || layers.size() > size_t(INT32_MAX))
            throw Error("shadows", "the maps are larger than the gl renderer reads");
        shadow_maps_.upload(maps, sizeof maps);
        shadow_views_.upload(views.data(), views.size() * sizeof(GlShadowView));
        shadow_texels_.upload(texels.data(), texels.size() * sizeof(ShadowTexel));
        shadow_layers_.upload(layers.data(), layers.size() * sizeof(float));
    }

    void upload_order(const FrameInput& in, size_t T) {
        const uint32_t* data = in.settings.opaque ? identity_.data() : in.back_to_front.data();
        order_.upload(data, T * sizeof(uint32_t));
    }

    void resize_targets(int w, int h) {
        if (w == width_ && h == height_ && fbo_surface_) return;
        release_targets();
        auto tex = [&](GLenum format) {
            GLuint t = 0;
            glCreateTextures(GL_TEXTURE_2D, 1, &t);
            glTextureStorage2D(t, 1, format, w, h);
            glTextureParameteri(t, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
            glTextureParameteri(t, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
            return t;
        };
        surface_colour_ = tex(GL_RGBA32F), surface_limit_ = tex(GL_R32F),
        surface_depth_ = tex(GL_DEPTH_COMPONENT32F);
        shell_t_ = tex(GL_R32F);
        shell_colour_ = tex(GL_RGBA32F), shell_depth_ = tex(GL_DEPTH_COMPONENT32F),
        final_colour_ = tex(GL_RGBA32F);
        glCreateFramebuffers(1, &fbo_surface_);
        glNamedFramebufferTexture(fbo_surface_, GL_COLOR_ATTACHMENT0, surface_colour_, 0);
        glNamedFramebufferTexture(fbo_surface_, GL_COLOR_ATTACHMENT1, surface_limit_, 0);
        glNamedFramebufferTexture(fbo_surface_, GL_DEPTH_ATTACHMENT, surface_depth_, 0);
        const GLenum two[2] = {GL_COLOR_ATTACHMENT0, GL_COLOR_ATTACHMENT1};
        glNamedFramebufferDrawBuffers(fbo_surface_, 2, two);
        glCreateFramebuffers(1, &fbo_shell_);
        glNamedFramebufferTexture(fbo_shell_, GL_COLOR_ATTACHMENT0, shell_colour_, 0);
        glNamedFramebufferTexture(fbo_shell_, GL_COLOR_ATTACHMENT1, shell_t_, 0);
        glNamedFramebufferTexture(fbo_shell_, GL_DEPTH_ATTACHMENT, shell_depth_, 0);
        glCreateFramebuffers(1, &fbo_final_);
        glNamedFramebufferTexture(fbo_final_, GL_COLOR_ATTACHMENT0, final_colour_, 0);
        for (GLuint fb : {fbo_surface_, fbo_shell_, fbo_final_})
            if (glCheckNamedFramebufferStatus(fb, GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
                throw Error("gl", "a float framebuffer of " + std::to_string(w) + "x" + std::to_string(h) +
                                      " is not supported");
        width_ = w, height_ = h;
    }
    void release_targets() {
        for (GLuint* f : {&fbo_surface_, &fbo_shell_, &fbo_final_, &fbo_mask_})
            if (*f) glDeleteFramebuffers(1, f), *f = 0;
        if (exact_mask_) glDeleteTextures(1, &exact_mask_), exact_mask_ = 0;
        for (GLuint* t : {&surface_colour_, &surface_limit_, &surface_depth_, &shell_colour_, &shell_t_,
                          &shell_depth_, &final_colour_})
            if (*t) glDeleteTextures(1, t), *t = 0;
        width_ = height_ = 0;
    }

    // The surface and shell programs compiled for one set of features (llvmpipe runs both sides of a
    // branch under a lane mask, so a program that holds every mode costs every mode: 10x here), made
    // when first used (a few hundred milliseconds on llvmpipe).
    struct Variant {
        GLuint surface = 0, shell = 0;
    };
    const Variant& variant(bool opaque, bool glow, bool lit, bool shadows, bool capture = false,
                           bool exact = false, bool mask = false) {
        shadows = shadows && lit, glow = glow && !opaque, capture = capture && !opaque;
        exact = exact && !opaque && !capture;
        const int key = (opaque ? 1 : 0) | (glow ? 2 : 0) | (lit ? 4 : 0) | (shadows ? 8 : 0) |
                        (capture ? 16 : 0) | (exact ? 32 : 0) | (mask ? 64 : 0);
        Variant& v = variants_[key];
        if (v.shell) return v;
        const std::string d =
            "#define MESO_OPAQUE " + std::to_string(opaque ? 1 : 0) + "\n#define MESO_GLOW " +
            std::to_string(glow ? 1 : 0) + "\n#define MESO_LIT " + std::to_string(lit ? 1 : 0) +
            "\n#define MESO_SHADOWS " + std::to_string(shadows ? 1 : 0) + "\n#define MESO_CAPTURE " +
            std::to_string(capture ? 1 : 0) + "\n#define MESO_EXACT " + std::to_string(exact ? 1 : 0) +
            "\n#define MESO_MASK " + std::to_string(mask ? 1 : 0) + "\n";
        v.surface = link(
            {compile(GL_VERTEX_SHADER, {kShadingMath, kCommon, kSurfaceVert}, "surface.vert", d),
             compile(GL_FRAGMENT_SHADER, {kShadingMath, kCommon, kShadow, kSurfaceFrag}, "surface.frag", d)},
            "the surface program");
        v.shell = link(
            {compile(GL_VERTEX_SHADER, {kShadingMath, kCommon, kShellCommon, kShellVert}, "shell.vert", d),
             compile(GL_FRAGMENT_SHADER, {kShadingMath, kCommon, kShellCommon, kShadow, kShellFrag},
                     "shell.frag", d)},
            "the shell program");
        return v;
    }
    const Variant& frame_variant(const FrameInput& in, bool exact = false) {
        return variant(in.settings.opaque, in.volume.emissive(), !in.settings.unlit, any_shadows_, capturing_,
                       exact);
    }

    void bind_blocks() {
        glBindBufferBase(GL_UNIFORM_BUFFER, 0, frame_buf_.name);
        glBindBufferBase(GL_UNIFORM_BUFFER, 1, shade_buf_.name);
        glBindBufferBase(GL_UNIFORM_BUFFER, 2, shadow_maps_.name);
        glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 1, planes_.name);
        glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 2, maps_.name);
        glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 3, corners_.name);
        glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 4, positions_.name);
        glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 5, normals_.name);
        glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 6, order_.name);
        glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 9, shadow_views_.name);
        glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 10, shadow_texels_.name);
        glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 11, shadow_layers_.name);
    }

    void draw_surfaces(const FrameInput& in) {
        glViewport(0, 0, width_, height_);
        glBindFramebuffer(GL_FRAMEBUFFER, fbo_surface_);
        const float zero[4] = {0, 0, 0, 0}, far[4] = {FLT_MAX, 0, 0, 0}, one = 1.0f;
        glClearNamedFramebufferfv(fbo_surface_, GL_COLOR, 0, zero);
        glClearNamedFramebufferfv(fbo_surface_, GL_COLOR, 1, far);
        glClearNamedFramebufferfv(fbo_surface_, GL_DEPTH, 0, &one);
        if (draws_.empty()) return;
        glDisable(GL_BLEND);
        glDisable(GL_CULL_FACE);
        glEnable(GL_DEPTH_TEST);
        glDepthFunc(GL_LESS);
        glDepthMask(GL_TRUE);
        const GLuint surface = frame_variant(in).surface;
        glUseProgram(surface);
        bind_blocks();
        glBindVertexArray(surface_vao_);
        const GLint albedo = glGetUniformLocation(surface, "u_albedo"),
                    mode = glGetUniformLocation(surface, "u_texture_mode"),
                    centre = glGetUniformLocation(surface, "u_centre"),
                    scale = glGetUniformLocation(surface, "u_uv_scale"),
                    sampler = glGetUniformLocation(surface, "u_texture");
        glUniform1i(sampler, 0);
        for (const SurfaceDraw& d : draws_) {
            glUniform3fv(albedo, 1, &d.albedo.x);
            int m = 0;
            if (d.texture) {
                m = d.texture->mapping == SurfaceTexture::Mapping::Spherical ? 2 : 1;
                glBindTextureUnit(0, surface_textures_[d.texture].name);
                glUniform3fv(centre, 1, &d.texture->centre.x);
                glUniform2fv(scale, 1, &d.texture->uv_scale.x);
            } else {
                glBindTextureUnit(0, dummy2d_);
            }
            glUniform1i(mode, m);
            if (d.count == 0) continue;
            glVertexArrayVertexBuffer(surface_vao_, 0, d.buffer, 0, sizeof(SurfaceVertex));
            glDrawArrays(GL_TRIANGLES, d.first, d.count);
        }
        (void)in;
    }

    void draw_shell(const FrameInput& in, size_t T) {
        const bool opaque = in.settings.opaque;
        // Visibility cycles: their pixels composited in exact order (MESO_EXACT, exact.comp), as the CPU
        // renderer does. (A shadow map's light pass sorts its lists anyway.)
        const bool exact = !opaque && !capturing_ && !in.exact_tets.empty();
        size_t words = std::max<size_t>(exact_words_.capacity / 4, 7 * size_t(width_) * size_t(height_));
        if (exact) draw_exact_mask(in, T);
        for (int attempt = 0;; ++attempt) {
            if (exact) {
                const uint32_t none = ~0u, zero = 0;
                exact_heads_.upload(nullptr, 4 * size_t(width_) * size_t(height_));
                glClearNamedBufferData(exact_heads_.name, GL_R32UI, GL_RED_INTEGER, GL_UNSIGNED_INT, &none);
                exact_words_.upload(nullptr, 4 * (words + 1));
                glNamedBufferSubData(exact_words_.name, 0, 4, &zero);
            }
            draw_shell_pass(in, T, exact, words);
            if (!exact) return;
            uint32_t used = 0;
            glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT | GL_BUFFER_UPDATE_BARRIER_BIT);
            glGetNamedBufferSubData(exact_words_.name, 0, 4, &used);
            if (used <= words) break;
            if (attempt > 0) throw Error("gl", "the visibility cycles' lists outgrew their buffer");
            words = size_t(used) + size_t(used) / 8;
        }
        if (!exact_)
            exact_ = link({compile(GL_COMPUTE_SHADER, {kExact}, "exact.comp")}, "the cycles' program");
        glUseProgram(exact_);
        glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 12, exact_heads_.name);
        glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 13, exact_words_.name);
        glBindImageTexture(0, shell_colour_, 0, GL_FALSE, 0, GL_WRITE_ONLY, GL_RGBA32F);
        glUniform1i(glGetUniformLocation(exact_, "u_width"), width_);
        glUniform1i(glGetUniformLocation(exact_, "u_height"), height_);
        glUniform1f(glGetUniformLocation(exact_, "u_termination"), in.settings.termination);
        glDispatchCompute(GLuint((size_t(width_) * size_t(height_) + 63) / 64), 1, 1);
        glMemoryBarrier(GL_TEXTURE_FETCH_BARRIER_BIT | GL_SHADER_IMAGE_ACCESS_BARRIER_BIT);
    }

    // The pixels the cycle's tets cover, into exact_mask_ (their faces drawn as any tet's).
    void draw_exact_mask(const FrameInput& in, size_t T) {
        for (const uint32_t t : in.exact_tets)
            if (t >= T) throw Error("exact_tets", "a tet index past the shell");
        exact_order_.upload(in.exact_tets.data(), 4 * in.exact_tets.size());
        if (!exact_mask_) {
            glCreateTextures(GL_TEXTURE_2D, 1, &exact_mask_);
            glTextureStorage2D(exact_mask_, 1, GL_R8, width_, height_);
            glCreateFramebuffers(1, &fbo_mask_);
            glNamedFramebufferTexture(fbo_mask_, GL_COLOR_ATTACHMENT0, exact_mask_, 0);
        }
        glBindFramebuffer(GL_FRAMEBUFFER, fbo_mask_);
        const float zero[4] = {0, 0, 0, 0};
        glClearNamedFramebufferfv(fbo_mask_, GL_COLOR, 0, zero);
        glDisable(GL_BLEND);
        glDisable(GL_DEPTH_TEST);
        const Variant& v = variant(false, false, false, false, false, false, true);
        glUseProgram(v.shell);
        bind_blocks();
        glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 6, exact_order_.name);
        glUniform1ui(glGetUniformLocation(v.shell, "u_tets"), GLuint(in.exact_tets.size()));
        glBindTextureUnit(3, surface_limit_);
        glBindVertexArray(empty_vao_);
        glDrawArrays(GL_TRIANGLES, 0, GLsizei(12 * in.exact_tets.size()));
    }

    void draw_shell_pass(const FrameInput& in, size_t T, bool exact, size_t exact_words) {
        const bool opaque = in.settings.opaque;
        glBindFramebuffer(GL_FRAMEBUFFER, fbo_shell_);
        const float zero[4] = {0, 0, 0, 0}, far[4] = {FLT_MAX, 0, 0, 0}, one = 1.0f;
        const GLenum both[2] = {GL_COLOR_ATTACHMENT0, GL_COLOR_ATTACHMENT1};
        glNamedFramebufferDrawBuffers(fbo_shell_, 2, both);
        glClearNamedFramebufferfv(fbo_shell_, GL_COLOR, 0, zero);
        glClearNamedFramebufferfv(fbo_shell_, GL_COLOR, 1, far);
        glClearNamedFramebufferfv(fbo_shell_, GL_DEPTH, 0, &one);
        // (the blend of a semi-transparent pass composites colour only; the t is opaque mode's)
        glNamedFramebufferDrawBuffers(fbo_shell_, opaque ? 2 : 1, both);
        if (T == 0) return;
        glDisable(GL_CULL_FACE);
        if (opaque) {
            glDisable(GL_BLEND);
            glEnable(GL_DEPTH_TEST);
            glDepthFunc(GL_LESS);
            glDepthMask(GL_TRUE);
        } else {
            glDisable(GL_DEPTH_TEST);
            glEnable(GL_BLEND);
            // Front to back: C += (1 - A) c, A += (1 - A) a (the paper's blend factors).
            glBlendEquation(GL_FUNC_ADD);
            glBlendFuncSeparate(GL_ONE_MINUS_DST_ALPHA, GL_ONE, GL_ONE_MINUS_DST_ALPHA, GL_ONE);
        }
        const Variant& v = frame_variant(in, exact);
        glUseProgram(v.shell);
        bind_blocks();
        glUniform1ui(glGetUniformLocation(v.shell, "u_tets"), GLuint(T));
        if (exact) {
            glBindTextureUnit(4, exact_mask_);
            glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 12, exact_heads_.name);
            glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 13, exact_words_.name);
            glUniform1ui(glGetUniformLocation(v.shell, "u_exact_capacity"), GLuint(exact_words));
        }
        glBindTextureUnit(0, rgba_tex_);
        glBindTextureUnit(1, normal_tex_);
        glBindTextureUnit(2, emission_tex_ ? emission_tex_ : dummy3d_);
        glBindTextureUnit(3, surface_limit_);
        glBindVertexArray(empty_vao_);
        glDrawArrays(GL_TRIANGLES, 0, GLsizei(12 * T));
        glDisable(GL_BLEND);
        glDisable(GL_DEPTH_TEST);
    }

    void draw_composite() {
        glBindFramebuffer(GL_FRAMEBUFFER, fbo_final_);
        glUseProgram(composite_);
        bind_blocks();
        glBindTextureUnit(0, shell_colour_);
        glBindTextureUnit(1, surface_colour_);
        glBindVertexArray(empty_vao_);
        glDrawArrays(GL_TRIANGLES, 0, 3);
    }

    void read_back(Framebuffer& out) {
        std::vector<glm::vec4>& rows = rows_;  // (kept: a frame's 4 MB at 512x512)
        rows.resize(size_t(width_) * size_t(height_));
        glBindFramebuffer(GL_READ_FRAMEBUFFER, fbo_final_);
        glReadBuffer(GL_COLOR_ATTACHMENT0);
        glPixelStorei(GL_PACK_ALIGNMENT, 4);
        glReadPixels(0, 0, width_, height_, GL_RGBA, GL_FLOAT, rows.data());
        for (int y = 0; y < height_; ++y)  // GL's rows go up from the bottom
            std::memcpy(&out.pixels[size_t(y) * size_t(width_)],
                        &rows[size_t(height_ - 1 - y) * size_t(width_)], size_t(width_) * sizeof(glm::vec4));
    }

    // The shell alone (its accumulation before the composite) and the opacity over the surfaces, as the
    // CPU renderer's finish_tile gives them.
    void read_layers(Framebuffer& out) {
        const size_t n = size_t(width_) * size_t(height_);
        std::vector<glm::vec4> shell(n), surface(n);
        glPixelStorei(GL_PACK_ALIGNMENT, 4);
        glGetTextureImage(shell_colour_, 0, GL_RGBA, GL_FLOAT, GLsizei(n * sizeof(glm::vec4)), shell.data());
        glGetTextureImage(surface_colour_, 0, GL_RGBA, GL_FLOAT, GLsizei(n * sizeof(glm::vec4)),
                          surface.data());
        out.shell_layer.resize(n);
        out.opacity.resize(n);
        for (int y = 0; y < height_; ++y)  // (GL's rows go up from the bottom)
            for (int x = 0; x < width_; ++x) {
                const size_t from = size_t(height_ - 1 - y) * size_t(width_) + size_t(x),
                             to = size_t(y) * size_t(width_) + size_t(x);
                const glm::vec4 a = shell[from];
                out.shell_layer[to] = a;
                out.opacity[to] = surface[from].w > 0.0f ? 1.0f : a.w;  // (a surface under it: opaque)
            }
    }

    std::unique_ptr<HeadlessContext> context_;
    std::string description_;
    std::map<int, Variant> variants_;
    std::vector<glm::vec4> rows_;  // read_back's
    Buffer base_vbo_;  // the base's vertices, for base_revision_ (geometry) and base_key_ (1, 2: with uv)
    uint64_t base_revision_ = 0;
    int base_key_ = 0;
    std::vector<SurfaceVertex> object_vertices_;
    GLuint composite_ = 0, empty_vao_ = 0, surface_vao_ = 0;
    GLuint dummy3d_ = 0, dummy2d_ = 0;
    std::unique_ptr<Renderer> cpu_;  // the shadow maps' light passes
    Buffer frame_buf_, shade_buf_, planes_, maps_, corners_, positions_, normals_, order_, surface_vbo_;
    Buffer shadow_maps_, shadow_views_, shadow_texels_, shadow_layers_;
    bool any_shadows_ = false;
    std::vector<uint32_t> identity_;
    uint64_t topology_revision_ = 0, geometry_revision_ = 0;
    size_t tets_ = 0;
    GLuint rgba_tex_ = 0, normal_tex_ = 0, emission_tex_ = 0;
    uint64_t volume_revision_ = 0;
    const VolumeLevel* volume_base_ = nullptr;
    int level_count_ = 0;
    std::vector<float> layer_length_;
    size_t texture_bytes_ = 0;
    std::vector<SurfaceDraw> draws_;
    std::map<const SurfaceTexture*, SurfaceTex> surface_textures_;
    int width_ = 0, height_ = 0;
    GLuint fbo_surface_ = 0, fbo_shell_ = 0, fbo_final_ = 0;
    GLuint shell_t_ = 0;
    GLuint exact_ = 0, exact_mask_ = 0, fbo_mask_ = 0;  // visibility cycles: program, mask, its target
    Buffer exact_order_, exact_heads_, exact_words_;
    bool capturing_ = false;  // drawing a shadow map's light pass
    GLuint nodes_ = 0;        // its compute program
    Buffer capture_heads_, capture_words_, node_texels_, node_layers_;
    GLuint surface_colour_ = 0, surface_limit_ = 0, surface_depth_ = 0, shell_colour_ = 0, shell_depth_ = 0,
           final_colour_ = 0;
};

}  // namespace

long reported_offset(Renderer& renderer, const std::string& name) {
    auto& r = dynamic_cast<GlRenderer&>(renderer);
    r.make_current();
    for (const GLuint program : r.programs()) {
        for (const GLenum kind : {GLenum(GL_UNIFORM), GLenum(GL_BUFFER_VARIABLE)}) {
            const GLuint index = glGetProgramResourceIndex(program, kind, name.c_str());
            if (index == GL_INVALID_INDEX) continue;
            const GLenum prop = GL_OFFSET;
            GLint offset = -1;
            glGetProgramResourceiv(program, kind, index, 1, &prop, 1, nullptr, &offset);
            return offset;
        }
    }
    return -1;
}

}  // namespace gl

std::unique_ptr<Renderer> make_gl_renderer(bool use_current_context) {
    return std::make_unique<gl::GlRenderer>(use_current_context);
}

}  // namespace meso
