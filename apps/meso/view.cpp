// meso view: the scene in a window (GLFW) with a panel (Dear ImGui): orbit, pan and zoom with the mouse,
// the light, samples, thickness, tiling, texture, sort, opaque and unlit modes, mip filtering, shadows
// and the backend changed live, animation played or scrubbed, and an overlay of the frame's times. Both
// backends draw into a Framebuffer that the window shows as a texture: the CPU renderer makes the
// viewer interactive where there is no GPU, the GL renderer shares the window's context.
#include <epoxy/gl.h>
#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_opengl3.h>
#include <imgui.h>
#include <glm/geometric.hpp>
#include <glm/gtc/quaternion.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "cli.h"
#include "meso/image.h"

namespace meso::app {

namespace {

std::string g_glfw_error;
void on_glfw_error(int, const char* text) {
    g_glfw_error = text ? text : "";
}

// 8-bit sRGB of a linear value in [0, 1], by a table of 4096 steps (within one 8-bit step of the curve
// at the dark end, where its slope is 12.92: the pow per channel cost 10 ms a 512x512 frame).
uint8_t srgb8(float linear) {
    static const std::vector<uint8_t> table = [] {
        std::vector<uint8_t> t(4097);
        for (size_t i = 0; i < t.size(); ++i) {
            t[i] = uint8_t(std::lround(std::clamp(linear_to_srgb(float(i) / 4096.0f), 0.0f, 1.0f) * 255.0f));
        }
        return t;
    }();
    return table[size_t(std::lround(std::clamp(linear, 0.0f, 1.0f) * 4096.0f))];
}

// The camera the mouse moves: an eye orbiting a target, its distance and the scene's up.
struct Orbit {
    glm::vec3 target{0.0f}, up{0.0f, 1.0f, 0.0f}, offset{0.0f, 0.0f, 3.0f};  // eye = target + offset
    float fov = 40.0f;
    void from(const Camera& c) {
        target = c.target, up = glm::normalize(c.up), offset = c.eye - c.target, fov = c.fov_degrees;
    }
    // Left drag: about the up axis, and up or down (short of the poles).
    void turn(float dx_degrees, float dy_degrees) {
        offset = glm::angleAxis(glm::radians(-dx_degrees), up) * offset;
        const glm::vec3 right = glm::normalize(glm::cross(-offset, up));
        const glm::vec3 turned = glm::angleAxis(glm::radians(-dy_degrees), right) * offset;
        if (std::abs(glm::dot(glm::normalize(turned), up)) < 0.995f) offset = turned;
    }
    // Right or middle drag: target and eye together, in the view's plane, by pixels of a view `h` high.
    void pan(float dx, float dy, float h) {
        const glm::vec3 f = glm::normalize(-offset), r = glm::normalize(glm::cross(f, up)),
                        u = glm::cross(r, f);
        const float scale = 2.0f * glm::length(offset) * std::tan(glm::radians(0.5f * fov)) / h;
        target += scale * (-dx * r + dy * u);
    }
    void zoom(float steps) { offset *= std::pow(0.9f, steps); }
    Camera camera(int w, int h) const { return Camera::look_at(target + offset, target, up, fov, w, h); }
};

struct Timings {
    double pose = 0.0, sort = 0.0, shadows = 0.0, render = 0.0, frame = 0.0;
};

}  // namespace

int run_view(const SceneDescription& start, const ViewFlags& flags) {
    if (flags.backend != "cpu" && flags.backend != "gl" && flags.backend != "auto")
        throw Error("--backend", "expected auto, cpu or gl, got '" + flags.backend + "'");
    if (flags.frames < 0 || flags.frames > 1000000) throw Error("--frames", "must be in [0, 1000000]");
    if (!flags.screenshot.empty()) check_output(flags.screenshot, {".png", ".exr", ".jpg", ".jpeg"});
    if (!(std::abs(flags.spin) <= 360.0f)) throw Error("--spin", "must be in [-360, 360] degrees a frame");
    if (flags.move_scale < 1 || flags.move_scale > 8) throw Error("--move-scale", "must be in [1, 8]");
    glfwSetErrorCallback(on_glfw_error);
    if (!glfwInit())
        throw Error("view", "no window can be opened (" + g_glfw_error +
                                "); on a machine without a display, run it under xvfb-run");
    struct Glfw {
        ~Glfw() { glfwTerminate(); }
    } glfw;
    SceneDescription description = start;
    Scene sc = build_scene(description, terminal_progress());
    end_progress();
    print_notes(sc, false, false);
    glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 4);
    glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 5);
    glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
    glfwWindowHint(GLFW_OPENGL_FORWARD_COMPAT, GLFW_TRUE);
    GLFWwindow* window = glfwCreateWindow(sc.camera.width, sc.camera.height, "meso view", nullptr, nullptr);
    if (!window) throw Error("view", "no OpenGL 4.5 window (" + g_glfw_error + ")");
    glfwMakeContextCurrent(window);
    glfwSwapInterval(flags.frames > 0 ? 0 : 1);
    IMGUI_CHECKVERSION();
    ImGui::CreateContext();
    ImGui::GetIO().IniFilename = nullptr;  // (no imgui.ini left in the user's folder)
    ImGui_ImplGlfw_InitForOpenGL(window, true);
    ImGui_ImplOpenGL3_Init("#version 450 core");
    struct Gui {
        GLFWwindow* w;
        ~Gui() {
            ImGui_ImplOpenGL3_Shutdown();
            ImGui_ImplGlfw_Shutdown();
            ImGui::DestroyContext();
            glfwDestroyWindow(w);
        }
    } gui{window};

    // auto: the GL renderer on a GPU's driver; on a software rasteriser (Mesa's llvmpipe or softpipe),
    // where the CPU renderer is 10-50x faster (docs/benchmarks.md), the CPU renderer.
    std::string backend = flags.backend;
    if (backend == "auto") {
        const std::string gl = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
        const bool software = gl.find("llvmpipe") != std::string::npos ||
                              gl.find("softpipe") != std::string::npos ||
                              gl.find("SwiftShader") != std::string::npos;
        backend = software ? "cpu" : "gl";
        if (software)
            std::printf(
                "meso: view: OpenGL here is %s (software): the CPU renderer draws (--backend gl to use "
                "it anyway)\n",
                gl.c_str());
    }
    auto make_renderer = [&]() -> std::unique_ptr<Renderer> {
        return backend == "gl" ? make_gl_renderer(true) : make_cpu_renderer();
    };
    std::unique_ptr<Renderer> renderer = make_renderer();
    std::string status;  // the last error a change of the panel's met, shown in it

    Orbit orbit;
    orbit.from(sc.camera);
    const Orbit home = orbit;
    RenderSettings settings = sc.settings;
    // The first light's direction as azimuth and elevation about the scene's up (y).
    // (a point light's from the target, where the panel puts it back at 3 times the eye's distance)
    glm::vec3 l0 = settings.lights.empty() ? glm::vec3(0.37f, 0.74f, 0.56f) : settings.lights[0].vector;
    if (!settings.lights.empty() && settings.lights[0].type == Light::Type::Point) l0 -= orbit.target;
    float light_az = glm::degrees(std::atan2(l0.x, l0.z)),
          light_el = glm::degrees(std::asin(std::clamp(glm::normalize(l0).y, -1.0f, 1.0f)));
    bool directional = settings.lights.empty() || settings.lights[0].type == Light::Type::Directional;
    bool light_moved = false;
    float thickness = sc.shell_options.thickness;
    glm::vec2 tiling = sc.tiling;
    char texture[512];
    std::snprintf(texture, sizeof texture, "%s", description.texture.c_str());
    int sort = int(description.sort), shadows = int(settings.shadows.mode), filter = int(description.filter);
    const bool animated = sc.animated();
    const float duration = sc.duration() > 0.0f ? sc.duration() : 4.0f;
    bool playing = animated && flags.frames == 0;
    float time = sc.time;

    VisibilitySorter sorter;
    ShadowCache shadow_cache;  // (the maps made again only when the scene or the light changes)
    Framebuffer fb;
    GLuint shown = 0;
    glCreateTextures(GL_TEXTURE_2D, 1, &shown);
    int shown_w = 0, shown_h = 0;
    std::vector<uint8_t> bytes;
    Timings t;
    std::deque<double> recent;  // frame times for the fps
    int frame = 0, shots = 0;
    int drawn = 0;          // frames whose scene was drawn (--frames counts every one, drawn or idle)
    double drawn_ms = 0.0;  // the last drawn frame's time
    double last_x = 0.0, last_y = 0.0;
    std::map<int, bool> keys_down;
    Framebuffer window_shot;  // with --window: the last frame's window
    // While the view moves the frame is drawn at 1/move_scale of the window's size (shown stretched),
    // so that looking around stays interactive; once it stops, at the whole size.
    int move_scale = flags.move_scale;
    bool panel_held = false;  // a widget of the panel held (a slider dragged) in the frame before
    // Frames since the last input (a key or button down, the wheel, typing, a resize, playing, --spin):
    // the scene is drawn again until a few frames after it (the panel applies a change after the frame
    // it is made in), then not until the next, and the loop waits for events instead of spinning.
    int quiet = 0;
    constexpr int kQuietFrames = 3;
    int frame_w = 0, frame_h = 0;  // the window size the last frame was drawn for (fb may be smaller)
    // The frame at w x h: pose, settings from the panel, render.
    auto draw = [&](int w, int h) {
        try {
            t.pose = animated ? pose_scene(sc, time) : 0.0;
            sc.camera = orbit.camera(std::max(w, 16), std::max(h, 16));
            if (light_moved && !settings.lights.empty()) {
                const float az = glm::radians(light_az), el = glm::radians(light_el);
                const glm::vec3 dir(std::cos(el) * std::sin(az), std::sin(el), std::cos(el) * std::cos(az));
                settings.lights[0] =
                    make_light(directional ? Light::Type::Directional : Light::Type::Point,
                               directional ? dir : orbit.target + 3.0f * glm::length(orbit.offset) * dir,
                               settings.lights[0].colour);
            }
            settings.shadows.mode = ShadowMode(shadows);
            sc.description.sort = SortMethod(sort);
            const FrameResult r = render_frame(sc, settings, sorter, *renderer, fb, &shadow_cache);
            t.sort = r.sort_ms, t.shadows = r.shadow_ms, t.render = r.stats.ms;
            if (r.order && r.order->stats.cycles)
                status = strf("%zu visibility cycles", r.order->stats.cycles);
        } catch (const Error& e) {
            status = e.what();
        }
    };
    auto save = [&](const std::string& path) {
        // (a frame drawn smaller while the view moved is drawn again at the whole size first)
        if (!(flags.window && window_shot.width > 0) && frame_w > 0 &&
            (fb.width != std::max(frame_w, 16) || fb.height != std::max(frame_h, 16)))
            draw(frame_w, frame_h);
        const Framebuffer& image = flags.window && window_shot.width > 0 ? window_shot : fb;
        write_image(image, path);
        std::printf("meso: view: %dx%d%s -> %s\n", image.width, image.height,
                    &image == &window_shot ? " (the window)" : "", path.c_str());
    };
    // Rebuilds the scene from the description (texture, tiling, filter), keeping the view.
    auto rebuild = [&]() {
        try {
            Scene next = build_scene(description);
            sc = std::move(next);
            thickness = sc.shell_options.thickness;
            status.clear();
        } catch (const Error& e) {
            status = e.what();
        }
    };

    while (!glfwWindowShouldClose(window)) {
        const auto t_frame = Clock::now();
        glfwPollEvents();
        ImGuiIO& io = ImGui::GetIO();
        double mx, my;
        glfwGetCursorPos(window, &mx, &my);
        int win_w, win_h;
        glfwGetFramebufferSize(window, &win_w, &win_h);
        bool moving = panel_held || flags.spin != 0.0f;
        if (!io.WantCaptureMouse) {
            const float dx = float(mx - last_x), dy = float(my - last_y);
            const bool shift = glfwGetKey(window, GLFW_KEY_LEFT_SHIFT) == GLFW_PRESS;
            if (glfwGetMouseButton(window, GLFW_MOUSE_BUTTON_LEFT) == GLFW_PRESS && !shift)
                orbit.turn(0.4f * dx, 0.4f * dy), moving = true;
            else if (glfwGetMouseButton(window, GLFW_MOUSE_BUTTON_RIGHT) == GLFW_PRESS ||
                     glfwGetMouseButton(window, GLFW_MOUSE_BUTTON_MIDDLE) == GLFW_PRESS ||
                     (shift && glfwGetMouseButton(window, GLFW_MOUSE_BUTTON_LEFT) == GLFW_PRESS))
                orbit.pan(dx, dy, float(std::max(win_h, 1))), moving = true;
            if (io.MouseWheel != 0.0f) orbit.zoom(io.MouseWheel), moving = true;
        }
        last_x = mx, last_y = my;
        // Keys, on the press (Dear ImGui 1.86's key enum has no letters: GLFW's, edge-detected).
        auto pressed = [&](int key) {
            const bool down = glfwGetKey(window, key) == GLFW_PRESS, was = keys_down[key];
            keys_down[key] = down;
            return down && !was;
        };
        if (!io.WantCaptureKeyboard) {
            if (pressed(GLFW_KEY_R)) orbit = home;
            if (pressed(GLFW_KEY_SPACE) && animated) playing = !playing;
            if (pressed(GLFW_KEY_ESCAPE) || pressed(GLFW_KEY_Q)) glfwSetWindowShouldClose(window, GLFW_TRUE);
            if (pressed(GLFW_KEY_S))
                save(!flags.screenshot.empty() ? flags.screenshot : strf("meso-view-%03d.png", shots++));
        }
        orbit.turn(flags.spin, 0.0f);

        // The frame (only while something may have changed: see `quiet`).
        if (animated && playing) time = std::fmod(time + 1.0f / 24.0f, duration);
        bool input = moving || (animated && playing) || io.MouseWheel != 0.0f ||
                     !io.InputQueueCharacters.empty() || win_w != frame_w || win_h != frame_h;
        for (bool b : io.MouseDown) input = input || b;
        for (bool b : io.KeysDown) input = input || b;
        quiet = input ? 0 : quiet + 1;
        const bool redraw = quiet <= kQuietFrames;  // (scripted frames too: --frames shows the idle rule)
        if (redraw) {
            const int k = moving ? std::max(move_scale, 1) : 1;
            frame_w = win_w, frame_h = win_h;
            draw(win_w / k, win_h / k);
        }

        // Show it: the image as a texture behind the panel.
        glBindFramebuffer(GL_FRAMEBUFFER, 0);
        glViewport(0, 0, win_w, win_h);
        glDisable(GL_DEPTH_TEST);
        glDisable(GL_BLEND);
        glClearColor(0.12f, 0.12f, 0.13f, 1.0f);
        glClear(GL_COLOR_BUFFER_BIT);
        if (fb.width > 0 && redraw) {
            bytes.resize(size_t(fb.width) * size_t(fb.height) * 4);
            for (size_t i = 0; i < fb.pixels.size(); ++i) {
                const glm::vec4 p = fb.pixels[i];
                const glm::vec3 over = glm::vec3(p) + (1.0f - p.w) * glm::vec3(0.0144f);  // the grey, linear
                bytes[4 * i] = srgb8(over.x), bytes[4 * i + 1] = srgb8(over.y),
                          bytes[4 * i + 2] = srgb8(over.z);
                bytes[4 * i + 3] = 255;
            }
            if (fb.width != shown_w || fb.height != shown_h) {
                glDeleteTextures(1, &shown);
                glCreateTextures(GL_TEXTURE_2D, 1, &shown);
                glTextureStorage2D(shown, 1, GL_RGBA8, fb.width, fb.height);
                glTextureParameteri(shown, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
                glTextureParameteri(shown, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
                shown_w = fb.width, shown_h = fb.height;
            }
            glPixelStorei(GL_UNPACK_ALIGNMENT, 4);
            glTextureSubImage2D(shown, 0, 0, 0, fb.width, fb.height, GL_RGBA, GL_UNSIGNED_BYTE, bytes.data());
        }
        ImGui_ImplOpenGL3_NewFrame();
        ImGui_ImplGlfw_NewFrame();
        ImGui::NewFrame();
        int disp_w, disp_h;
        glfwGetWindowSize(window, &disp_w, &disp_h);
        if (shown)
            ImGui::GetBackgroundDrawList()->AddImage(ImTextureID(intptr_t(shown)), ImVec2(0, 0),
                                                     ImVec2(float(disp_w), float(disp_h)));
        ImGui::SetNextWindowPos(ImVec2(8, 8), ImGuiCond_FirstUseEver);
        ImGui::SetNextWindowBgAlpha(0.8f);
        ImGui::Begin("meso", nullptr, ImGuiWindowFlags_AlwaysAutoResize);
        if (redraw) recent.push_back(t.frame);  // (the frames drawn: an idle window's fps stays the last)
        if (recent.size() > 30) recent.pop_front();
        double sum = 0.0;
        for (double v : recent) sum += v;
        ImGui::Text("%.1f fps  (%s)", sum > 0.0 ? 1000.0 * double(recent.size()) / sum : 0.0,
                    renderer->name());
        ImGui::Text("shell %.1f  sort %.1f  shadows %.1f  render %.1f ms", t.pose, t.sort, t.shadows,
                    t.render);
        ImGui::Text("%zu tets, %dx%d", sc.shell.tet_count(), fb.width, fb.height);
        if (!status.empty()) ImGui::TextWrapped("%s", status.c_str());
        ImGui::Separator();
        const char* backends[] = {"cpu", "gl"};
        int b = backend == "gl" ? 1 : 0;
        if (ImGui::Combo("backend", &b, backends, 2)) {
            const std::string was = backend;
            backend = backends[b];
            try {
                renderer = make_renderer();
                status.clear();
            } catch (const Error& e) {
                status = e.what(), backend = was;
            }
        }
        ImGui::SliderInt("samples", &settings.samples, 1, 64);
        ImGui::SliderInt("size moving", &move_scale, 1, 8, "1/%d");
        // The density's ceiling (0: N on every segment), never below the scene's floor.
        if (ImGui::SliderFloat("at most a voxel", &settings.max_samples_per_voxel, 0.0f, 8.0f, "%.2f") &&
            settings.max_samples_per_voxel > 0.0f)
            settings.max_samples_per_voxel =
                std::max(settings.max_samples_per_voxel, settings.min_samples_per_voxel);
        // Fewer samples where little of the pixel is left to see (0: N everywhere; the CPU renderer's,
        // which the OpenGL renderer's blending cannot do).
        if (backend == "cpu")
            ImGui::SliderFloat("fewer below T", &settings.fewer_samples_below, 0.0f, 1.0f, "%.2f");
        if (!settings.lights.empty()) {  // (the first light; untouched, it stays as the scene has it)
            light_moved |= ImGui::SliderFloat("light azimuth", &light_az, -180.0f, 180.0f);
            light_moved |= ImGui::SliderFloat("light elevation", &light_el, -89.0f, 89.0f);
            light_moved |= ImGui::Checkbox("directional light", &directional);
        }
        if (ImGui::SliderFloat("thickness", &thickness, 0.001f, 4.0f * sc.rest_thickness + 1e-3f, "%.4f")) {
            sc.shell_options.thickness = sc.rest_thickness = thickness;
            try {
                update_scene_geometry(sc);
                status.clear();
            } catch (const Error& e) {
                status = e.what();
            }
        }
        ImGui::InputText("texture", texture, sizeof texture);
        ImGui::InputFloat2("tiling", &tiling.x);
        const char* filters[] = {"paper", "matched"};
        ImGui::Combo("mip filter", &filter, filters, 2);
        if (ImGui::Button("apply texture, tiling, filter")) {
            description.texture = texture;
            description.tiling = tiling;
            description.filter = MipFilter(filter);
            rebuild();
        }
        const char* sorts[] = {"sxmpvo", "mpvonc", "centroid"};
        ImGui::Combo("sort", &sort, sorts, 3);
        ImGui::Checkbox("opaque", &settings.opaque);
        ImGui::SameLine();
        ImGui::Checkbox("unlit", &settings.unlit);
        ImGui::SliderInt("mip level", &settings.mip_level, -1, std::max(sc.volume.level_count() - 1, 0),
                         settings.mip_level < 0 ? "by footprint" : "%d");
        ImGui::SliderFloat("lod bias", &settings.lod_bias, -2.0f, 2.0f, "%.2f levels");
        const char* modes[] = {"auto", "none", "depth", "transmittance"};
        ImGui::Combo("shadows", &shadows, modes, 4);
        if (animated) {
            ImGui::Checkbox("play", &playing);
            ImGui::SameLine();
            ImGui::SliderFloat("time", &time, 0.0f, duration, "%.2f s");
        }
        ImGui::TextDisabled("drag: orbit  shift/right drag: pan  wheel: zoom  R: reset  S: screenshot");
        panel_held =
            ImGui::IsAnyItemActive() && io.MouseDown[0];  // (a slider dragged, not a text field focused)
        ImGui::End();
        ImGui::Render();
        ImGui_ImplOpenGL3_RenderDrawData(ImGui::GetDrawData());
        if (flags.window && flags.frames > 0 && frame + 1 >= flags.frames) {
            // The whole window, panel and all (sRGB bytes back to linear for write_image).
            std::vector<uint8_t> px(size_t(win_w) * size_t(win_h) * 4);
            glPixelStorei(GL_PACK_ALIGNMENT, 4);
            glReadBuffer(GL_BACK);
            glReadPixels(0, 0, win_w, win_h, GL_RGBA, GL_UNSIGNED_BYTE, px.data());
            Framebuffer w;
            w.resize(win_w, win_h);
            for (int y = 0; y < win_h; ++y)
                for (int x = 0; x < win_w; ++x) {
                    const uint8_t* q = &px[(size_t(win_h - 1 - y) * size_t(win_w) + size_t(x)) * 4];
                    auto lin = [](uint8_t b) { return srgb_to_linear(float(b) / 255.0f); };
                    w.at(x, y) = glm::vec4(lin(q[0]), lin(q[1]), lin(q[2]), 1.0f);
                }
            window_shot = std::move(w);
        }
        glfwSwapBuffers(window);
        t.frame = ms_since(t_frame);
        if (redraw) ++drawn, drawn_ms = t.frame;
        if (!redraw && flags.frames == 0) glfwWaitEventsTimeout(0.1);  // (idle: no frame to draw)
        if (flags.frames > 0 && ++frame >= flags.frames) {
            const int last_w = fb.width, last_h = fb.height;  // (the screenshot may draw it again)
            if (!flags.screenshot.empty()) save(flags.screenshot);
            std::printf("meso: view: %d frames, %d drawn (%s), last drawn %.1f ms (render %.1f ms, %dx%d)\n",
                        frame, drawn, renderer->name(), drawn_ms, t.render, last_w, last_h);
            break;
        }
    }
    glDeleteTextures(1, &shown);
    renderer.reset();  // (its GL objects, while the context is current)
    return 0;
}

}  // namespace meso::app
