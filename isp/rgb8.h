#pragma once
// 8-bit RGB and float RGB, as published images and PROTOCOL.md's metrics both quantise.

#include <opencv2/core.hpp>

namespace stereoisp {

// round(clip(x, 0, 1) * 255): CV_32FC3 in, CV_8UC3 out.
inline cv::Mat toRgb8(const cv::Mat& rgbFloat) {
    CV_Assert(rgbFloat.type() == CV_32FC3);
    cv::Mat out;
    rgbFloat.convertTo(out, CV_8UC3, 255.0);  // saturate_cast rounds and clips
    return out;
}

// CV_8UC3 -> CV_32FC3 in [0, 1].
inline cv::Mat toRgbFloat(const cv::Mat& rgb8) {
    CV_Assert(rgb8.type() == CV_8UC3);
    cv::Mat out;
    rgb8.convertTo(out, CV_32FC3, 1.0 / 255.0);
    return out;
}

}  // namespace stereoisp
