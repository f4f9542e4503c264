// Large allocations on 2 MB pages for meso's programs (the CLI, the benchmarks): glibc's malloc asks
// the kernel for transparent huge pages on the memory it maps only when the tunable
// glibc.malloc.hugetlb=1 is set at start-up (glibc 2.35 and later), so a program calls this first thing
// in main and is executed again, once, with the tunable added. Why: a million-tet shell's build spent
// 38% of its time in the page faults of 4 kB pages (this machine's paravirtual MMU makes each fault
// dear): 1.6 s -> 1.0 s with 2 MB pages. Where anything is missing (not Linux or glibc, no
// /proc/self/exe, transparent huge pages off) or the environment says MESO_NO_HUGE_PAGES, it returns
// and the program runs as it is. Process policy, so it lives with the programs, not in the library (a
// program of the library's users sets GLIBC_TUNABLES itself where it wants the same).
#pragma once
#if defined(__linux__)
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#if defined(__GLIBC__)
#include <gnu/libc-version.h>
#endif
#endif

namespace meso::app {

inline void reexec_with_huge_pages([[maybe_unused]] char** argv) {
#if defined(__linux__) && defined(__GLIBC__)
    if (std::getenv("MESO_NO_HUGE_PAGES")) return;
    const char* old = std::getenv("GLIBC_TUNABLES");
    if (old && std::strstr(old, "glibc.malloc.hugetlb")) return;  // set already (or by our first run)
    int major = 0, minor = 0;
    if (std::sscanf(gnu_get_libc_version(), "%d.%d", &major, &minor) != 2 || major < 2 ||
        (major == 2 && minor < 35))
        return;
    std::ifstream thp("/sys/kernel/mm/transparent_hugepage/enabled");
    std::string modes;
    if (!std::getline(thp, modes) || modes.find("[never]") != std::string::npos) return;
    const std::string tunables =
        (old && *old ? std::string(old) + ":" : std::string()) + "glibc.malloc.hugetlb=1";
    const std::string saved = old ? old : "";
    if (setenv("GLIBC_TUNABLES", tunables.c_str(), 1) != 0) return;
    // By its own path, not /proc/self/exe's, so that the process keeps its name (ps, top).
    char path[4096];
    const ssize_t n = readlink("/proc/self/exe", path, sizeof path - 1);
    if (n > 0) {
        path[n] = '\0';
        execv(path, argv);
    }
    // The exec failed: carry on as we are, the environment as it was.
    if (old)
        setenv("GLIBC_TUNABLES", saved.c_str(), 1);
    else
        unsetenv("GLIBC_TUNABLES");
#endif
}

}  // namespace meso::app
