// Every prefix of a valid input of each reader of ours fails cleanly (a meso::Error naming the input,
// nothing else thrown, no crash), or, where a prefix is itself a valid input (a spec), is read: PNG
// slices, scene files, texture and mesh specs. (NRRD, VDB and PLY have their own in their tests.)
#include <gtest/gtest.h>
#include <stb_image_write.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "meso/error.h"
#include "meso/mesh.h"
#include "meso/params.h"
#include "meso/scene.h"
#include "meso/volume.h"
#include "test_util.h"

using namespace meso;

TEST(Prefixes, EveryPrefixOfAPngSliceIsRefusedNamingIt) {
    test::TempDir dir;
    std::vector<uint8_t> px(6 * 5 * 2);
    for (size_t i = 0; i < px.size(); ++i) px[i] = uint8_t(i * 37);
    ASSERT_TRUE(stbi_write_png((dir / "s_000.png").c_str(), 6, 5, 2, px.data(), 12));
    ASSERT_TRUE(stbi_write_png((dir / "s_001.png").c_str(), 6, 5, 2, px.data(), 12));
    ASSERT_EQ(test::texture_error(dir / "s_%03d.png"), "");
    const std::string whole = test::slurp(dir / "s_001.png");
    for (size_t n = 0; n < whole.size(); ++n) {
        std::ofstream(dir / "s_001.png", std::ios::binary).write(whole.data(), std::streamsize(n));
        const std::string e = test::texture_error(dir / "s_%03d.png");
        EXPECT_NE(e.find("s_001.png"), std::string::npos) << n << ": " << e;
    }
}

TEST(Prefixes, EveryPrefixOfEverySceneFileIsRefused) {
    test::TempDir dir;
    size_t files = 0;
    for (const auto& entry : std::filesystem::directory_iterator(MESO_SCENES_DIR)) {
        if (entry.path().extension() != ".json") continue;
        const std::string whole = test::slurp(entry.path().string());
        const size_t end = whole.rfind('}');  // (past it, only white space: the whole file)
        ASSERT_NE(end, std::string::npos);
        ++files;
        for (size_t n = 0; n <= end; n += 1 + n / 64) {
            std::ofstream(dir / "s.json", std::ios::binary).write(whole.data(), std::streamsize(n));
            SceneDescription d;
            try {
                read_scene_file(dir / "s.json", d);
                ADD_FAILURE() << entry.path() << ": a prefix of " << n << " bytes was read";
            } catch (const Error& e) {
                EXPECT_NE(e.input().find("s.json"), std::string::npos) << e.what();
            }
        }
    }
    EXPECT_GE(files, 20u);
}

TEST(Prefixes, EveryPrefixOfTheScenesSpecsIsReadOrRefusedCleanly) {
    // The texture and mesh specs of scenes/, cut anywhere: an Error or a texture's shape, nothing else
    // (a spec's prefix is often a valid spec: "fur", "rocks:res=1").
    size_t specs = 0;
    for (const auto& entry : std::filesystem::directory_iterator(MESO_SCENES_DIR)) {
        if (entry.path().extension() != ".json") continue;
        SceneDescription d;
        read_scene_file(entry.path().string(), d);
        for (const std::string& spec : {d.texture, d.mesh}) {
            ++specs;
            for (size_t n = 0; n <= spec.size(); ++n) {
                const std::string cut = spec.substr(0, n);
                try {
                    if (&spec == &d.texture) {
                        check_texture_spec(cut);
                    } else if (is_mesh_generator_spec(cut)) {
                        Params::parse(cut);
                    }
                } catch (const Error&) {
                } catch (const std::exception& e) {
                    ADD_FAILURE() << "'" << cut << "': " << e.what();
                }
            }
        }
    }
    EXPECT_GE(specs, 40u);
}
