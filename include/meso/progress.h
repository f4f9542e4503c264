// Progress of long work, reported to the caller (the library prints nothing): the command draws it on
// a terminal, a viewer in its panel.
#pragma once
#include <functional>
#include <string>

namespace meso {

// stage: what is being done ("loading mesh.glb", "fitting the shell"); fraction in [0, 1], or < 0
// where the end is not known (the count of rounds so far is then in `detail`).
using Progress = std::function<void(const std::string& stage, float fraction, const std::string& detail)>;

}  // namespace meso
