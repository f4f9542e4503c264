// The `meso` command on bad input: one line naming the input and the problem, a non-zero exit, and no
// output file written or clobbered.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <limits>
#include <set>
#include <sstream>

#include "meso/image.h"
#include "meso/mesh.h"
#include "test_util.h"

namespace {

struct CommandResult {
    int code;
    std::string out;  // stdout and stderr together
};

CommandResult run_meso(const std::string& args) {
    std::string cmd = std::string(MESO_EXE) + " " + args + " 2>&1";
    FILE* p = popen(cmd.c_str(), "r");
    CommandResult r{-1, ""};
    if (!p) return r;
    std::array<char, 4096> buf;
    size_t n;
    while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
    int status = pclose(p);
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    return r;
}

// A failing command: non-zero exit (not a crash), an error line with every expected fragment, and no
// file at `output`.
void expect_clean_failure(const std::string& args, const std::vector<std::string>& fragments,
                          const std::string& output) {
    CommandResult r = run_meso(args + " -o " + output);
    EXPECT_NE(r.code, 0) << args << "\n" << r.out;
    EXPECT_LT(r.code, 128) << "crashed: " << args << "\n" << r.out;
    EXPECT_NE(r.out.find("meso: "), std::string::npos) << r.out;
    for (const auto& f : fragments)
        EXPECT_NE(r.out.find(f), std::string::npos) << args << ": missing '" << f << "' in\n" << r.out;
    EXPECT_FALSE(std::filesystem::exists(output)) << args;
}

const std::string small = "--width 48 --height 40 --mesh sphere:segments=12 --texture fur:res=16:depth=8";

}  // namespace

TEST(Cli, RenderWritesAnImageAndSaysWhatItDid) {
    meso::test::TempDir dir;
    CommandResult r = run_meso("render " + small + " -o " + (dir / "a.png"));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("sort sxmpvo"), std::string::npos);
    EXPECT_NE(r.out.find("render cpu"), std::string::npos);
    EXPECT_NE(r.out.find("shell:"), std::string::npos);
    EXPECT_GT(std::filesystem::file_size(dir / "a.png"), 100u);
    r = run_meso("render " + small + " --opaque -o " + (dir / "a.exr"));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_TRUE(std::filesystem::exists(dir / "a.exr"));
}

TEST(Cli, ShellWritesVtuAndSortChecksTheOrder) {
    meso::test::TempDir dir;
    CommandResult r = run_meso("shell --mesh torus:segments=12:sides=6 -o " + (dir / "s.vtu"));
    ASSERT_EQ(r.code, 0) << r.out;
    std::string vtu = meso::test::slurp(dir / "s.vtu");
    EXPECT_NE(vtu.find("NumberOfCells=\"432\""), std::string::npos);
    EXPECT_NE(vtu.find("Name=\"uvw\""), std::string::npos);
    EXPECT_NE(vtu.find("Name=\"prism\""), std::string::npos);
    r = run_meso("sort --check --width 64 --height 64 --mesh sphere:segments=16 -o " + (dir / "o.json"));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find(" 0 violating"), std::string::npos) << r.out;
    std::string json = meso::test::slurp(dir / "o.json");
    EXPECT_NE(json.find("\"violating_pixels\": 0"), std::string::npos);
    EXPECT_NE(json.find("\"order\""), std::string::npos);
}

TEST(Cli, AnyRealMeshRendersWithNoOptions) {
    // Wuson.ply has fins where its sheets meet and a tight fold where 5% of its radius is too thick: the
    // command leaves those prisms out, thins the default thickness where it folds, and says so.
    meso::test::TempDir dir;
    CommandResult r = run_meso("render --width 64 --height 64 --mesh " + std::string(meso::test::models()) +
                               "/PLY/Wuson.ply -o " + (dir / "w.png"));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("fitted where the shell would fold"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("shell thinned over"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("warning: "), std::string::npos) << r.out;
    EXPECT_TRUE(std::filesystem::exists(dir / "w.png"));
}

TEST(Cli, CompareReportsPsnrAgainstTheReference) {
    meso::test::TempDir dir;
    const std::string scene = "--width 40 --height 40 --mesh sphere:segments=12 --texture fur:res=16:depth=8";
    ASSERT_EQ(run_meso("render " + scene + " -o " + (dir / "a.exr")).code, 0);
    ASSERT_EQ(run_meso("render " + scene + " --reference -o " + (dir / "r.exr")).code, 0);
    CommandResult r = run_meso("compare " + (dir / "a.exr") + " " + (dir / "a.exr"));
    EXPECT_EQ(r.code, 0);
    EXPECT_NE(r.out.find("identical"), std::string::npos) << r.out;
    r = run_meso("compare " + (dir / "a.exr") + " " + (dir / "r.exr") + " --diff " + (dir / "d.png"));
    EXPECT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("PSNR"), std::string::npos) << r.out;
    EXPECT_TRUE(std::filesystem::exists(dir / "d.png"));
    ASSERT_EQ(run_meso("render --width 20 --height 20 -o " + (dir / "small.png")).code, 0);
    r = run_meso("compare " + (dir / "a.exr") + " " + (dir / "small.png"));
    EXPECT_NE(r.code, 0);
    EXPECT_NE(r.out.find("sizes differ"), std::string::npos) << r.out;
    r = run_meso("compare " + (dir / "a.exr") + " " + (dir / "none.exr"));
    EXPECT_NE(r.code, 0);
    EXPECT_NE(r.out.find("none.exr"), std::string::npos) << r.out;
}

