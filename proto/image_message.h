#pragma once
// cv::Mat <-> stereoisp.v1.Image, for the encodings the schemas use.

#include <string>

#include <opencv2/core.hpp>

#include "stereoisp/v1/common.pb.h"

namespace stereoisp {

// CV_8UC3 -> "rgb8", CV_16UC3 -> "rgb16", CV_32FC1 -> "32FC1", CV_8UC1 -> "mono8",
// CV_16UC1 -> "mono16". Channel order is taken as is (callers hold RGB order).
void encodeImage(const cv::Mat& image, v1::Image& message);

// The inverse; throws std::invalid_argument naming the problem when the encoding is unknown
// or the data does not hold height * step bytes.
cv::Mat decodeImage(const v1::Image& message);

}  // namespace stereoisp
