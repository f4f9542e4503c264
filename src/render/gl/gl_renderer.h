// The OpenGL 4.5 renderer's internals that tests reach (the public side is make_gl_renderer in
// meso/render.h).
#pragma once
#include <string>

#include "meso/render.h"

namespace meso::gl {

// The offset GL reports for block member `name` (a uniform block's or a storage buffer's) (as
// "frame.eye_ortho") in the first of the renderer's programs that reads it, -1 where none does. `renderer`
// must be make_gl_renderer's.
long reported_offset(Renderer& renderer, const std::string& name);

}  // namespace meso::gl