TEST(Cli, RenderTakesASceneFileAndOptionsOverrideIt) {
    meso::test::TempDir dir;
    std::ofstream(dir / "s.json") << R"({"mesh": "torus:segments=12:sides=6", "texture": "fur:res=16:depth=8",
        "width": 30, "height": 20, "samples": 3})";
    CommandResult r = run_meso("render " + (dir / "s.json") + " --width 40 -o " + (dir / "a.exr"));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("mesh torus:segments=12:sides=6"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("40x20, 3 samples"), std::string::npos) << r.out;
    std::ofstream(dir / "bad.json") << R"({"camera": {"eye": [1, 2]}})";
    expect_clean_failure("render " + (dir / "bad.json"), {"bad.json", "/camera/eye"}, dir / "b.png");
    // A background of three numbers is opaque, in the file and as the option (and four keep theirs).
    std::ofstream(dir / "red.json") << R"({"mesh": "sphere:segments=8", "texture": "fur:res=8:depth=4",
        "width": 16, "height": 16, "background": [1, 0, 0]})";
    const std::vector<std::pair<std::string, glm::vec4>> backgrounds = {
        {"", glm::vec4(1, 0, 0, 1)},  // the file's
        {" --background 0,0,1", glm::vec4(0, 0, 1, 1)},
        {" --background 0,1,0,0", glm::vec4(0, 0, 0, 0)}};  // (transparent: premultiplied to 0)
    for (const auto& [extra, want] : backgrounds) {
        CommandResult rb = run_meso("render " + (dir / "red.json") + extra + " -o " + (dir / "bg.exr"));
        ASSERT_EQ(rb.code, 0) << extra << "\n" << rb.out;
        const glm::vec4 corner = meso::read_image(dir / "bg.exr").at(0, 0);
        for (int c = 0; c < 4; ++c) EXPECT_NEAR(corner[c], want[c], 1e-3f) << extra << " channel " << c;
    }
}

TEST(Cli, BenchPrintsTheTableOfEveryPaperScene) {
    meso::test::TempDir dir;
    CommandResult r =
        run_meso("bench --width 48 --height 48 --repeat 1 --no-reference --json " + (dir / "b.json"));
    ASSERT_EQ(r.code, 0) << r.out;
    for (const char* row : {"Teapot (Beethoven)", "Teapot (weave)", "Vase (trees)", "Vase (dragons)",
                            "Plane (trees)", "Tube (rocks)"})
        EXPECT_NE(r.out.find(row), std::string::npos) << row << "\n" << r.out;
    EXPECT_NE(meso::test::slurp(dir / "b.json").find("\"paper_fps\": 30"), std::string::npos);

    // With a density floor the N column says "at least": 15+, and more samples are taken.
    const std::string plane = std::string(MESO_SCENES_DIR) + "/table1-plane-trees.json";
    r = run_meso("bench --scenes " + plane + " --width 48 --height 48 --repeat 1 --no-reference " +
                 "--min-samples-per-voxel 1 --json " + (dir / "f.json"));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find(" 15+ "), std::string::npos) << r.out;
    EXPECT_NE(meso::test::slurp(dir / "f.json").find("\"min_samples_per_voxel\": 1"), std::string::npos);
    r = run_meso("bench --scenes " + plane + " --no-reference --min-samples-per-voxel 100");
    EXPECT_NE(r.code, 0);
    EXPECT_LT(r.code, 128);
    EXPECT_NE(r.out.find("meso: --min-samples-per-voxel: must be in [0, 64]"), std::string::npos) << r.out;
    // With a ceiling, "at most": 15-.
    r = run_meso("bench --scenes " + plane + " --width 48 --height 48 --repeat 1 --no-reference " +
                 "--max-samples-per-voxel 0.5 --json " + (dir / "c.json"));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find(" 15- "), std::string::npos) << r.out;
    EXPECT_NE(meso::test::slurp(dir / "c.json").find("\"max_samples_per_voxel\": 0.5"), std::string::npos);
    r = run_meso("bench --scenes " + plane + " --no-reference --max-samples-per-voxel 100");
    EXPECT_NE(r.code, 0);
    EXPECT_LT(r.code, 128);
    EXPECT_NE(r.out.find("meso: --max-samples-per-voxel: must be in [0, 64]"), std::string::npos) << r.out;
    // Fewer samples at low transmittance, overridden: in the JSON; out of range or NaN, refused (a
    // negative override is not taken for "each scene's own").
    r = run_meso("bench --scenes " + plane + " --width 48 --height 48 --repeat 1 --no-reference " +
                 "--fewer-samples-below 0 --json " + (dir / "t.json"));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(meso::test::slurp(dir / "t.json").find("\"fewer_samples_below\": 0"), std::string::npos);
    for (const char* bad : {"--fewer-samples-below 2", "--fewer-samples-below nan",
                            "--fewer-samples-below -1", "--min-samples-per-voxel -2"}) {
        r = run_meso("bench --scenes " + plane + " --no-reference " + bad);
        EXPECT_NE(r.code, 0) << bad;
        EXPECT_LT(r.code, 128) << bad;
        EXPECT_NE(r.out.find("must be in [0, "), std::string::npos) << bad << ": " << r.out;
    }
}

TEST(Cli, GalleryRendersEverySceneAndAContactSheet) {
    meso::test::TempDir dir;
    CommandResult r = run_meso("gallery --width 24 --height 24 -o " + (dir / "g"));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_TRUE(std::filesystem::exists(dir / "g/contact-sheet.png"));
    EXPECT_TRUE(std::filesystem::exists(dir / "g/fig1-fur.png"));
    EXPECT_TRUE(std::filesystem::exists(dir / "g/table1-tube-rocks.png"));
}

namespace {
// The options a subcommand's --help lists (its "Options:" and "Positionals:" sections), each by every
// name it has ("-o" and "--output"), and whether each has a description.
struct HelpEntry {
    std::string name;
    bool described;
};
std::vector<HelpEntry> help_entries(const std::string& help) {
    std::vector<HelpEntry> out;
    std::istringstream in(help);
    std::vector<std::string> lines;
    for (std::string line; std::getline(in, line);) lines.push_back(line);
    bool listing = false;
    for (size_t i = 0; i < lines.size(); ++i) {
        const std::string& line = lines[i];
        if (line == "Options:" || line == "Positionals:") {
            listing = true;
            continue;
        }
        if (line.empty() || line[0] != ' ') {
            listing = listing && line.empty();
            continue;
        }
        // An entry: two spaces, its names, then (after its type and default) its description, on the
        // same line past the names column or on the next line, indented further.
        if (!listing || line.size() < 3 || line[2] == ' ') continue;
        const size_t end = line.find(' ', 2);
        std::string names = line.substr(2, end == std::string::npos ? std::string::npos : end - 2);
        names = names.substr(0, names.find_first_of("{="));
        const size_t text = line.find_first_not_of(' ', std::min(line.size(), size_t(30)));
        const bool described = (line.size() > 30 && line[29] == ' ' && text != std::string::npos) ||
                               (i + 1 < lines.size() && lines[i + 1].rfind(std::string(30, ' '), 0) == 0 &&
                                lines[i + 1].find_first_not_of(' ') != std::string::npos);
        for (size_t a = 0; a < names.size();) {
            const size_t comma = names.find(',', a);
            out.push_back(
                {names.substr(a, comma == std::string::npos ? std::string::npos : comma - a), described});
            a = comma == std::string::npos ? names.size() : comma + 1;
        }
    }
    return out;
}
}  // namespace

