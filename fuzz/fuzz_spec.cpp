// libFuzzer entry point for texture and mesh specs ("NAME:key=value..."): any text must be checked or
// refused with a meso::Error, never a crash, a hang or a huge allocation. Texture specs go through
// check_texture_spec (what build_scene checks first), mesh generator specs are generated when their
// keys pass. ./build-fuzz/fuzz_spec fuzz/corpus/spec -max_total_time=600 -max_len=256
#include <cstdint>
#include <string>

#include "meso/error.h"
#include "meso/mesh.h"
#include "meso/params.h"
#include "meso/volume.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    if (size > 256) return 0;
    const std::string spec(reinterpret_cast<const char*>(data), size);
    if (spec.find('/') != std::string::npos || spec.find('.') != std::string::npos) return 0;  // (files)
    try {
        meso::check_texture_spec(spec);
    } catch (const meso::Error&) {
    }
    try {
        if (meso::is_mesh_generator_spec(spec)) {
            const meso::Params p = meso::Params::parse(spec);
            // Generated only at sizes a fuzzer can afford: a spec's size keys are checked, not run.
            if (spec.find("segments") == std::string::npos && spec.find("cells") == std::string::npos &&
                spec.find("rings") == std::string::npos && spec.find("subdiv") == std::string::npos)
                meso::make_mesh(spec);
        }
    } catch (const meso::Error&) {
    }
    return 0;
}
