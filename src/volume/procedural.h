// Internals shared by the texture generators: a deterministic PRNG, periodic value noise, coverage from
// a signed distance, and the generator functions themselves.
#pragma once
#include <glm/vec3.hpp>

#include <cmath>
#include <cstdint>
#include <vector>

#include "meso/params.h"
#include "meso/volume.h"

namespace meso::procedural {

struct Rng {  // splitmix64: the same numbers on every platform and standard library
    uint64_t state;
    explicit Rng(uint64_t seed) : state(seed * 0x9E3779B97F4A7C15ull + 0x632BE59BD9B4E019ull) {}
    uint64_t next() {
        uint64_t z = (state += 0x9E3779B97F4A7C15ull);
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
        return z ^ (z >> 31);
    }
    float uniform() { return float(next() >> 40) * (1.0f / 16777216.0f); }  // [0, 1)
    float range(float lo, float hi) { return lo + (hi - lo) * uniform(); }
};

// Value noise on a lattice that repeats every (px, py) cells in x and y (so textures tile) and clamps
// in z past its pz layers, or (wrap_z) repeats every pz + 1 (a phase can slide the clouds through it);
// smooth (quintic) interpolation; values in [0, 1].
class PeriodicNoise {
  public:
    PeriodicNoise(int px, int py, int pz, uint64_t seed, bool wrap_z = false);
    float at(float x, float y, float z) const;  // lattice units
    // Fractal sum of `octaves` octaves, each twice the frequency and half the amplitude; in [0, 1].
    float fbm(float x, float y, float z, int octaves) const;

  private:
    int px_, py_, pz_;
    bool wrap_z_;
    std::vector<float> v_;
};

// Antialiased coverage of a voxel by a solid whose signed distance (in voxels) is sdf.
inline float coverage(float sdf) {
    return std::fmin(1.0f, std::fmax(0.0f, 0.5f - sdf));
}
// x - c wrapped into [-n/2, n/2): distances on a tile that repeats every n voxels.
inline float wrapped(float d, float n) {
    return d - n * std::floor(d / n + 0.5f);
}

Volume uniform(const Params& p, const TextureContext& ctx);
Volume fur(const Params& p, const TextureContext& ctx);
Volume clouds(const Params& p, const TextureContext& ctx);
Volume ellipsoids(const Params& p, const TextureContext& ctx);
Volume chain(const Params& p, const TextureContext& ctx);
Volume rocks(const Params& p, const TextureContext& ctx);
Volume weave(const Params& p, const TextureContext& ctx);
Volume trees(const Params& p, const TextureContext& ctx);
Volume fog(const Params& p, const TextureContext& ctx);
Volume statue(const Params& p, const TextureContext& ctx);
Volume glow(const Params& p, const TextureContext& ctx);

float unit_length(const TextureContext& ctx, int nz);

}  // namespace meso::procedural