TEST(Cli, HelpDescribesEveryOptionOfEverySubcommand) {
    const std::vector<std::string> scene = {
        "-h",           "--help",           "--help-all",    "scene",    "--mesh",
        "--texture",    "--thickness",      "--unit-length", "--tiling", "--tile-size",
        "--max-memory", "--fit-thickness",  "--uv",          "--width",  "--height",
        "--eye",        "--target",         "--orbit",       "--up",     "--fov",
        "--ortho",      "--ortho-height",   "--threads",     "-v",       "--verbose",
        "--up-axis",    "--mesh-animation", "--mesh-fps"};
    auto with = [&](std::vector<std::string> more) {
        std::vector<std::string> all = scene;
        all.insert(all.end(), more.begin(), more.end());
        return all;
    };
    const std::vector<std::pair<std::string, std::vector<std::string>>> expected = {
        {"render", with({"--sort",
                         "--samples",
                         "--min-samples-per-voxel",
                         "--max-samples-per-voxel",
                         "--fewer-samples-below",
                         "--opaque",
                         "--unlit",
                         "--background",
                         "--base-color",
                         "--no-base",
                         "--no-packets",
                         "--no-fog-runs",
                         "--lod-bias",
                         "--light",
                         "--mip-level",
                         "--filter",
                         "--backend",
                         "--reference",
                         "--samples-per-voxel",
                         "-o",
                         "--output",
                         "--quality",
                         "--spp",
                         "--turntable",
                         "--shadows",
                         "--shadow-res",
                         "--object",
                         "--base-texture",
                         "--time",
                         "--frames",
                         "--fps",
                         "--video",
                         "--passes"})},
        // The shell depends on neither the camera nor the texture: their options are not listed.
        {"shell",
         {"-h", "--help", "--help-all", "scene", "--mesh", "--thickness", "--tiling", "--tile-size",
          "--max-memory", "--up-axis", "--fit-thickness", "--uv", "--threads", "-v", "--verbose", "-o",
          "--output", "--mesh-animation", "--mesh-fps"}},
        {"textures", {"-h", "--help", "--help-all", "name"}},
        {"meshes", {"-h", "--help", "--help-all", "name", "--formats"}},
        {"sort", with({"--sort", "--check", "-o", "--output"})},
        {"compare", {"-h", "--help", "--help-all", "A", "B", "--diff", "--diff-scale"}},
        {"bench",
         {"-h", "--help", "--help-all", "--backend", "--scenes", "--width", "--height", "--repeat", "--json",
          "--no-reference", "--threads", "--min-samples-per-voxel", "--max-samples-per-voxel",
          "--fewer-samples-below", "--shadows", "--filter"}},
        {"gallery",
         {"-h", "--help", "--help-all", "-o", "--output", "--width", "--height", "--columns", "--scenes",
          "--meshes", "--textures"}},
        {"help", {"-h", "--help", "--help-all", "subcommand"}},
        {"texture",
         {"-h", "--help", "--help-all", "--texture", "-o", "--output", "--thickness", "--unit-length"}},
        {"view", with({"--sort",
                       "--samples",
                       "--min-samples-per-voxel",
                       "--max-samples-per-voxel",
                       "--fewer-samples-below",
                       "--opaque",
                       "--unlit",
                       "--background",
                       "--base-color",
                       "--no-base",
                       "--no-packets",
                       "--no-fog-runs",
                       "--lod-bias",
                       "--light",
                       "--shadows",
                       "--shadow-res",
                       "--object",
                       "--base-texture",
                       "--time",
                       "--backend",
                       "--screenshot",
                       "--frames",
                       "--spin",
                       "--window",
                       "--move-scale"})},
        {"filter-check", with({"--samples",
                               "--min-samples-per-voxel",
                               "--max-samples-per-voxel",
                               "--fewer-samples-below",
                               "--opaque",
                               "--unlit",
                               "--background",
                               "--base-color",
                               "--no-base",
                               "--no-packets",
                               "--no-fog-runs",
                               "--lod-bias",
                               "--light",
                               "--shadows",
                               "--shadow-res",
                               "--object",
                               "--base-texture",
                               "--time",
                               "--distance",
                               "--supersample",
                               "--motion",
                               "--frames",
                               "--levels",
                               "--json",
                               "--images"})},
    };
    CommandResult top = run_meso("--help");
    EXPECT_EQ(top.code, 0);
    for (const auto& [sub, options] : expected) {
        // Every subcommand is listed at the top, with its description.
        EXPECT_NE(top.out.find("\n  " + sub + " "), std::string::npos) << sub;
        CommandResult r = run_meso(sub + " --help");
        EXPECT_EQ(r.code, 0) << sub;
        const std::vector<HelpEntry> listed = help_entries(r.out);
        std::set<std::string> names;
        for (const HelpEntry& e : listed) {
            names.insert(e.name);
            EXPECT_TRUE(e.described) << sub << " " << e.name << " has no description";
        }
        // Exactly the expected options, by their exact names: none missing, none unlisted here.
        EXPECT_EQ(names, std::set<std::string>(options.begin(), options.end())) << sub << " --help:\n"
                                                                                << r.out;
    }
}

