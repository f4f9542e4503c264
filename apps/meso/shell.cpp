// meso shell: the scene's tets as a VTK UnstructuredGrid, for ParaView.
#include <cstdio>

#include "cli.h"
#include "meso/vtu.h"

namespace meso::app {

int run_shell(const SceneDescription& description, const std::string& output, bool verbose) {
    check_output(output, {".vtu"});
    const Scene sc = build_scene(description, terminal_progress());
    print_notes(sc, false, verbose);
    ShellCheck c = check_shell(sc.shell);
    write_vtu(sc.shell, output);
    std::printf(
        "meso: shell: %zu interior faces, %zu boundary faces, %zu non-manifold, %zu degenerate triangles "
        "dropped, max map error %.2g -> %s\n",
        c.interior_faces, c.boundary_faces, sc.shell.stats.nonmanifold_faces,
        sc.shell.stats.degenerate_dropped, c.max_map_error, output.c_str());
    return 0;
}

}  // namespace meso::app
