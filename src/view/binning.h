// Screen tiles and the binning of items (tets, faces) into them by conservative pixel rectangles.
// Items keep their input order inside each tile, so a tile's list is in drawing order.
#pragma once
#include <algorithm>
#include <cstdint>
#include <vector>

#include "core/parallel.h"
#include "meso/camera.h"

namespace meso {

constexpr int kTileSize = 32;

struct TileBins {
    int tiles_x = 0, tiles_y = 0;
    std::vector<PixelRect> rects;   // per item; x0 > x1 marks an item that covers nothing
    std::vector<uint8_t> visible;   // per item
    std::vector<uint32_t> offsets;  // per tile + 1
    std::vector<uint32_t> items;    // item ids, tile by tile
    std::vector<uint32_t> cursor;   // scratch

    int tile_count() const { return tiles_x * tiles_y; }
    PixelRect tile_rect(int tile, int width, int height) const {
        int tx = tile % tiles_x, ty = tile / tiles_x;
        return {tx * kTileSize, ty * kTileSize, std::min(width, (tx + 1) * kTileSize) - 1,
                std::min(height, (ty + 1) * kTileSize) - 1};
    }
};

// Calls f(item, y, xa, xb) for every row y of the tile with rectangle tr that a binned item's rectangle
// crosses, with the pixels xa..xb (inclusive) it covers there, items in their binned order.
template <typename F>
void for_each_binned_row(const TileBins& b, size_t tile, const PixelRect& tr, F f) {
    for (uint32_t k = b.offsets[tile]; k < b.offsets[tile + 1]; ++k) {
        const uint32_t item = b.items[k];
        const PixelRect& r = b.rects[item];
        const int xa = std::max(r.x0, tr.x0), xb = std::min(r.x1, tr.x1);
        if (xa > xb) continue;
        for (int y = std::max(r.y0, tr.y0); y <= std::min(r.y1, tr.y1); ++y) f(item, y, xa, xb);
    }
}
// Calls f(item, x, y, i) for every pixel (x, y) of the tile with rectangle tr that lies inside a binned
// item's rectangle, items in their binned order; i is the pixel's row-major index within the tile.
template <typename F>
void for_each_binned_pixel(const TileBins& b, size_t tile, const PixelRect& tr, F f) {
    const int tw = tr.x1 - tr.x0 + 1;
    for_each_binned_row(b, tile, tr, [&](uint32_t item, int y, int xa, int xb) {
        for (int x = xa; x <= xb; ++x) f(item, x, y, size_t(y - tr.y0) * size_t(tw) + size_t(x - tr.x0));
    });
}

// rect_of(i, rect) -> bool fills the item's rectangle; `sequence` lists the items in the order they
// should appear in each tile (empty: 0..count-1).
template <typename RectOf>
void bin_items(TileBins& b, const Camera& cam, size_t count, const uint32_t* sequence, RectOf rect_of) {
    b.tiles_x = (cam.width + kTileSize - 1) / kTileSize;
    b.tiles_y = (cam.height + kTileSize - 1) / kTileSize;
    b.rects.resize(count);
    b.visible.resize(count);
    parallel_for(
        count, [&](size_t i) { b.visible[i] = rect_of(i, b.rects[i]) ? 1 : 0; }, 256);
    const int tiles = b.tile_count();
    b.offsets.assign(size_t(tiles) + 1, 0);
    auto each_tile = [&](const PixelRect& r, auto&& f) {
        for (int ty = r.y0 / kTileSize; ty <= r.y1 / kTileSize; ++ty)
            for (int tx = r.x0 / kTileSize; tx <= r.x1 / kTileSize; ++tx) f(ty * b.tiles_x + tx);
    };
    for (size_t n = 0; n < count; ++n) {
        size_t i = sequence ? sequence[n] : n;
        if (b.visible[i]) each_tile(b.rects[i], [&](int t) { ++b.offsets[size_t(t) + 1]; });
    }
    for (int t = 0; t < tiles; ++t) b.offsets[size_t(t) + 1] += b.offsets[size_t(t)];
    b.items.resize(b.offsets[size_t(tiles)]);
    b.cursor.assign(b.offsets.begin(), b.offsets.end() - 1);
    for (size_t n = 0; n < count; ++n) {
        size_t i = sequence ? sequence[n] : n;
        if (b.visible[i]) each_tile(b.rects[i], [&](int t) { b.items[b.cursor[size_t(t)]++] = uint32_t(i); });
    }
}

}  // namespace meso
