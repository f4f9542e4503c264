// Google Benchmark: SXMPVO on shells of 1k-100k tets at 512x512 (tets/s), and the CPU renderer on the
// default scene (samples/s, ms/frame). Not part of ctest. Run: ./build/meso_bench
#include <benchmark/benchmark.h>

#include <cmath>

#include "meso/camera.h"
#include "meso/mesh.h"
#include "meso/render.h"
#include "meso/shell.h"
#include "meso/visibility.h"
#include "meso/volume.h"

using namespace meso;

namespace {

// A uv sphere with about `tets` tets (3 per triangle, 2 * segments^2 / 2 triangles).
Shell sphere_shell(int tets) {
    int segments = std::max(4, int(std::lround(std::sqrt(double(tets) / 3.0))));
    ShellOptions o;
    o.thickness = 0.05f;
    o.tiling = {8, 4};
    return build_shell(make_uv_sphere(1.0f, segments, segments / 2), o);
}

const Camera& bench_camera() {
    static Camera cam = frame_sphere({0, 0, 0}, 1.05f, 40.0f, 512, 512);
    return cam;
}

void BM_Sort(benchmark::State& state, SortMethod method) {
    Shell s = sphere_shell(int(state.range(0)));
    VisibilitySorter sorter;
    for (auto _ : state)
        benchmark::DoNotOptimize(sorter.sort(s, bench_camera(), method).back_to_front.data());
    state.counters["tets"] = double(s.tet_count());
    state.counters["tets/s"] =
        benchmark::Counter(double(s.tet_count()), benchmark::Counter::kIsIterationInvariantRate);
}

void BM_RenderDefaultScene(benchmark::State& state) {
    // The scene `meso render` draws with no arguments.
    ShellOptions o;
    o.thickness = 0.12f;
    o.tiling = {12, 6};
    TriangleMesh mesh = make_uv_sphere(1.0f, 96, 48);
    Shell s = build_shell(mesh, o);
    TextureContext ctx;
    ctx.thickness = o.thickness;
    Volume v = make_texture("fur", ctx);
    Camera cam = frame_sphere({0, 0, 0}, 1.0f + o.thickness, 40.0f, 512, 512);
    VisibilitySorter sorter;
    const auto& order = sorter.sort(s, cam, SortMethod::Sxmpvo).back_to_front;
    RenderSettings st;
    st.unit_length = o.thickness / float(v.base().nz);
    st.lights = {Light{}};
    auto renderer = make_cpu_renderer();
    Framebuffer fb;
    uint64_t samples = 0;
    for (auto _ : state) samples += renderer->render({s, v, cam, order, st}, fb).samples;
    state.counters["samples/s"] = benchmark::Counter(double(samples), benchmark::Counter::kIsRate);
    state.counters["ms/frame"] = benchmark::Counter(
        double(state.iterations()) * 1e-3, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

}  // namespace

BENCHMARK_CAPTURE(BM_Sort, sxmpvo, SortMethod::Sxmpvo)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Sort, mpvonc, SortMethod::Mpvonc)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Sort, centroid, SortMethod::Centroid)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RenderDefaultScene)->Unit(benchmark::kMillisecond)->UseRealTime();

BENCHMARK_MAIN();