TEST(Cli, BadInputFailsCleanlyWithoutWritingOutput) {
    meso::test::TempDir dir;
    const std::string out = dir / "out.png";
    const std::string models = meso::test::models();
    expect_clean_failure("render --mesh /no/such/mesh.obj", {"/no/such/mesh.obj", "no such file"}, out);
    expect_clean_failure("render --mesh " + models + "/invalid/malformed.obj", {"malformed.obj"}, out);
    expect_clean_failure("render --mesh " + models + "/invalid/empty.ply", {"empty.ply"}, out);
    expect_clean_failure(
        "render --mesh " + models + "/glTF2/BoxWithInfinites-glTF-Binary/BoxWithInfinites.glb",
        {"BoxWithInfinites.glb"}, out);
    {
        // A binary PLY whose third vertex has a NaN coordinate (bits, so no parser can round it away).
        std::string ply =
            "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
        float v[9] = {0, 0, 0, 1, 0, 0, std::numeric_limits<float>::quiet_NaN(), 1, 0};
        int32_t f[3] = {0, 1, 2};
        ply.append(reinterpret_cast<char*>(v), sizeof v);
        ply.push_back(char(3));
        ply.append(reinterpret_cast<char*>(f), sizeof f);
        std::ofstream(dir / "nan.ply", std::ios::binary) << ply;
        expect_clean_failure("render --mesh " + (dir / "nan.ply"), {"nan.ply", "non-finite"}, out);
        std::ofstream(dir / "flat.obj") << "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n";
        expect_clean_failure("render --mesh " + (dir / "flat.obj"), {"no usable triangle"}, out);
    }
    expect_clean_failure("render " + small + " --thickness 0", {"--thickness", "positive"}, out);
    expect_clean_failure("render " + small + " --thickness -1", {"--thickness"}, out);
    expect_clean_failure("render --mesh torus:minor=0.2 --thickness 1.0", {"shell", "folded"}, out);
    expect_clean_failure("render --texture fur:res=100000:depth=100000", {"fur:res=100000", "res"}, out);
    expect_clean_failure("render --texture uniform:size=100000", {"size"}, out);
    expect_clean_failure("render --width 1000000 --height 1000000", {"too large"}, out);
    expect_clean_failure("render --mesh blob", {"blob", "sphere, icosphere"}, out);
    expect_clean_failure("render --texture nebula", {"nebula", "uniform, fur, clouds"}, out);
    expect_clean_failure("render --mesh sphere:bogus=1", {"bogus", "radius, segments, rings"}, out);
    expect_clean_failure("render --frobnicate", {"frobnicate"}, out);
    expect_clean_failure("render --samples 0", {"--samples"}, out);
    expect_clean_failure("render --max-samples-per-voxel -1", {"--max-samples-per-voxel", "[0, 64]"}, out);
    expect_clean_failure("render --fewer-samples-below 2", {"--fewer-samples-below", "[0, 1]"}, out);
    expect_clean_failure("render --min-samples-per-voxel 2 --max-samples-per-voxel 1",
                         {"--max-samples-per-voxel", "below the floor"}, out);
    expect_clean_failure("render --light spot:1,2,3", {"--light", "spot"}, out);
    expect_clean_failure("render --eye 1,2", {"--eye"}, out);
    expect_clean_failure("render --sort bubble", {"--sort", "sxmpvo"}, out);
    expect_clean_failure("render " + small, {"out.bmp", "unknown format"}, dir / "out.bmp");
}

TEST(Cli, FilterCheckPrintsEachFiltersErrorAndRefusesBadValues) {
    meso::test::TempDir dir;
    const std::string json = dir / "check.json", images = dir / "images";
    CommandResult r = run_meso(
        "filter-check --mesh sphere:segments=12 --texture fur:res=16:depth=8 --width 48 "
        "--supersample 2 --distance 0.5 --motion turn --frames 3 --levels 2 --json " +
        json + " --images " + images);
    ASSERT_EQ(r.code, 0) << r.out;
    for (const char* row :
         {"\npaper ", "\nmatched ", "\nlevel 0 ", "\nlevel 1 ", "\nlevel 2 ", "\nreference ", "flicker"})
        EXPECT_NE(r.out.find(row), std::string::npos) << row << " in\n" << r.out;
    EXPECT_NE(meso::test::slurp(json).find("\"low_frequency_db\""), std::string::npos);
    EXPECT_EQ(r.out.find("\nlevel 3 "), std::string::npos) << r.out;
    for (const char* png : {"paper.png", "matched.png", "level-0.png", "level-2.png", "reference.png"})
        EXPECT_TRUE(std::filesystem::exists(std::filesystem::path(images) / png)) << png;
    // Bad values: one line naming the option, before any work, nothing written.
    for (const auto& [args, named] :
         std::vector<std::pair<std::string, std::string>>{{"--distance -1", "--distance"},
                                                          {"--motion spin", "--motion"},
                                                          {"--motion turn --frames 1", "--frames"},
                                                          {"--supersample 0", "--supersample"},
                                                          {"--levels -1", "--levels"},
                                                          {"--json " + (dir / "out.txt"), dir / "out.txt"},
                                                          {"--images /proc/no/such", "/proc/no/such"}}) {
        CommandResult bad = run_meso("filter-check --mesh sphere:segments=12 " + args);
        EXPECT_EQ(bad.code, 1) << args << "\n" << bad.out;
        EXPECT_NE(bad.out.find("meso: " + named), std::string::npos) << args << "\n" << bad.out;
        EXPECT_EQ(bad.out.find("filter-check: "), std::string::npos) << args << ": it ran";
    }
    EXPECT_FALSE(std::filesystem::exists(dir / "out.txt"));
}

TEST(Cli, FilterCheckSeesAMeshFarFromUnitSizeAsItSeesAUnitOne) {
    // A sphere of radius 1 at the origin and the same sphere 100 times larger, away from the origin (a
    // file in centimetres, say), as OBJ files: the check's own view of the second is the first's scaled
    // with it, so the same pixels and the same errors (from (7, 5, 8) the large one would fill the view
    // from inside its shell).
    meso::test::TempDir dir;
    auto write_sphere = [&](const std::string& path, float scale, glm::vec3 at) {
        const meso::TriangleMesh m = meso::make_uv_sphere(1.0f, 16, 8);
        std::ofstream o(path);
        for (const glm::vec3& p : m.positions) {
            const glm::vec3 q = at + scale * p;
            o << "v " << q.x << " " << q.y << " " << q.z << "\n";
        }
        for (size_t t = 0; t + 2 < m.indices.size(); t += 3)
            o << "f " << m.indices[t] + 1 << " " << m.indices[t + 1] + 1 << " " << m.indices[t + 2] + 1
              << "\n";
    };
    write_sphere(dir / "unit.obj", 1.0f, glm::vec3(0.0f));
    write_sphere(dir / "large.obj", 100.0f, glm::vec3(300.0f, -50.0f, 20.0f));
    auto check = [&](const std::string& mesh) {
        CommandResult r = run_meso("filter-check --mesh " + mesh +
                                   " --texture fur:res=16:depth=8 --width 48 --supersample 2");
        EXPECT_EQ(r.code, 0) << r.out;
        const size_t at = r.out.find("pixels ");
        return at == std::string::npos ? std::string() : r.out.substr(at, r.out.find('\n', at) - at);
    };
    const std::string unit = check(dir / "unit.obj"), large = check(dir / "large.obj");
    EXPECT_NE(unit.find("pixels ["), std::string::npos) << unit;
    EXPECT_EQ(unit.find("[0, 48) x [0, 48)"), std::string::npos)
        << "the unit sphere fills the view: " << unit;
    EXPECT_EQ(large, unit);
}

