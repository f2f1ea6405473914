#pragma once
// PROTOCOL's `classic` row: a strong non-learned single-view pipeline. OpenCV's edge-aware
// demosaic on the noisy mosaic, then non-local-means denoising at the known noise level.

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/noise.h"

namespace stereoisp {

// CV_32FC3 RGB. Values are clipped to [0, 1] on the way (OpenCV's methods take 16 and 8 bits).
cv::Mat classicRestore(const cv::Mat& mosaic, const BayerFormat& format, const NoiseParams& noise);

// OpenCV's conversion code for a demosaic of `format` to RGB (its Bayer names count from
// the second row and column, so RGGB is "BayerBG").
int opencvBayerToRgbCode(BayerFormat::Order order, bool edgeAware);

}  // namespace stereoisp
