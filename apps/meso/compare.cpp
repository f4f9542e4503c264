// meso compare: PSNR, RMSE and max error of two images, and optionally their difference.
#include <cstdio>

#include "cli.h"
#include "meso/image.h"

namespace meso::app {

int run_compare(const CompareFlags& f) {
    if (!f.diff.empty()) image_format_for(f.diff);
    Framebuffer a = read_image(f.a), b = read_image(f.b);
    ImageDifference d = compare_images(a, b);
    if (d.identical)
        std::printf("meso: compare: identical (%dx%d)\n", a.width, a.height);
    else
        std::printf(
            "meso: compare: PSNR %.2f dB, RMSE %.5f, max error %.4f, %zu of %zu pixels differ by more than "
            "1/255\n",
            d.psnr, d.rmse, d.max_error, d.pixels_over_1_255, a.pixels.size());
    if (!f.diff.empty()) write_image(difference_image(a, b, f.diff_scale), f.diff);
    return 0;
}

}  // namespace meso::app