TEST(Cli, ErrorsNameTheOptionOrTheSceneFileKeyThatCarriedTheValue) {
    meso::test::TempDir dir;
    const std::string out = dir / "out.png";
    // The library names a value by its scene-file key; the command names the option that carried it.
    expect_clean_failure("render --width 0", {"meso: --width: must be a positive integer, got 0"}, out);
    expect_clean_failure("render --height -3", {"meso: --height: must be a positive integer, got -3"}, out);
    expect_clean_failure("render --fov 0", {"meso: --fov: must be in (0, 180)"}, out);
    expect_clean_failure("render --eye 1,1,1 --target 1,1,1", {"meso: --eye: coincides with the target"},
                         out);
    expect_clean_failure("render --up 0,0,0", {"meso: --up:"}, out);
    expect_clean_failure("render --unit-length -1", {"meso: --unit-length: must be positive"}, out);
    expect_clean_failure("render --light dir:0,0,0", {"meso: --light: direction must not be zero"}, out);
    expect_clean_failure("render --uv cubic", {"meso: --uv: unknown mode 'cubic'"}, out);
    expect_clean_failure("render --background 0,0,0,2", {"meso: --background: alpha"}, out);
    expect_clean_failure("render --background 1,1", {"meso: --background: expected R,G,B or R,G,B,A"}, out);
    expect_clean_failure("render --reference --samples-per-voxel 0", {"meso: --samples-per-voxel:"}, out);
    // The same values from a scene file name the file and the key; an option given over it, the option.
    const std::string scene = dir / "s.json";
    std::ofstream(scene) << R"J({"width": 64, "height": 48, "camera": {"fov": 200}})J";
    expect_clean_failure("render " + scene, {"s.json: /camera/fov: must be in (0, 180)"}, out);
    expect_clean_failure("render " + scene + " --fov 0.0", {"meso: --fov: must be in (0, 180)"}, out);
    std::ofstream(scene) << R"J({"width": 64, "height": 48, "samples": 0})J";
    expect_clean_failure("render " + scene, {"s.json: /samples: must be in [1, 4096]"}, out);
    expect_clean_failure("render " + scene + " --samples -2", {"meso: --samples: must be in"}, out);
}

TEST(Cli, FailedRunLeavesAnExistingOutputUntouched) {
    meso::test::TempDir dir;
    const std::string out = dir / "keep.png";
    std::ofstream(out) << "precious";
    CommandResult r = run_meso("render --mesh torus:minor=0.2 --thickness 1.0 -o " + out);
    EXPECT_NE(r.code, 0);
    EXPECT_EQ(meso::test::slurp(out), "precious");
    r = run_meso("render " + small + " -o " + out);
    EXPECT_EQ(r.code, 0) << r.out;
    EXPECT_NE(meso::test::slurp(out), "precious");
    // No temporary file is left beside it.
    size_t files = 0;
    for (auto& e : std::filesystem::directory_iterator(dir.path)) files += e.is_regular_file();
    EXPECT_EQ(files, 1u);
}

TEST(Cli, SortAndRenderTakeOrthographicViews) {
    meso::test::TempDir dir;
    CommandResult r =
        run_meso("sort --mesh torus:segments=24:sides=12 --ortho --width 64 --height 48 --check -o " +
                 (dir / "o.json"));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find(", 0 violating"), std::string::npos) << r.out;
    const std::string scene = dir / "ortho.json";
    std::ofstream(scene) << R"J({"camera": {"ortho_height": 2.5}, "width": 32, "height": 32})J";
    r = run_meso("render " + scene + " --texture fur:res=16:depth=8 -o " + (dir / "o.png"));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_TRUE(std::filesystem::exists(dir / "o.png"));
    expect_clean_failure("render --ortho-height -1", {"--ortho-height", "positive"}, dir / "x.png");
}

TEST(Cli, VersionAndHelpSubcommandAnswerAsRendererUsersExpect) {
    CommandResult r = run_meso("--version");
    EXPECT_EQ(r.code, 0) << r.out;
    EXPECT_EQ(r.out.rfind("meso ", 0), 0u) << r.out;
    r = run_meso("help render");
    EXPECT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("--samples-per-voxel"), std::string::npos) << r.out;
    r = run_meso("help");
    EXPECT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("gallery"), std::string::npos) << r.out;
    r = run_meso("help frobnicate");
    EXPECT_NE(r.code, 0);
    EXPECT_NE(r.out.find("meso: frobnicate: no such subcommand"), std::string::npos) << r.out;
}

TEST(Cli, SpecsAndOutputFoldersAreCheckedBeforeTheMeshIsBuilt) {
    meso::test::TempDir dir;
    // A slow mesh (the teapot's fitted shell takes a while); the errors must come first and say what.
    const std::string teapot = "render --mesh teapot:triangles=20000 ";
    expect_clean_failure(teapot + "--texture furr", {"furr", "no texture generator named 'furr'"},
                         dir / "a.png");
    expect_clean_failure(teapot + "--texture fur:densty=0.3", {"densty"}, dir / "a.png");
    CommandResult r = run_meso(teapot + "-o " + (dir / "no/such/x.png"));
    EXPECT_NE(r.code, 0);
    EXPECT_NE(r.out.find("no such folder"), std::string::npos) << r.out;
    EXPECT_EQ(r.out.find("shell:"), std::string::npos) << "the shell was built first:\n" << r.out;
}

