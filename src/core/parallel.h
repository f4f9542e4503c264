// The one parallel loop of meso (oneTBB underneath). Stage code never creates threads itself. Work is
// split by index so that results never depend on the thread count.
#pragma once
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cstddef>

namespace meso {

template <typename F>
void parallel_for(size_t count, F&& body, size_t grain = 1) {
    tbb::parallel_for(tbb::blocked_range<size_t>(0, count, grain), [&](const tbb::blocked_range<size_t>& r) {
        for (size_t i = r.begin(); i != r.end(); ++i) body(i);
    });
}

}  // namespace meso
