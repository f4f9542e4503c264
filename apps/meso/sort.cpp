// meso sort: the visibility order of the scene's tets as JSON, and optionally the oracle's verdict.
#include <nlohmann/json.hpp>

#include <cstdio>

#include "cli.h"
#include "meso/atomic_file.h"

namespace meso::app {

int run_sort(const SceneDescription& description, bool check, const std::string& output, bool verbose) {
    check_output(output, {".json"});
    const Scene sc = build_scene(description, terminal_progress());
    print_notes(sc, false, verbose);
    const SortMethod method = sc.description.sort;
    VisibilitySorter sorter;
    const VisibilityOrder& vo = sorter.sort(sc.shell, sc.camera, method);
    std::printf("meso: %s\n", sort_summary(vo.stats, method).c_str());
    nlohmann::json j;
    const Camera& cam = sc.camera;
    j["camera"] = {{"eye", {cam.eye.x, cam.eye.y, cam.eye.z}},
                   {"target", {cam.target.x, cam.target.y, cam.target.z}},
                   {"up", {cam.up.x, cam.up.y, cam.up.z}},
                   {"fov", cam.fov_degrees}};
    if (cam.is_orthographic()) j["camera"]["ortho_height"] = cam.ortho_height;
    j["width"] = cam.width;
    j["height"] = cam.height;
    j["method"] = to_string(method);
    j["tets"] = sc.shell.tet_count();
    j["order"] = vo.back_to_front;
    j["order_direction"] = "back_to_front";
    j["stats"] = {{"mpvo_edges", vo.stats.mpvo_edges},
                  {"abuffer_fragments", vo.stats.abuffer_fragments},
                  {"abuffer_edges", vo.stats.abuffer_edges},
                  {"cycles", vo.stats.cycles},
                  {"cycle_tets", vo.stats.cycle_tets},
                  {"convex", vo.stats.convex},
                  {"ms", vo.stats.ms_total}};
    if (check) {
        auto t0 = Clock::now();
        OrderCheck oc = check_order(sc.shell, sc.camera, vo.back_to_front);
        std::printf("meso: check: %zu covered pixels, %zu violating, %zu with overlapping tets (%.0f ms)\n",
                    oc.covered_pixels, oc.violating_pixels, oc.overlap_pixels, ms_since(t0));
        nlohmann::json first = nlohmann::json::array();
        for (auto& p : oc.first_violations) first.push_back({p.x, p.y});
        nlohmann::json overlaps = nlohmann::json::array();
        for (auto& p : oc.first_overlaps)
            overlaps.push_back({{"pixel", {p.x, p.y}},
                                {"tets", {p.tets[0], p.tets[1]}},
                                {"triangles", {sc.shell.prism[p.tets[0]], sc.shell.prism[p.tets[1]]}}});
        j["check"] = {{"covered_pixels", oc.covered_pixels},
                      {"violating_pixels", oc.violating_pixels},
                      {"overlap_pixels", oc.overlap_pixels},
                      {"first_violations", first},
                      {"first_overlaps", overlaps}};
    }
    write_text_atomically(output, j.dump(1) + "\n");
    std::printf("meso: order of %zu tets -> %s\n", vo.back_to_front.size(), output.c_str());
    return 0;
}

}  // namespace meso::app