TEST(Cli, OrbitAndTheChosenCameraAsAReadyLine) {
    meso::test::TempDir dir;
    CommandResult r = run_meso("render " + small + " --orbit 30,20 -v -o " + (dir / "o.png"));
    ASSERT_EQ(r.code, 0) << r.out;
    const size_t at = r.out.find("meso: camera: --eye ");
    ASSERT_NE(at, std::string::npos) << r.out;
    // The printed line, given back, renders the same image.
    const std::string line = r.out.substr(at + 14, r.out.find('\n', at) - at - 14);
    r = run_meso("render " + small + " " + line + " -o " + (dir / "p.png"));
    ASSERT_EQ(r.code, 0) << r.out;
    r = run_meso("compare " + (dir / "o.png") + " " + (dir / "p.png"));
    EXPECT_NE(r.out.find("identical"), std::string::npos) << r.out;
    expect_clean_failure("render --orbit 0,95", {"--orbit", "elevation"}, dir / "x.png");
    expect_clean_failure("render --orbit 10,10 --eye 1,2,3", {"--orbit", "not both"}, dir / "x.png");
    // One given over a scene file's other replaces it.
    const std::string scene = dir / "orbit.json";
    std::ofstream(scene) << R"J({"camera": {"orbit": [40, 10]}, "width": 32, "height": 24})J";
    r = run_meso("render " + scene + " --texture fur:res=16:depth=8 --eye 0,1,4 -v -o " + (dir / "q.png"));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("--eye 0,1,4 "), std::string::npos) << r.out;
}

TEST(Cli, ATurntableWritesNumberedFramesAroundTheTarget) {
    // Four frames 90 degrees apart: numbered from the pattern, each a full image; the frame a quarter
    // turn on is the view from --orbit 90,EL of the first (same distance, same light rig).
    meso::test::TempDir dir;
    CommandResult r = run_meso("render " + small + " --turntable 4 -o " + (dir / "t_%03d.png"));
    ASSERT_EQ(r.code, 0) << r.out;
    for (int k = 0; k < 4; ++k) {
        char name[32];
        std::snprintf(name, sizeof name, "t_%03d.png", k);
        EXPECT_TRUE(std::filesystem::exists(dir / name)) << name;
    }
    EXPECT_FALSE(std::filesystem::exists(dir / "t_004.png"));
    EXPECT_NE(r.out.find("(4/4)"), std::string::npos) << r.out;
    const meso::Framebuffer a = meso::read_image(dir / "t_000.png"), b = meso::read_image(dir / "t_001.png");
    EXPECT_LT(meso::compare_images(a, b).psnr, 60.0);  // the view moved
    // A pattern without --turntable names the one frame 0; --turntable without one is refused.
    ASSERT_EQ(run_meso("render " + small + " -o " + (dir / "one_%d.jpg")).code, 0);
    EXPECT_TRUE(std::filesystem::exists(dir / "one_0.jpg"));
    expect_clean_failure("render " + small + " --turntable 3", {"--turntable", "frame number"},
                         dir / "x.png");
    expect_clean_failure("render " + small, {"%d"}, dir / "x_%s.png");
    expect_clean_failure("render " + small + " --quality 0", {"--quality"}, dir / "x.jpg");
}

TEST(Cli, ValuesAreCheckedBeforeTheMeshIsLoadedAndNameTheirFlag) {
    // Each of these was found only after loading the mesh and building its shell (15 s on the
    // engine). The mesh named here does not exist: an error about the value, not the missing file,
    // shows that the value was checked first.
    meso::test::TempDir dir;
    const std::string engine = "--mesh " + (dir / "missing.glb");
    struct Case {
        std::string args;
        std::vector<std::string> fragments;
    };
    for (const Case& c : std::vector<Case>{
             {"--texture furr", {"furr", "no texture generator"}},
             {"--texture fur:density=2", {"density=2", "[0, 1]"}},
             {"--width 0", {"--width", "positive integer, got 0"}},
             {"--height 1.5", {"--height", "integer", "1.5"}},
             {"--fov 0", {"--fov", "(0, 180)"}},
             {"--mip-level 99", {"--mip-level", "99"}},
             {"--lod-bias 17", {"--lod-bias", "[-16, 16]"}},
             {"--spp 3", {"--spp", "square"}},
             {"--background white", {"--background", "white"}},
             {"--sort foo", {"--sort", "foo"}},
             {"--tile-size -1", {"--tile-size"}},
             {"--thickness 0", {"--thickness"}},
             {"--orbit 0,95", {"--orbit", "elevation"}},
         }) {
        CommandResult r = run_meso("render " + engine + " " + c.args + " -o " + (dir / "x.png"));
        EXPECT_EQ(r.out.find("missing.glb"), std::string::npos) << c.args << ": the mesh came first\n"
                                                                << r.out;
        expect_clean_failure("render " + engine + " " + c.args, c.fragments, dir / "x.png");
    }
    expect_clean_failure("render " + engine, {"no such folder"}, dir / "nodir/x.png");
    expect_clean_failure("shell " + engine, {".vtu", ".txt"}, dir / "shell.txt");
    expect_clean_failure("render " + engine, {"missing.glb", "no such file"},
                         dir / "x.png");  // the oracle's premise
}

TEST(Cli, ListsEveryGeneratorKeyWithItsRange) {
    CommandResult r = run_meso("textures fur");
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("density"), std::string::npos);
    EXPECT_NE(r.out.find("[0, 1]"), std::string::npos) << r.out;
    r = run_meso("meshes");
    ASSERT_EQ(r.code, 0) << r.out;
    for (const char* s : {"sphere", "torus", "teapot", "segments", "[3, 4096], integer", "obj", "glb"})
        EXPECT_NE(r.out.find(s), std::string::npos) << s << "\n" << r.out;
    r = run_meso("textures nosuch");
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.out.find("generators: "), std::string::npos);
    // The README's nested spec: a statue of a thin torus (the mesh spec takes the rest of the spec).
    meso::test::TempDir dir;
    r = run_meso("render --width 32 --height 32 --texture statue:res=32:mesh=torus:minor=0.2 -o " +
                 (dir / "s.png"));
    EXPECT_EQ(r.code, 0) << r.out;
}

