#pragma once
// Raw pairs synthesised from RGB stereo data, PROTOCOL.md section 1.

#include <random>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/noise.h"

namespace stereoisp {

struct NoisyRawPair {
    cv::Mat primary;    // normalised noisy mosaic, CV_32FC1
    cv::Mat secondary;
    NoiseParams noise;
};

// Crop to even width and height (drop the last row / column).
cv::Mat cropToEven(const cv::Mat& image);

// Mosaics both views with `format`'s CFA and adds independent Poisson-Gaussian noise.
// The photon level is set on the primary's mosaic mean and applied to both views, as one
// gain and exposure would be on a rig; `rng` draws the primary's noise first.
NoisyRawPair synthesiseRawPair(const cv::Mat& primaryRgb, const cv::Mat& secondaryRgb,
                               const BayerFormat& format, const NoiseCondition& condition,
                               std::mt19937_64& rng);

}  // namespace stereoisp
