// The DNG GainMap reader (replay/dng_gain_map.h) alone, without LibRaw in front of it: any bytes
// give no table, a note, or a table that validates; never a crash, a hang or a read outside
// the input. Seeded with DNGs holding GainMaps.
#include <stdexcept>

#include "replay/dng_gain_map.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const stereoisp::BayerFormat format(stereoisp::BayerFormat::Order::RGGB, 12);
    const stereoisp::DngGainMaps maps = stereoisp::readDngGainMaps(data, size, {64, 48}, format);
    if (maps.shading) stereoisp::validateLensShading(*maps.shading);  // throws (a crash here) if not
    return 0;
}
