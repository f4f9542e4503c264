// The `meso` command on bad input: one line naming the input and the problem, a non-zero exit, and no
// output file written or clobbered.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <limits>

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

std::string slurp(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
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
    std::string vtu = slurp(dir / "s.vtu");
    EXPECT_NE(vtu.find("NumberOfCells=\"432\""), std::string::npos);
    EXPECT_NE(vtu.find("Name=\"uvw\""), std::string::npos);
    EXPECT_NE(vtu.find("Name=\"prism\""), std::string::npos);
    r = run_meso("sort --check --width 64 --height 64 --mesh sphere:segments=16 -o " + (dir / "o.json"));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find(" 0 violating"), std::string::npos) << r.out;
    std::string json = slurp(dir / "o.json");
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
    EXPECT_NE(r.out.find("shell thinned at"), std::string::npos) << r.out;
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
}

TEST(Cli, BenchPrintsTheTableOfEveryPaperScene) {
    meso::test::TempDir dir;
    CommandResult r =
        run_meso("bench --width 48 --height 48 --repeat 1 --no-reference --json " + (dir / "b.json"));
    ASSERT_EQ(r.code, 0) << r.out;
    for (const char* row : {"Teapot (Beethoven)", "Teapot (weave)", "Vase (trees)", "Vase (dragons)",
                            "Plane (trees)", "Tube (rocks)"})
        EXPECT_NE(r.out.find(row), std::string::npos) << row << "\n" << r.out;
    EXPECT_NE(slurp(dir / "b.json").find("\"paper_fps\": 30"), std::string::npos);

    // With a density floor the N column says "at least": 15+, and more samples are taken.
    const std::string plane = std::string(MESO_SCENES_DIR) + "/table1-plane-trees.json";
    r = run_meso("bench --scenes " + plane + " --width 48 --height 48 --repeat 1 --no-reference " +
                 "--min-samples-per-voxel 1 --json " + (dir / "f.json"));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find(" 15+ "), std::string::npos) << r.out;
    EXPECT_NE(slurp(dir / "f.json").find("\"min_samples_per_voxel\": 1"), std::string::npos);
    r = run_meso("bench --scenes " + plane + " --no-reference --min-samples-per-voxel 100");
    EXPECT_NE(r.code, 0);
    EXPECT_LT(r.code, 128);
    EXPECT_NE(r.out.find("meso: --min-samples-per-voxel: must be in [0, 64]"), std::string::npos) << r.out;
}

TEST(Cli, GalleryRendersEverySceneAndAContactSheet) {
    meso::test::TempDir dir;
    CommandResult r = run_meso("gallery --width 24 --height 24 -o " + (dir / "g"));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_TRUE(std::filesystem::exists(dir / "g/contact-sheet.png"));
    EXPECT_TRUE(std::filesystem::exists(dir / "g/fig1-fur.png"));
    EXPECT_TRUE(std::filesystem::exists(dir / "g/table1-tube-rocks.png"));
}

TEST(Cli, HelpDescribesEveryOption) {
    CommandResult r = run_meso("--help");
    EXPECT_EQ(r.code, 0);
    EXPECT_NE(r.out.find("render"), std::string::npos);
    r = run_meso("render --help");
    EXPECT_EQ(r.code, 0);
    for (const char* opt :
         {"--mesh", "--texture", "--thickness", "--tiling", "--uv", "--samples", "--sort", "--opaque",
          "--unlit", "--eye", "--fov", "--background", "--base-color", "--light"})
        EXPECT_NE(r.out.find(opt), std::string::npos) << opt;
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
    expect_clean_failure("render --light spot:1,2,3", {"--light", "spot"}, out);
    expect_clean_failure("render --eye 1,2", {"--eye"}, out);
    expect_clean_failure("render --sort bubble", {"--sort", "sxmpvo"}, out);
    expect_clean_failure("render " + small, {"out.bmp", "unknown image format"}, dir / "out.bmp");
}

TEST(Cli, FailedRunLeavesAnExistingOutputUntouched) {
    meso::test::TempDir dir;
    const std::string out = dir / "keep.png";
    std::ofstream(out) << "precious";
    CommandResult r = run_meso("render --mesh torus:minor=0.2 --thickness 1.0 -o " + out);
    EXPECT_NE(r.code, 0);
    EXPECT_EQ(slurp(out), "precious");
    r = run_meso("render " + small + " -o " + out);
    EXPECT_EQ(r.code, 0) << r.out;
    EXPECT_NE(slurp(out), "precious");
    // No temporary file is left beside it.
    size_t files = 0;
    for (auto& e : std::filesystem::directory_iterator(dir.path)) files += e.is_regular_file();
    EXPECT_EQ(files, 1u);
}
