// Renders a small scene through the installed library and compares it with the same scene rendered
// by the `meso` command (the image given as argv[1]): exit 0 when they are identical.
#include <cstdio>

#include "meso/error.h"
#include "meso/image.h"
#include "meso/scene.h"

int main(int argc, char** argv) {
    if (argc != 2) {
        std::fprintf(stderr, "usage: consumer COMMAND_IMAGE.exr\n");
        return 2;
    }
    try {
        meso::SceneDescription d;
        d.mesh = "sphere:segments=16";
        d.texture = "fur:res=16:depth=8";
        d.view.width = 64, d.view.height = 48;
        const meso::Scene scene = meso::build_scene(d);
        meso::VisibilitySorter sorter;
        meso::Framebuffer image;
        meso::render_frame(scene, sorter, *meso::make_cpu_renderer(), image);
        const meso::ImageDifference diff = meso::compare_images(image, meso::read_image(argv[1]));
        std::printf("consumer: %dx%d, %s (PSNR %.1f dB)\n", image.width, image.height,
                    diff.identical ? "identical to the command's image" : "differs from the command's image",
                    diff.psnr);
        return diff.identical ? 0 : 1;
    } catch (const meso::Error& e) {
        std::fprintf(stderr, "consumer: %s\n", e.what());
        return 1;
    }
}
