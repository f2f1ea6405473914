#pragma once
// Two views of one texture with independent noise, the second already "warped" (all valid):
// the input on which fusion must average everything.

#include <random>

#include "isp/warp.h"
#include "offline/synthesis.h"
#include "test_images.h"

namespace stereoisp::fixtures {

struct AlignedPair {
    cv::Mat rgb;
    NoisyRawPair raw;
    WarpedView warped;
};

inline AlignedPair alignedPair(const char* condition) {
    AlignedPair pair;
    pair.rgb = randomTexture(128, 96, 31, 2.0);
    std::mt19937_64 rng(1000);
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    pair.raw = synthesiseRawPair(pair.rgb, pair.rgb, format, *NoiseCondition::parse(condition), rng);
    pair.warped = alignedView(pair.raw.secondary, cv::Mat(pair.rgb.size(), CV_8UC1, cv::Scalar(255)));
    return pair;
}

}  // namespace stereoisp::fixtures
