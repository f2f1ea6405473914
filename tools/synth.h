#pragma once
// `stereoisp synth`: RGB stereo folders -> a .sisp recording per PROTOCOL.md section 1.

#include <string>

#include "isp/bayer_format.h"
#include "isp/noise.h"
#include "offline/synthesis.h"

namespace stereoisp {

struct SynthOptions {
    std::string input;
    std::string output;
    NoiseCondition condition = *NoiseCondition::parse("P10");
    // PROTOCOL section 6 instead: linear raw of one camera (metadata drawn once from `seed`,
    // stored in the header), noise in linear light.
    std::optional<LinearCondition> linear;
    BayerFormat::Order cfa = BayerFormat::Order::RGGB;
    unsigned bitDepth = 12;
    unsigned blackLevel = 256;
    uint64_t seed = 1000;       // record i draws its noise from seed + i (PROTOCOL: 1000 + index)
    unsigned cropWidth = 0;     // 0 = the largest even size all scenes share
    unsigned cropHeight = 0;
    unsigned repeat = 1;        // records per scene, each with its own noise draw
    double fps = 10;
    bool truth = true;
    std::string calibration;    // un-rectify every pair with this rig (its native size wins over crop)
    std::string lens;           // linear only: both views shaded by this tuning's lens, its table in the header
    double secondaryNoise = 1;  // linear only: the secondary's noise variance this many times the primary's
};

// Returns the number of records written; throws std::runtime_error naming the problem.
std::size_t synthesiseRecording(const SynthOptions& options, bool progress);

}  // namespace stereoisp
