#pragma once
#include <opencv2/core.hpp>

#include "isp/bayer_format.h"

namespace stereoisp {

// Bilinear demosaic of a normalised mosaic (CV_32FC1) into RGB (CV_32FC3). Works as a
// normalised convolution (filtered samples / filtered mask), so borders need no special case.
cv::Mat demosaicBilinear(const cv::Mat& mosaic, const BayerFormat& format);

}  // namespace stereoisp