TEST(Cli, FramesOfAnAnimationAreTheStillsAtTheirTimes) {
    // Frame k of --frames is --time k / fps, pixel for pixel; a frame rendered again is the same; a
    // range with a step numbers the files by frame.
    meso::test::TempDir dir;
    const std::string scene = std::string(MESO_SCENES_DIR) + "/anim-tube-wave.json --width 48 --height 40";
    CommandResult r = run_meso("render " + scene + " --frames 2:6:2 --fps 12 -o " + (dir / "f_%02d.exr"));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("3 frames"), std::string::npos) << r.out;
    for (const char* name : {"f_02.exr", "f_04.exr", "f_06.exr"})
        EXPECT_TRUE(std::filesystem::exists(dir / name));
    EXPECT_FALSE(std::filesystem::exists(dir / "f_03.exr"));
    ASSERT_EQ(run_meso("render " + scene + " --time 0.333333333 -o " + (dir / "still.exr")).code, 0);
    const meso::Framebuffer f4 = meso::read_image(dir / "f_04.exr"),
                            still = meso::read_image(dir / "still.exr");
    EXPECT_TRUE(meso::compare_images(f4, still).identical);
    ASSERT_EQ(run_meso("render " + scene + " --frames 4:4 --fps 12 -o " + (dir / "g_%02d.exr")).code, 0);
    EXPECT_TRUE(meso::compare_images(f4, meso::read_image(dir / "g_04.exr")).identical);
    // The wave moves: frames differ.
    EXPECT_FALSE(meso::compare_images(f4, meso::read_image(dir / "f_02.exr")).identical);
    expect_clean_failure("render " + scene + " --frames 5:2", {"--frames", "A <= B"}, dir / "x_%02d.png");
    expect_clean_failure("render " + scene + " --frames 1:x", {"--frames"}, dir / "x_%02d.png");
    expect_clean_failure("render " + scene + " --frames 0:3", {"--frames", "frame number"}, dir / "x.png");
    expect_clean_failure("render " + scene + " --frames 0:3 --fps 0", {"--fps"}, dir / "x_%02d.png");
    expect_clean_failure("render " + scene + " --frames 0:3 --turntable 4", {"--frames", "--turntable"},
                         dir / "x_%02d.png");
    expect_clean_failure("render " + scene + " --video " + (dir / "v.mp4"), {"--video", "sequence"},
                         dir / "x_%02d.png");
    expect_clean_failure("render " + scene + " --frames 0:1 --video " + (dir / "v.avi"), {"v.avi", ".mp4"},
                         dir / "x_%02d.png");
}

TEST(Cli, VideoEncodesTheSequenceOrSaysFfmpegIsMissing) {
    meso::test::TempDir dir;
    const std::string scene = std::string(MESO_SCENES_DIR) + "/anim-tube-wave.json --width 48 --height 40";
    // Without ffmpeg on the PATH: a clear error before any frame, no video.
    {
        const std::string cmd = "env PATH=/nonexistent " + std::string(MESO_EXE) + " render " + scene +
                                " --frames 0:2 --video " + (dir / "v.mp4") + " 2>&1";
        FILE* p = popen(cmd.c_str(), "r");
        std::string out;
        std::array<char, 4096> buf;
        size_t n;
        while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
        const int status = pclose(p);
        EXPECT_NE(WEXITSTATUS(status), 0) << out;
        EXPECT_NE(out.find("ffmpeg is not installed"), std::string::npos) << out;
        EXPECT_FALSE(std::filesystem::exists(dir / "v.mp4"));
    }
    if (std::system("command -v ffmpeg >/dev/null 2>&1") != 0) GTEST_SKIP() << "no ffmpeg here";
    CommandResult r = run_meso("render " + scene + " --frames 0:5 --video " + (dir / "v.mp4"));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_GT(std::filesystem::file_size(dir / "v.mp4"), 1000u);
    // No frames left behind where -o names no sequence, and no temporary folder.
    for (const auto& e : std::filesystem::directory_iterator(dir.path))
        EXPECT_EQ(e.path().filename(), "v.mp4") << e.path();
}

TEST(Cli, ShadowsObjectsAndTheBaseTextureAreOptions) {
    meso::test::TempDir dir;
    // An object in front hides part of the image; shadows change it; each mode runs.
    ASSERT_EQ(run_meso("render " + small + " --shadows none -o " + (dir / "a.exr")).code, 0);
    ASSERT_EQ(run_meso("render " + small + " --shadows none --object ground -o " + (dir / "b.exr")).code, 0);
    const meso::Framebuffer a = meso::read_image(dir / "a.exr"), b = meso::read_image(dir / "b.exr");
    EXPECT_FALSE(meso::compare_images(a, b).identical);
    for (const char* mode : {"depth", "transmittance", "auto"}) {
        CommandResult r = run_meso("render " + small + " --object ground --shadows " + mode + " -o " +
                                   (dir / (std::string(mode) + ".png")));
        ASSERT_EQ(r.code, 0) << r.out;
        EXPECT_NE(r.out.find("shadow map"), std::string::npos) << r.out;
    }
    ASSERT_EQ(run_meso("render " + small + " --base-texture earth -o " + (dir / "e.png")).code, 0);
    // An image as the base's colour, by the sphere's uv.
    ASSERT_EQ(
        run_meso("render " + small + " --base-texture " + (dir / "e.png") + " -o " + (dir / "f.png")).code,
        0);
    expect_clean_failure("render " + small + " --shadows soft", {"--shadows", "soft"}, dir / "x.png");
    expect_clean_failure("render " + small + " --shadow-res 4", {"--shadow-res"}, dir / "x.png");
    expect_clean_failure("render " + small + " --object " + (dir / "missing.obj"), {"missing.obj"},
                         dir / "x.png");
    expect_clean_failure("render " + small + " --base-texture " + (dir / "missing.png"), {"missing.png"},
                         dir / "x.png");
    expect_clean_failure("render " + small + " --light dir:0,1,0:blurry", {"light", "blurry"}, dir / "x.png");
}

TEST(Cli, RenderOnTheGlBackendMatchesTheCpuOne) {
    meso::test::TempDir dir;
    CommandResult r = run_meso("render " + small + " --backend gl -o " + (dir / "gl.exr"));
    if (r.code != 0 && r.out.find("meso: gl:") != std::string::npos && !std::getenv("MESO_REQUIRE_GL"))
        GTEST_SKIP() << "no OpenGL: " << r.out;
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("render gl"), std::string::npos) << r.out;
    r = run_meso("render " + small + " -o " + (dir / "cpu.exr"));
    ASSERT_EQ(r.code, 0) << r.out;
    const meso::Framebuffer a = meso::read_image(dir / "cpu.exr"), b = meso::read_image(dir / "gl.exr");
    EXPECT_GE(meso::compare_images(a, b).psnr, 40.0);
    r = run_meso("bench --backend gl --scenes " + std::string(MESO_SCENES_DIR) +
                 "/fig1-green.json --width 32 --height 32 --repeat 1 --no-reference");
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("bench on gl: OpenGL 4.5"), std::string::npos) << r.out;
    // The backend's name checked before any work; the reference is a renderer of its own.
    expect_clean_failure("render " + small + " --backend vulkan",
                         {"--backend", "expected cpu or gl", "vulkan"}, dir / "x.png");
    expect_clean_failure("render " + small + " --backend gl --reference", {"--reference", "--backend"},
                         dir / "y.png");
}

