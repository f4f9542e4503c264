// Welding by exact position: a hashable key of a point's float bits (-0 as +0).
#pragma once
#include <cstdint>
#include <cstring>
#include <glm/vec3.hpp>
#include <span>
#include <unordered_map>
#include <vector>

namespace meso {

struct PositionKey {
    uint32_t x, y, z;
    static uint32_t bits(float f) {
        if (f == 0.0f) f = 0.0f;  // -0 welds with +0
        uint32_t u;
        std::memcpy(&u, &f, 4);
        return u;
    }
    static PositionKey of(const glm::vec3& p) { return {bits(p.x), bits(p.y), bits(p.z)}; }
    bool operator==(const PositionKey& o) const { return x == o.x && y == o.y && z == o.z; }
};

struct PositionHash {
    size_t operator()(const PositionKey& k) const {
        uint64_t h = k.x * 0x9E3779B97F4A7C15ull;
        h ^= (k.y + 0x7F4A7C15ull + (h << 6) + (h >> 2)) * 0xC2B2AE3D27D4EB4Full;
        h ^= (k.z + 0x165667B19E3779F9ull + (h << 6) + (h >> 2)) * 0x94D049BB133111EBull;
        return size_t(h ^ (h >> 31));
    }
};

// The welded index of every point (0, 1, ... in order of first occurrence): equal positions, equal
// index. How the shell, the orientation, the uv charts and the edge splitter all weld.
inline std::vector<uint32_t> weld_by_position(std::span<const glm::vec3> positions,
                                              uint32_t* count = nullptr) {
    std::unordered_map<PositionKey, uint32_t, PositionHash> ids;
    ids.reserve(positions.size());
    std::vector<uint32_t> weld(positions.size());
    for (size_t v = 0; v < positions.size(); ++v)
        weld[v] = ids.emplace(PositionKey::of(positions[v]), uint32_t(ids.size())).first->second;
    if (count) *count = uint32_t(ids.size());
    return weld;
}

}  // namespace meso
