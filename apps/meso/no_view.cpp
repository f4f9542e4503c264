// meso view in a build without GLFW, Dear ImGui or OpenGL: a clear error.
#include "cli.h"

namespace meso::app {
int run_view(const SceneDescription&, const ViewFlags&) {
    throw Error("view",
                "this meso was built without the viewer (needs libglfw3-dev, libimgui-dev, libepoxy-dev)");
}
}  // namespace meso::app
