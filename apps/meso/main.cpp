// The `meso` command: its options (CLI11) and the dispatch to one run_* per subcommand (a file each).
// All errors end here as one line on stderr, "meso: <input>: <problem>", and a non-zero exit.
#include <tbb/global_control.h>
#include <CLI/CLI.hpp>

#include <cstdio>
#include <memory>
#include <tuple>

#include "cli.h"
#include "common/huge_pages.h"

namespace {

using namespace meso;
using namespace meso::app;

std::string names(const std::vector<std::string>& list) {
    std::string out;
    for (const auto& n : list) out += (out.empty() ? "" : ", ") + n;
    return out;
}

void add_view_options(CLI::App* app, SceneFlags& o) {
    app->add_option("--texture", o.texture,
                    "3D texture generator spec NAME[:key=value...]; generators: " +
                        names(texture_generator_names()) + " (their keys: meso textures)")
        ->capture_default_str();
    app->add_option("--unit-length", o.unit_length,
                    "L0: object length that level-0 texel alpha refers to (default: thickness / texture "
                    "depth)");
    app->add_option("--width", o.width, "Image width in pixels")->capture_default_str();
    app->add_option("--height", o.height, "Image height in pixels")->capture_default_str();
    app->add_option("--eye", o.eye, "Camera position X,Y,Z (default: frames the mesh)");
    app->add_option("--target", o.target, "Point looked at X,Y,Z (default: the mesh's centre)");
    app->add_option(
        "--orbit", o.orbit,
        "Camera around the target instead of --eye: AZ,EL[,DIST] in degrees (azimuth about the up "
        "axis, 0 towards +z, 90 towards +x; elevation above the horizon) and mesh units (default: "
        "the framing's distance)");
    app->add_option("--up", o.up, "Up vector X,Y,Z")->capture_default_str();
    app->add_option("--fov", o.fov, "Vertical field of view, degrees")->capture_default_str();
    app->add_flag("--ortho", o.ortho,
                  "Orthographic camera: parallel rays along the view direction (a directional light's view)");
    app->add_option(
        "--ortho-height", o.ortho_height,
        "Height of the orthographic view in mesh units (default: fits the mesh); implies --ortho");
}

// The options of a scene; with_view: the texture's and the camera's too (not for the shell, which
// depends on neither).
void add_scene_options(CLI::App* app, SceneFlags& o, int& threads, bool& verbose, bool with_view = true) {
    app->add_option("scene", o.scene_file,
                    "Scene file (.json, docs/scene-format.md); options given on the command line override "
                    "its values");
    app->add_option(
           "--mesh", o.mesh,
           "Base mesh: a generator spec (" + names(mesh_generator_names()) +
               "; e.g. sphere:segments=64; their keys: meso meshes) or a mesh file (OBJ, PLY, STL, glTF/GLB, "
               "Collada, ...: meso meshes --formats)")
        ->capture_default_str();
    app->add_option("--thickness", o.thickness,
                    "Shell height along the vertex normals, in mesh units "
                    "(default: 0.2 of the tile size where uv is in mesh units, else 5% of the mesh's "
                    "bounding radius, 12% for the default fur sphere; fitted where the shell would fold as "
                    "with --fit-thickness)");
    app->add_option("--tiling", o.tiling,
                    "Texture repeats across u,v of the uv (the default for generator meshes and --uv "
                    "spherical|cylindrical|planar; given with a file's uv, counts repeats over it as is)")
        ->capture_default_str();
    app->add_option(
        "--tile-size", o.tile_size,
        "Surface length one texture tile spans, in mesh units, where uv is in mesh units (a "
        "file's uv rescaled chart by chart, or --uv auto); default: the mesh's area over 72 tiles");
    app->add_flag("--fit-thickness", o.fit_thickness,
                  "Where the shell would fold, thin it locally instead of failing (the thickness stays as "
                  "asked elsewhere)");
    app->add_option("--uv", o.uv,
                    "Generate uv: auto (an atlas of near-planar charts, in mesh units), spherical, "
                    "cylindrical or planar (default: the file's uv at one density, auto where it has none or "
                    "it is too stretched; a generator's own uv)");
    app->add_option("--up-axis", o.up_axis,
                    "The mesh's up axis: y, z (turned y-up so it stands and faces the default view) or auto "
                    "(the file's metadata, else its format's convention: .blend, .stl, .3ds, .3mf, .ifc are "
                    "z-up)")
        ->default_str("auto");
    app->add_option("--mesh-animation", o.mesh_animation,
                    "Which animation of the mesh file plays, by name or number (default: its first; none: "
                    "it stands still); --mesh 'f_%04d.obj' plays the numbered files as frames");
    app->add_option("--mesh-fps", o.mesh_fps, "Frames per second of a --mesh sequence of numbered files")
        ->capture_default_str();
    app->add_option("--max-memory", o.max_memory_mib,
                    "Memory a mesh file's import may take, MiB (default: half the machine's); the importer "
                    "runs in a child process, so a malformed file costs an error, never the command");
    if (with_view) add_view_options(app, o);
    app->add_option("--threads", threads,
                    "Worker threads (default: all cores); the image does not depend on it");
    app->add_flag("-v,--verbose", verbose, "Say more");
}

void add_sort_option(CLI::App* app, SceneFlags& o) {
    app->add_option("--sort", o.sort,
                    "Visibility order: sxmpvo (exact at pixel centres), mpvonc or centroid (baselines)")
        ->capture_default_str();
}

// What a frame looks like: sampling, lighting, shadows, what else is in the scene, its time (render and
// filter-check).
void add_look_options(CLI::App* render, SceneFlags& o) {
    render->add_option("--samples", o.samples, "Samples per tet segment (N)")->capture_default_str();
    render
        ->add_option("--min-samples-per-voxel", o.min_samples_per_voxel,
                     "At least this many samples per voxel crossed, where a tet spans more voxels than N "
                     "covers (0: N everywhere, as in the paper)")
        ->capture_default_str();
    render
        ->add_option("--max-samples-per-voxel", o.max_samples_per_voxel,
                     "At most this many samples per voxel crossed, where a tet spans fewer voxels than N "
                     "needs (0: N everywhere, as in the paper); semi-transparent textures")
        ->capture_default_str();
    render
        ->add_option("--fewer-samples-below", o.fewer_samples_below,
                     "Where the pixel's transmittance T is below this, a segment takes T / this of its "
                     "samples, at least one (0: N everywhere, as in the paper); semi-transparent textures, "
                     "CPU renderer")
        ->capture_default_str();
    render->add_flag("--opaque", o.opaque, "Opaque texture: z-buffer over the samples, no sort");
    render->add_flag("--unlit", o.unlit, "Emission-absorption only: colour = albedo, no lighting");
    render
        ->add_option("--background", o.background,
                     "Background R,G,B (opaque) or R,G,B,A (A = 0: transparent)")
        ->capture_default_str();
    render->add_option("--base-color", o.base_color, "Colour of the opaque base surface R,G,B")
        ->capture_default_str();
    render->add_flag("--no-base", o.no_base, "Do not draw the base surface");
    render
        ->add_option("--lod-bias", o.lod_bias,
                     "Added to every level of detail, the volume's and the surface textures': levels coarser "
                     "(> 0: smoother) or finer (< 0: sharper, more sparkle), in [-16, 16]")
        ->capture_default_str();
    render->add_flag("--no-packets", o.no_packets,
                     "March one pixel at a time instead of 8 in SIMD lanes (the same image within rounding)");
    render->add_flag(
        "--no-fog-runs", o.no_fog_runs,
        "Sample a fog (layered medium) one sample at a time instead of each run of its samples in "
        "closed form (the CPU renderer; within the sampling's error)");
    render->add_option("--light", o.lights,
                       "Light dir:X,Y,Z[:R,G,B] (towards the light) or point:X,Y,Z[:R,G,B]; repeatable "
                       "(default: a key light over the viewer's shoulder)");
    render
        ->add_option("--shadows", o.shadows,
                     "Shadow maps: auto (transmittance for a semi-transparent texture, depth for an opaque "
                     "one), none, depth (the paper's: where the opacity from the light reaches 1/2) or "
                     "transmittance (graded, Beer-Lambert through the medium); a light's own with "
                     "--light dir:X,Y,Z:MODE")
        ->default_str("auto");
    render->add_option("--shadow-res", o.shadow_res,
                       "Shadow map texels per side, at most 4096 (default: the image's larger side up to "
                       "256, half of it beyond (at most 2048))");
    render->add_option(
        "--object", o.objects,
        "An opaque mesh in the scene (a file or generator spec, in the mesh's coordinates; "
        "'ground': a plane under the shell); it hides what is behind it and casts and receives "
        "shadows; repeatable");
    render->add_option(
        "--base-texture", o.base_texture,
        "Colour of the base from an image (PNG, JPEG, EXR) by its uv, or 'earth' (a procedural "
        "Earth: continents, oceans, ice caps)");
    render->add_option("--time", o.time, "Render the scene's animation at this time, in seconds");
}

void add_render_options(CLI::App* render, SceneFlags& o, RenderFlags& rf) {
    add_look_options(render, o);
    render->add_option(
        "--frames", rf.frames,
        "Render frames A to B (every STEP) of the animation, frame k at time k / --fps; -o takes "
        "a frame number (-o out_%04d.png); each frame is independent (split a range over a farm)");
    render->add_option("--fps", rf.fps, "Frames per second of --frames and --video")->capture_default_str();
    render->add_flag("--passes", rf.passes,
                     "Add compositing passes to the EXR: Z (depth where the opacity passes 0.5, else the "
                     "base's or an object's), N.X/Y/Z (world normal), opacity.A, and shell.R/G/B/A (the "
                     "shell alone, before the base)");
    render->add_option("--video", rf.video,
                       "Also encode the frames as an H.264 mp4 with ffmpeg (installed by the set-up)");
    render->add_option("--mip-level", o.mip_level,
                       "Force one mip level (default: chosen from the screen footprint)");
    render
        ->add_option("--filter", o.filter,
                     "How the mip levels are made: matched (levels whose image approaches the supersampled "
                     "one; meso filter-check) or paper (the paper's section 5.2)")
        ->capture_default_str();
    render
        ->add_option("--backend", rf.backend,
                     "Renderer: cpu, or gl (OpenGL 4.5, headless through EGL: the GPU's driver, or Mesa's "
                     "llvmpipe on the CPU)")
        ->capture_default_str();
    render->add_flag("--reference", rf.reference,
                     "Exact reference renderer: per-pixel exact depth order, --samples-per-voxel samples per "
                     "voxel (slow)");
    render->add_option("--samples-per-voxel", rf.samples_per_voxel, "Sample density of --reference")
        ->capture_default_str();
    render
        ->add_option(
            "-o,--output", rf.output,
            "Output image (.png: 8-bit sRGB; .jpg: 8-bit sRGB, no alpha; .exr: linear float RGBA); a "
            "printf frame number (frame_%04d.png) numbers a sequence")
        ->capture_default_str();
    render->add_option("--quality", rf.quality, "JPEG quality, 1-100")->capture_default_str();
    render
        ->add_option("--spp", o.spp,
                     "Rays per pixel on a stratified k x k grid, box-filtered (1, 4, 9, 16, ...; the "
                     "reference too): silhouettes without aliasing")
        ->capture_default_str();
    render->add_option("--turntable", rf.turntable,
                       "Render N frames around the target (the camera and default light orbit together about "
                       "the up axis); -o takes a frame number, e.g. -o turn_%03d.png");
}

// The long names of the options given on a subcommand's command line.
std::set<std::string> given_options(const CLI::App* app) {
    std::set<std::string> out;
    for (const CLI::Option* opt : app->get_options())
        if (opt->count() > 0)
            for (const auto& n : opt->get_lnames()) out.insert("--" + n);
    return out;
}

// CLI11's message, or for a value of the wrong type ("Could not convert: --height = 1.5") one that
// names the option and says what it takes.
std::string parse_error_text(CLI::App& app, const CLI::ParseError& e) {
    const std::string what = e.what(), prefix = "Could not convert: ";
    if (what.rfind(prefix, 0) != 0) return what;
    const std::string rest = what.substr(prefix.size());
    const size_t eq = rest.find(" = ");
    if (eq == std::string::npos) return what;
    const std::string name = rest.substr(0, eq), value = rest.substr(eq + 3);
    std::string type;
    for (CLI::App* sub : app.get_subcommands({}))
        if (const CLI::Option* o = sub->get_option_no_throw(name)) type = o->get_type_name();
    const std::string wants = type == "INT"     ? "an integer"
                              : type == "FLOAT" ? "a number"
                                                : "a value of its type";
    return name + ": expected " + wants + ", got '" + value + "'";
}

}  // namespace

