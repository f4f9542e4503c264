// make_gl_renderer in a build without OpenGL (MESO_GL=OFF): a clear error, not a missing symbol.
#include "meso/error.h"
#include "meso/render.h"

namespace meso {
std::unique_ptr<Renderer> make_gl_renderer(bool) {
    throw Error("gl", "this meso was built without OpenGL (cmake -DMESO_GL=ON, with libepoxy-dev)");
}
}  // namespace meso
