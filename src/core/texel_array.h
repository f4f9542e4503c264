// Large texel arrays: filled after asking for 2 MB pages (Linux), for the volume and the CPU
// renderer's caches of it.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>
#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace meso {

// Fills v with n copies of value. A large texel array asks for 2 MB pages first (Linux, where
// transparent huge pages are on "madvise"): a trilinear cell reads 4 rows far apart in a level of
// hundreds of MB, and with 4 kB pages nearly every cell missed the TLB.
template <typename T>
inline void fill_texels(std::vector<T>& v, size_t n, const T& value) {
    v.clear();
#if defined(__linux__)
    constexpr size_t kHuge = size_t(2) << 20;
    if (n * sizeof(T) >= 2 * kHuge) {
        v.shrink_to_fit();
        v.reserve(n);  // allocated, not yet touched
        const uintptr_t begin = (reinterpret_cast<uintptr_t>(v.data()) + kHuge - 1) & ~(kHuge - 1);
        const uintptr_t end = (reinterpret_cast<uintptr_t>(v.data() + n)) & ~(kHuge - 1);
        if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);  // a hint
    }
#endif
    v.assign(n, value);
}

}  // namespace meso