int main(int argc, char** argv) {
    meso::app::reexec_with_huge_pages(argv);
    std::setvbuf(stdout, nullptr, _IOLBF, 0);  // keep reports and warnings in order on a terminal
    CLI::App app{
        "meso: renders volumetric 3D textures tiled in a tetrahedral shell over a triangle mesh "
        "(Dufort, Leblanc & Poulin, VMV 2005)."};
    app.require_subcommand(1, 1);
    app.set_help_all_flag("--help-all", "Help for every subcommand");
    app.set_version_flag("--version", std::string("meso ") + MESO_VERSION);

    SceneFlags scene = default_scene_flags();
    int threads = 0;
    bool verbose = false, check = false;
    std::string output;

    RenderFlags render_flags;
    CLI::App* render = app.add_subcommand(
        "render",
        "Render an image (PNG, JPEG or EXR, by extension), a turntable, or frames of a scene's animation "
        "and their video; with no options, a fur sphere at 512x512");
    add_scene_options(render, scene, threads, verbose);
    add_sort_option(render, scene);
    add_render_options(render, scene, render_flags);

    CompareFlags compare_flags;
    CLI::App* compare =
        app.add_subcommand("compare", "Compare two images (PNG, JPEG or EXR): PSNR, RMSE, max error");
    compare->add_option("A", compare_flags.a, "First image")->required();
    compare->add_option("B", compare_flags.b, "Second image")->required();
    compare->add_option("--diff", compare_flags.diff, "Write |A - B| times --diff-scale to this image");
    compare->add_option("--diff-scale", compare_flags.diff_scale, "Scale of the difference image")
        ->capture_default_str();

    BenchFlags bench_flags;
    CLI::App* bench = app.add_subcommand("bench",
                                         "Render each Table 1 scene (scenes/table1-*.json) K times after a "
                                         "warm-up; median stage times, fps against the paper's, PSNR against "
                                         "the reference");
    bench->add_option("--scenes", bench_flags.scenes, "Scene files (default: scenes/table1-*.json)");
    bench->add_option("--backend", bench_flags.backend, "Renderer: cpu or gl (OpenGL 4.5, headless)")
        ->capture_default_str();
    bench->add_option("--width", bench_flags.width, "Image width")->capture_default_str();
    bench->add_option("--height", bench_flags.height, "Image height")->capture_default_str();
    bench->add_option("--repeat", bench_flags.repeat, "Timed frames per scene")->capture_default_str();
    bench->add_option("--json", bench_flags.json, "Also write the table as JSON");
    bench->add_flag("!--no-reference", bench_flags.reference, "Skip the reference render and the PSNR");
    bench->add_option("--threads", threads, "Worker threads (default: all cores)");
    bench->add_option("--min-samples-per-voxel", bench_flags.min_samples_per_voxel,
                      "Override every scene's floor on the sample density (0: the paper's fixed N)");
    bench->add_option("--max-samples-per-voxel", bench_flags.max_samples_per_voxel,
                      "Override every scene's ceiling on the sample density (0: the paper's fixed N)");
    bench->add_option("--fewer-samples-below", bench_flags.fewer_samples_below,
                      "Override every scene's transmittance below which segments take fewer samples (0: the "
                      "paper's fixed N)");
    bench
        ->add_option("--shadows", bench_flags.shadows,
                     "Also time each frame with shadow maps of this mode (auto, depth, transmittance): the "
                     "maps, the shadowed render and what they add; the main columns stay without")
        ->capture_default_str();
    bench->add_option("--filter", bench_flags.filter,
                      "Every scene's mip filter: matched or paper (default: each scene's own)");

    GalleryFlags gallery_flags;
    CLI::App* gallery = app.add_subcommand(
        "gallery",
        "Render every scene of scenes/ (or the given scenes, or meshes x textures) and a contact sheet");
    gallery->add_option("-o,--output", gallery_flags.dir, "Output directory")->required();
    gallery->add_option("--scenes", gallery_flags.scenes, "Scene files (default: every scene of scenes/)");
    gallery->add_option("--meshes", gallery_flags.meshes,
                        "Instead of scene files: these meshes (files or generator specs), default options");
    gallery->add_option("--textures", gallery_flags.textures,
                        "With --meshes: each mesh with each of these textures (default: fur)");
    gallery->add_option("--width", gallery_flags.width, "Width of each image")->capture_default_str();
    gallery->add_option("--height", gallery_flags.height, "Height of each image")->capture_default_str();
    gallery->add_option("--columns", gallery_flags.columns, "Images per row of the contact sheet")
        ->capture_default_str();

    ViewFlags view_flags;
    CLI::App* view = app.add_subcommand(
        "view",
        "Open the scene in a window with a panel: orbit (drag), pan (shift or right drag), zoom (wheel), R "
        "reset, S screenshot, space play/pause, Esc quit; the light, samples, thickness, tiling, texture, "
        "sort, modes, filter, shadows and backend live");
    add_scene_options(view, scene, threads, verbose);
    add_sort_option(view, scene);
    add_look_options(view, scene);
    view->add_option("--backend", view_flags.backend,
                     "Renderer: gl (OpenGL 4.5 in the window's context), cpu (its image shown in the "
                     "window), or auto: "
                     "gl on a GPU, cpu where OpenGL is a software rasteriser (llvmpipe)")
        ->capture_default_str();
    view->add_option("--screenshot", view_flags.screenshot,
                     "Where S (and the end of --frames) writes the image (PNG, JPEG or EXR)");
    view->add_option("--frames", view_flags.frames,
                     "Run this many frames, write --screenshot, exit (for scripts and tests; 0: until "
                     "closed); the scene is drawn in those where it may have changed, as in a window: every "
                     "one while it moves, the first 4 while it stands still")
        ->capture_default_str();
    view->add_option("--spin", view_flags.spin, "Turn the view this many degrees a frame about the up axis")
        ->capture_default_str();
    view->add_flag("--window", view_flags.window,
                   "With --frames: the screenshot is the whole window, panel and all (not the render)");
    view->add_option("--move-scale", view_flags.move_scale,
                     "While the view moves (a drag, the wheel, a slider held, --spin) draw at 1/K of the "
                     "window's size, then the whole size once it stops (1: always the whole size)")
        ->capture_default_str();

    FilterCheckFlags filter_flags;
    CLI::App* filter_check = app.add_subcommand(
        "filter-check",
        "How far the mip filter's image is from the supersampled truth: the scene minified (from (7, 5, 8) "
        "times --distance, 256x256), each filter and level 0 against a reference of --supersample^2 rays a "
        "pixel at level 0; PSNR, low-frequency PSNR (bias), mean, and with --motion the flicker");
    add_scene_options(filter_check, scene, threads, verbose);
    add_look_options(filter_check, scene);
    filter_check->add_option("--distance", filter_flags.distance, "The eye at target + K (eye - target)")
        ->capture_default_str();
    filter_check->add_option("--supersample", filter_flags.supersample, "The reference's rays per pixel side")
        ->capture_default_str();
    filter_check
        ->add_option("--motion", filter_flags.motion,
                     "none, turn (0.5 degrees a frame about the up axis) or recede (to twice the distance)")
        ->capture_default_str();
    filter_check->add_option("--frames", filter_flags.frames, "Frames of --motion")->capture_default_str();
    filter_check->add_option("--levels", filter_flags.levels,
                             "Also levels 1..K of the matched filter, each forced on the whole image (which "
                             "level strays from the truth, and how)");
    filter_check->add_option("--json", filter_flags.json, "Also write the table as JSON");
    filter_check->add_option("--images", filter_flags.images,
                             "Also write each filter's image and the reference's (PNG) to this folder");

    CLI::App* shell =
        app.add_subcommand("shell", "Build the shell and write its tets as a VTK UnstructuredGrid (.vtu)");
    add_scene_options(shell, scene, threads, verbose, false);
    shell->add_option("-o,--output", output, "Output .vtu")->default_str("shell.vtu");

    std::string generator_name;
    bool formats = false;
    std::string texture_spec, texture_output;
    float texture_thickness = 0.05f, texture_unit_length = 0.0f;
    CLI::App* texture = app.add_subcommand(
        "texture",
        "Write a texture (a generator's or a file's) as a NRRD file, to open in ParaView, 3D Slicer...");
    texture->add_option("--texture", texture_spec, "Texture spec (meso textures) or file")->required();
    texture->add_option("-o,--output", texture_output, "Output .vdb, .nvdb or .nrrd")->required();
    texture
        ->add_option("--thickness", texture_thickness, "Shell height the texture is made for (L0's default)")
        ->capture_default_str();
    texture->add_option("--unit-length", texture_unit_length,
                        "L0: the path length level-0 alpha holds for (default: thickness / depth)");
    CLI::App* textures = app.add_subcommand(
        "textures", "List the texture generators with every key's default, range and meaning");
    textures->add_option("name", generator_name, "Only this generator");
    CLI::App* meshes = app.add_subcommand(
        "meshes",
        "List the mesh generators with every key's default, range and meaning, and the file formats");
    meshes->add_option("name", generator_name, "Only this generator");
    meshes->add_flag("--formats", formats, "Only the mesh file extensions, one per line");

    std::string help_name;
    CLI::App* help = app.add_subcommand("help", "Describe the options of a subcommand (meso help render)");
    help->add_option("subcommand", help_name, "The subcommand (default: all of them)");

    CLI::App* sort = app.add_subcommand("sort", "Compute the visibility order and write it as JSON");
    add_scene_options(sort, scene, threads, verbose);
    add_sort_option(sort, scene);
    sort->add_flag("--check", check, "Check the order with the per-ray oracle");
    sort->add_option("-o,--output", output, "Output .json")->default_str("order.json");

    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        if (e.get_exit_code() == 0) return app.exit(e);
        std::fprintf(stderr, "meso: %s\n", parse_error_text(app, e).c_str());
        if (argc <= 1) std::fprintf(stderr, "meso: try 'meso render' or 'meso --help'\n");
        return 2;
    }
    Origins origins;
    origins.set("samples_per_voxel", "--samples-per-voxel");
    try {
        std::unique_ptr<tbb::global_control> limit;
        if (threads < 0 || threads > 1024) throw Error("--threads", "must be in [1, 1024]");
        if (threads > 0)
            limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                          size_t(threads));
        render_flags.verbose = verbose;
        for (CLI::App* sub : {render, shell, sort, filter_check, view})
            if (sub->parsed()) {
                scene.given = given_options(sub);
                if (sub == filter_check) {  // minified by default, from (7, 5, 8), whatever the scene's view
                    if (!scene.has("--width")) scene.width = 256, scene.given.insert("--width");
                    if (!scene.has("--height")) scene.height = scene.width, scene.given.insert("--height");
                    filter_flags.default_view =
                        !scene.has("--eye") && !scene.has("--orbit") && !scene.has("--target");
                    if (!scene.has("--eye") && !scene.has("--orbit"))
                        scene.eye = "7,5,8", scene.given.insert("--eye");
                    if (!scene.has("--target")) scene.target = "0,0,0", scene.given.insert("--target");
                }
                const SceneDescription d = describe_scene(scene, origins);
                if (sub == filter_check) return run_filter_check(d, filter_flags);
                if (sub == render) return run_render(d, render_flags);
                if (sub == view) return run_view(d, view_flags);
                if (sub == shell) return run_shell(d, output.empty() ? "shell.vtu" : output, verbose);
                return run_sort(d, check, output.empty() ? "order.json" : output, verbose);
            }
        if (help->parsed()) {
            // (App::help() on a parsed app describes the subcommand it parsed: help itself.)
            auto describe = [&](CLI::App* which, const std::string& name) {
                std::printf("%s",
                            app.get_formatter()->make_help(which, name, CLI::AppFormatMode::Normal).c_str());
            };
            if (help_name.empty()) {
                describe(&app, argv[0]);
                return 0;
            }
            for (CLI::App* sub : app.get_subcommands({}))
                if (sub->get_name() == help_name) {
                    describe(sub, std::string(argv[0]) + " " + help_name);
                    return 0;
                }
            throw Error(help_name, "no such subcommand (see meso --help)");
        }
        if (textures->parsed()) return run_textures(generator_name);
        if (texture->parsed())
            return run_texture(texture_spec, texture_output, texture_thickness, texture_unit_length);
        if (meshes->parsed()) return run_meshes(generator_name, formats);
        if (compare->parsed()) return run_compare(compare_flags);
        if (bench->parsed()) {
            // The density overrides given (their -1 default is each scene's own): in range, not NaN.
            const std::tuple<const char*, float, float> overrides[] = {
                {"--min-samples-per-voxel", bench_flags.min_samples_per_voxel, 64.0f},
                {"--max-samples-per-voxel", bench_flags.max_samples_per_voxel, 64.0f},
                {"--fewer-samples-below", bench_flags.fewer_samples_below, 1.0f}};
            for (const auto& [name, v, top] : overrides)
                if (bench->count(name) > 0 && !(v >= 0.0f && v <= top))
                    throw Error(name, strf("must be in [0, %g]", double(top)));
            return run_bench(bench_flags);
        }
        if (gallery->parsed()) return run_gallery(gallery_flags);
    } catch (const Error& e) {
        std::fprintf(stderr, "meso: %s\n", origins.rename(e).what());
        return 1;
    } catch (const std::bad_alloc&) {
        std::fprintf(stderr, "meso: out of memory\n");
        return 1;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "meso: %s\n", e.what());
        return 1;
    }
    return 0;
}
