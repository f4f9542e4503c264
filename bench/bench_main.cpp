// Google Benchmark: SXMPVO on shells of 1k-1M tets at 512x512 (tets/s); the shell built, and updated for
// a deformed mesh, at 10k-1M tets; the CPU renderer on the default scene (samples/s, ms/frame) and on fur
// spheres of 10k-1M tets (segments/s: the render should be linear in the segments it marches). Not part
// of ctest. Run: ./build/bench/meso_bench (--benchmark_filter=Scale for the 10k-1M rows alone).
#include <benchmark/benchmark.h>

#include <cmath>

#include "common/huge_pages.h"

#include "meso/camera.h"
#include "meso/mesh.h"
#include "meso/render.h"
#include "meso/shell.h"
#include "meso/visibility.h"
#include "meso/volume.h"

using namespace meso;

namespace {

// A uv sphere mesh of about `tets` shell tets (3 per triangle, 2 * segments^2 / 2 triangles).
TriangleMesh sphere_mesh(int tets) {
    const int segments = std::max(4, int(std::lround(std::sqrt(double(tets) / 3.0))));
    return make_uv_sphere(1.0f, segments, segments / 2);
}
// Its shell for the sort benchmarks.
Shell sphere_shell(int tets) {
    ShellOptions o;
    o.thickness = 0.05f;
    o.tiling = {8, 4};
    return build_shell(sphere_mesh(tets), o);
}
// The default scene's fur sphere's thickness and tiling.
ShellOptions fur_options() {
    ShellOptions o;
    o.thickness = 0.12f;
    o.tiling = {12, 6};
    return o;
}

// Frames of fur on `mesh` at 512x512, N = 10, no shadows, as `meso render` draws its default scene:
// ms/frame, samples/s and segments/s (the render should be linear in the segments it marches).
void render_fur(benchmark::State& state, const TriangleMesh& mesh) {
    const ShellOptions o = fur_options();
    const Shell s = build_shell(mesh, o);
    TextureContext ctx;
    ctx.thickness = o.thickness;
    const Volume v = make_texture("fur", ctx);
    const Camera cam = frame_sphere({0, 0, 0}, 1.0f + o.thickness, 40.0f, 512, 512);
    VisibilitySorter sorter;
    const auto order = sorter.sort(s, cam, SortMethod::Sxmpvo).back_to_front;
    RenderSettings st;
    st.unit_length = o.thickness / float(v.base().nz);
    st.lights = {Light{}};
    auto renderer = make_cpu_renderer();
    Framebuffer fb;
    uint64_t segments = 0, samples = 0;
    for (auto _ : state) {
        const RenderStats r = renderer->render({s, v, cam, order, st}, fb);
        segments += r.segments, samples += r.samples;
    }
    state.counters["tets"] = double(s.tet_count());
    state.counters["segments/s"] = benchmark::Counter(double(segments), benchmark::Counter::kIsRate);
    state.counters["samples/s"] = benchmark::Counter(double(samples), benchmark::Counter::kIsRate);
    state.counters["ms/frame"] = benchmark::Counter(
        double(state.iterations()) * 1e-3, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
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
    render_fur(state, make_uv_sphere(1.0f, 96, 48));  // the scene `meso render` draws with no arguments
}

void BM_ScaleBuildShell(benchmark::State& state) {
    const TriangleMesh mesh = sphere_mesh(int(state.range(0)));
    size_t tets = 0;
    for (auto _ : state) tets = build_shell(mesh, fur_options()).tet_count();
    state.counters["tets"] = double(tets);
}

void BM_ScaleUpdateShell(benchmark::State& state) {
    // A breathing sphere: the same topology, every vertex moved.
    const TriangleMesh mesh = sphere_mesh(int(state.range(0)));
    Shell s = build_shell(mesh, fur_options());
    std::vector<glm::vec3> moved = mesh.positions;
    int k = 0;
    for (auto _ : state) {
        const float scale = 1.0f + 0.01f * float(++k % 2);
        for (size_t v = 0; v < moved.size(); ++v) moved[v] = mesh.positions[v] * scale;
        update_shell_geometry(s, moved, fur_options());
    }
    state.counters["tets"] = double(s.tet_count());
}

void BM_ScaleRender(benchmark::State& state) {
    render_fur(state, sphere_mesh(int(state.range(0))));
}

}  // namespace

BENCHMARK_CAPTURE(BM_Sort, sxmpvo, SortMethod::Sxmpvo)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(100000)
    ->Arg(1000000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ScaleBuildShell)->Arg(10000)->Arg(100000)->Arg(1000000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ScaleUpdateShell)->Arg(10000)->Arg(100000)->Arg(1000000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ScaleRender)
    ->Arg(10000)
    ->Arg(100000)
    ->Arg(1000000)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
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

int main(int argc, char** argv) {
    meso::app::reexec_with_huge_pages(argv);
    benchmark::Initialize(&argc, argv);
    if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
    benchmark::RunSpecifiedBenchmarks();
    benchmark::Shutdown();
    return 0;
}
