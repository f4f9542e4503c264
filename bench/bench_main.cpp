// Google Benchmark: SXMPVO on shells of 1k-1M tets at 512x512 (tets/s); the shell built, and updated for
// a deformed mesh, at 10k-1M tets; the CPU renderer on the default scene (samples/s, ms/frame) and on fur
// spheres of 10k-1M tets (segments/s: the render should be linear in the segments it marches). Not part
// of ctest. Run: ./build/bench/meso_bench (--benchmark_filter=Scale for the 10k-1M rows alone).
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdlib>
#include <map>
#include <memory>
#include <string>

#include "common/huge_pages.h"

#include "meso/camera.h"
#include "meso/mesh.h"
#include "meso/render.h"
#include "meso/scene.h"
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
// `fewer_samples_below`: 0 for the paper's N everywhere.
void render_fur(benchmark::State& state, const TriangleMesh& mesh,
                float fewer_samples_below = RenderSettings{}.fewer_samples_below) {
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
    st.fewer_samples_below = fewer_samples_below;
    auto renderer = make_cpu_renderer();
    Framebuffer fb;
    // One frame first, untimed: the renderer's caches of the texture and its per-tet arrays are made
    // on first use (some 600 ms at a million tets, most of it the kernel zeroing fresh pages), which a
    // frame of a running viewer or animation does not pay, and which a single timed iteration (all a
    // million tets get) would count as the frame's.
    renderer->render({s, v, cam, order, st}, fb);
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
// The same with N samples on every segment, as the paper takes them (no fewer where the pixel's
// transmittance is low): the baseline of the default's ratio, in the same run.
void BM_RenderDefaultScenePaperN(benchmark::State& state) {
    render_fur(state, make_uv_sphere(1.0f, 96, 48), 0.0f);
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

// A scene of scenes/ (the benchmark runs from the repository's root, or MESO_SCENES names the folder).
Scene bench_scene(const std::string& name) {
    const char* dir = std::getenv("MESO_SCENES");
    SceneDescription d;
    read_scene_file(std::string(dir ? dir : "scenes") + "/" + name, d);
    return build_scene(d);
}

// Frames of a scene at its own size (512x512), its lights' maps in `mode` (None: the plain frame). Each
// iteration is the frame render_frame draws, maps included; the maps' share is a counter.
void scene_frames(benchmark::State& state, const std::string& name, ShadowMode mode, bool deform) {
    static std::map<std::string, Scene> built;  // (a scene's texture takes longer than its frames)
    if (!built.count(name)) try {
            built[name] = bench_scene(name);
        } catch (const std::exception& e) {
            state.SkipWithError(e.what());
            return;
        }
    Scene& sc = built[name];
    RenderSettings st = sc.settings;
    st.shadows.mode = mode;
    VisibilitySorter sorter;
    auto renderer = make_cpu_renderer();
    Framebuffer fb;
    render_frame(sc, st, sorter, *renderer, fb);  // the renderer's caches of the texture, once
    double map_ms = 0.0, pose_ms = 0.0;
    int frame = 0;
    for (auto _ : state) {
        if (deform) pose_ms += pose_scene(sc, float(frame++ % 48) / 24.0f);  // the animation at 24 fps
        map_ms += render_frame(sc, st, sorter, *renderer, fb).shadow_ms;
    }
    const double n = double(std::max<benchmark::IterationCount>(state.iterations(), 1));
    state.counters["map_ms"] = map_ms / n;
    if (deform) state.counters["pose_ms"] = pose_ms / n;
}

void BM_TubeFrame(benchmark::State& state, ShadowMode mode) {
    scene_frames(state, "table1-tube-rocks.json", mode, false);
}
// Issue 11's deforming frame: the wave posed (shell updated), sorted where needed, its map and the render.
void BM_TubeWaveFrame(benchmark::State& state, ShadowMode mode) {
    scene_frames(state, "anim-tube-wave.json", mode, true);
}
// The deforming tube posed at `time`, and its depth maps by one renderer (whose texture caches the
// first makes).
struct TubeWaveMaps {
    Scene sc = bench_scene("anim-tube-wave.json");
    RenderSettings st;
    VisibilitySorter sorter;
    std::unique_ptr<Renderer> renderer = make_cpu_renderer();
    explicit TubeWaveMaps(float time) {
        pose_scene(sc, time);
        st = sc.settings;
        st.shadows.mode = ShadowMode::Depth;
    }
    std::vector<ShadowMap> render() {
        return render_shadow_maps({sc.shell, sc.volume, sc.camera, {}, st, {}, sc.objects, {}}, 512,
                                  *renderer, sorter);
    }
};
// The map alone, the deforming tube posed once.
void BM_TubeWaveMap(benchmark::State& state) {
    TubeWaveMaps t(0.25f);
    t.render();
    for (auto _ : state) benchmark::DoNotOptimize(t.render().size());
}
// The look-up alone: ShadowMap::visibility at 64k points of the tube's base (a surface's 3x3 filter)
// and of its shell (a medium's bilinear one).
void BM_ShadowLookup(benchmark::State& state, bool surface) {
    TubeWaveMaps t(0.0f);
    const std::vector<ShadowMap> maps = t.render();
    const Scene& sc = t.sc;
    const glm::vec3 to_light = glm::normalize(sc.settings.lights[0].vector);
    std::vector<glm::vec3> ps, ns;
    for (size_t k = 0; k < 65536; ++k) {  // 16 points on each base triangle in turn (a frame's coherence)
        const auto& tri = sc.shell.base_triangles[(k / 16) % sc.shell.base_triangles.size()];
        const float u = float((k * 40503u) % 1000) / 1000.0f,
                    v = (1.0f - u) * float((k * 9973u) % 1000) / 1000.0f;
        const float h = surface ? 0.0f : 0.5f * sc.shell_options.thickness;
        const glm::vec3 n = sc.shell.normals[tri[0]];
        ps.push_back((1 - u - v) * sc.shell.vertices[tri[0]] + u * sc.shell.vertices[tri[1]] +
                     v * sc.shell.vertices[tri[2]] + h * n);
        ns.push_back(surface ? n : glm::vec3(0.0f));
    }
    for (auto _ : state) {
        float sum = 0.0f;
        for (size_t k = 0; k < ps.size(); ++k) sum += maps[0].visibility(ps[k], ns[k], to_light, surface);
        benchmark::DoNotOptimize(sum);
    }
    state.counters["lookups/s"] =
        benchmark::Counter(double(ps.size()), benchmark::Counter::kIsIterationInvariantRate);
}
void BM_PlaneTreesFrame(benchmark::State& state, ShadowMode mode) {
    scene_frames(state, "table1-plane-trees.json", mode, false);
}

}  // namespace

BENCHMARK_CAPTURE(BM_TubeFrame, plain, ShadowMode::None)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_TubeFrame, depth, ShadowMode::Depth)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_TubeWaveFrame, plain, ShadowMode::None)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_TubeWaveFrame, depth, ShadowMode::Depth)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_TubeWaveMap)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_ShadowLookup, surface, true)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_ShadowLookup, medium, false)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_PlaneTreesFrame, plain, ShadowMode::None)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_PlaneTreesFrame, transmittance, ShadowMode::Transmittance)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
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
BENCHMARK(BM_RenderDefaultScenePaperN)->Unit(benchmark::kMillisecond)->UseRealTime();

int main(int argc, char** argv) {
    meso::app::reexec_with_huge_pages(argv);
    benchmark::Initialize(&argc, argv);
    if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
    benchmark::RunSpecifiedBenchmarks();
    benchmark::Shutdown();
    return 0;
}
