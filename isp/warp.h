#pragma once
#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/stereo_matcher.h"

namespace stereoisp {

struct WarpedView {
    cv::Mat mosaic;  // CV_32FC1, the secondary resampled onto the primary's pixel grid
    cv::Mat valid;   // CV_8UC1, 255 where the source pixel exists and the disparity is valid
    // CV_32FC1, noise variance of each warped sample relative to one raw sample: linear
    // interpolation at fraction t averages two samples, t^2 + (1-t)^2. Empty means 1.
    cv::Mat noiseScale;
};

// Backward warp of the secondary mosaic onto the primary by the primary's disparity.
// Works per CFA plane: a red sample is interpolated only from red samples of the secondary,
// so colours never mix. Interpolation is linear along the row (the pair is rectified).
WarpedView warpToPrimary(const cv::Mat& secondaryMosaic, const Disparity& disparity,
                         const BayerFormat& format);

// Disparity from a ground-truth map that may hold non-finite values (unknown).
Disparity disparityFromTruth(const cv::Mat& truth);

}  // namespace stereoisp
