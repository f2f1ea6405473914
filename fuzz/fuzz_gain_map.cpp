// The DNG tag readers (replay/dng_tags.h) alone, without LibRaw in front of them: any bytes
// give no table, a note, or a table that validates, and no noise model or one that is finite
// and >= 0; never a crash, a hang or a read outside the input. Seeded with DNGs holding GainMaps.
#include <cmath>
#include <cstdlib>
#include <stdexcept>

#include "replay/dng_tags.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const stereoisp::BayerFormat format(stereoisp::BayerFormat::Order::RGGB, 12);
    const stereoisp::DngGainMaps maps = stereoisp::readDngGainMaps(data, size, {64, 48}, format);
    if (maps.shading) stereoisp::validateLensShading(*maps.shading);  // throws (a crash here) if not
    const stereoisp::DngNoiseProfile profile = stereoisp::readDngNoiseProfile(data, size);
    if (profile.noise && !(std::isfinite(profile.noise->a) && std::isfinite(profile.noise->b) && profile.noise->a >= 0 &&
                           profile.noise->b >= 0))
        std::abort();
    return 0;
}