TEST(Cli, ViewerUnderXvfbShowsWhatRenderDrawsWithEitherBackend) {
    if (std::system("command -v xvfb-run >/dev/null 2>&1") != 0) {
        if (std::getenv("MESO_REQUIRE_GL")) FAIL() << "MESO_REQUIRE_GL is set and xvfb-run is not installed";
        GTEST_SKIP() << "no xvfb-run (Debian: xvfb)";
    }
    meso::test::TempDir dir;
    const std::string scene = "--width 64 --height 64 --mesh sphere:segments=16 --texture fur:res=16:depth=8";
    CommandResult r = run_meso("render " + scene + " -o " + (dir / "ref.png"));
    ASSERT_EQ(r.code, 0) << r.out;
    const meso::Framebuffer ref = meso::read_image(dir / "ref.png");
    std::string last_out;  // the viewer's last output
    auto view = [&](const std::string& args, const std::string& shot) {
    // (xvfb-run wraps the command: MESO_EXE runs inside it.) Under the sanitizers the viewer's exit
    // is not leak-checked: the X and GL libraries it loads leave 2 x 56 bytes from a library they
    // have unloaded by then (an unknown module, which no suppression can name); meso's own code
    // is leak-checked by every other command the tests run.
#ifdef MESO_SANITIZE_BUILD
        const std::string env = "ASAN_OPTIONS=${ASAN_OPTIONS}:detect_leaks=0 ";
#else
        const std::string env;
#endif
        const std::string cmd = "xvfb-run -a -s '-screen 0 320x240x24' env " + env + std::string(MESO_EXE) +
                                " view " + scene + " " + args + " --screenshot " + (dir / shot) + " 2>&1";
        FILE* p = popen(cmd.c_str(), "r");
        std::string out;
        char buf[4096];
        size_t n;
        while (p && (n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
        const int status = p ? pclose(p) : -1;
        EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << cmd << "\n" << out;
        EXPECT_NE(out.find("meso: view:"), std::string::npos) << out;
        last_out = out;
        return meso::read_image(dir / shot);
    };
    for (const std::string backend : {"cpu", "gl"}) {
        const meso::Framebuffer shot = view("--backend " + backend + " --frames 9", backend + ".png");
        ASSERT_EQ(shot.width, 64) << backend;
        // Not blank, and the headless render's image.
        double mean = 0.0;
        for (const glm::vec4& p : shot.pixels) mean += p.x;
        EXPECT_GT(mean / double(shot.pixels.size()), 0.02) << backend;
        EXPECT_GE(meso::compare_images(shot, ref).psnr, 40.0) << backend;
        EXPECT_NE(last_out.find("64x64)"), std::string::npos) << last_out;  // still: the whole size
        // Still, the scene is drawn in the first frames (until a few after the last change: the window's
        // first size), then not again: an idle window draws nothing.
        EXPECT_NE(last_out.find("9 frames, 4 drawn"), std::string::npos) << last_out;
        // A scripted orbit changes the image; while it turns the frames are drawn at 1/4 of the size,
        // the screenshot at the whole size.
        const meso::Framebuffer spun =
            view("--backend " + backend + " --frames 3 --spin 15 --move-scale 4", backend + "-spun.png");
        EXPECT_LT(meso::compare_images(spun, ref).psnr, 35.0) << backend;
        EXPECT_EQ(spun.width, 64) << backend;
        EXPECT_NE(last_out.find("16x16)"), std::string::npos) << last_out;
        EXPECT_NE(last_out.find("3 frames, 3 drawn"), std::string::npos) << last_out;  // (every one)
    }
    // The whole window, panel and all.
    const meso::Framebuffer window = view("--backend cpu --frames 2 --window", "window.png");
    EXPECT_GT(window.width, 0);
    r = run_meso("view " + scene + " --backend metal");
    EXPECT_EQ(r.code, 1) << r.out;
    EXPECT_NE(r.out.find("meso: --backend: expected auto, cpu or gl, got 'metal'"), std::string::npos)
        << r.out;
}

TEST(Cli, TextureWritesFilesThatRenderAsTheGenerator) {
    // .nrrd, .vdb and .nvdb, each read back by render (alpha within float rounding through a VDB's
    // density: 60 dB and more).
    meso::test::TempDir dir;
    CommandResult r = run_meso("render " + small + " -o " + (dir / "gen.exr"));
    ASSERT_EQ(r.code, 0) << r.out;
    for (const std::string name : {"f.nrrd", "f.vdb", "f.nvdb"}) {
        r = run_meso("texture --texture fur:res=16:depth=8 -o " + (dir / name));
        ASSERT_EQ(r.code, 0) << r.out;
        r = run_meso("render --width 48 --height 40 --mesh sphere:segments=12 --texture " + (dir / name) +
                     " -o " + (dir / "file.exr"));
        ASSERT_EQ(r.code, 0) << r.out;
        EXPECT_NE(r.out.find(name + ": 16x16x8, 5 levels"), std::string::npos) << r.out;  // what it made
        EXPECT_GE(
            meso::compare_images(meso::read_image(dir / "gen.exr"), meso::read_image(dir / "file.exr")).psnr,
            name == "f.nrrd" ? 100.0 : 60.0)
            << name;
    }
    EXPECT_TRUE(std::filesystem::exists(dir / "f.normals.nrrd"));
    expect_clean_failure("texture --texture fur:res=16", {"f.raw", ".vdb"}, dir / "f.raw");
    expect_clean_failure(
        "render --width 48 --height 40 --mesh sphere:segments=12 --texture " + (dir / "none.nrrd"),
        {"none.nrrd", "no such file"}, dir / "x.png");
}
