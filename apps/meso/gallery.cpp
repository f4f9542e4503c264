// meso gallery: every scene of scenes/ and a contact sheet of them all.
#include <algorithm>
#include <cstdio>
#include <filesystem>

#include "cli.h"
#include "meso/image.h"

namespace meso::app {

int run_gallery(const GalleryFlags& g) {
    namespace fs = std::filesystem;
    std::error_code ec;
    if (g.columns < 1 || g.columns > 64) throw Error("--columns", "must be in [1, 64]");
    fs::create_directories(g.dir, ec);
    if (!fs::is_directory(g.dir, ec)) throw Error(g.dir, "cannot create the directory");
    // The scenes: files, or every mesh with every texture (default options otherwise).
    struct Item {
        std::string file, mesh, texture, name;
    };
    std::vector<Item> items;
    if (!g.meshes.empty()) {
        const std::vector<std::string> textures =
            g.textures.empty() ? std::vector<std::string>{"fur"} : g.textures;
        for (const auto& m : g.meshes)
            for (const auto& t : textures) {
                check_texture_spec(t);  // before any mesh is loaded
                std::string name = fs::path(m).stem().string() + "-" + t.substr(0, t.find(':'));
                items.push_back({"", m, t, name});
            }
    } else {
        if (!g.textures.empty()) throw Error("--textures", "needs --meshes");
        for (const auto& f : g.scenes.empty() ? project_scenes("") : g.scenes)
            items.push_back({f, "", "", fs::path(f).stem().string()});
    }
    std::vector<Framebuffer> images;
    for (size_t f = 0; f < items.size(); ++f) {
        SceneDescription d;
        if (!items[f].file.empty()) {
            read_scene_file(items[f].file, d);
        } else {
            d.mesh = items[f].mesh, d.texture = items[f].texture;
        }
        d.view.width = g.width, d.view.height = g.height;
        const std::string& name = items[f].name;
        auto t0 = Clock::now();
        const Scene sc = build_scene(d, terminal_progress());
        end_progress();
        VisibilitySorter sorter;
        Framebuffer fb;
        render_frame(sc, sorter, *make_cpu_renderer(), fb);
        write_image(fb, (fs::path(g.dir) / (name + ".png")).string());
        std::printf("meso: gallery [%zu/%zu] %s (%.0f ms)\n", f + 1, items.size(), name.c_str(),
                    ms_since(t0));
        std::fflush(stdout);
        images.push_back(std::move(fb));
    }
    const int cols = std::min(g.columns, int(images.size())), rows = (int(images.size()) + cols - 1) / cols;
    Framebuffer sheet;
    sheet.resize(cols * g.width, rows * g.height);
    std::fill(sheet.pixels.begin(), sheet.pixels.end(), glm::vec4(0.03f, 0.03f, 0.04f, 1.0f));  // empty cells
    for (size_t i = 0; i < images.size(); ++i)
        for (int y = 0; y < g.height; ++y)
            for (int x = 0; x < g.width; ++x)
                sheet.at(int(i) % cols * g.width + x, int(i) / cols * g.height + y) = images[i].at(x, y);
    const std::string sheet_path = (fs::path(g.dir) / "contact-sheet.png").string();
    write_image(sheet, sheet_path);
    std::printf("meso: gallery: %zu scenes -> %s\n", images.size(), sheet_path.c_str());
    return 0;
}

}  // namespace meso::app
