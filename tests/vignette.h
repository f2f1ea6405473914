#pragma once
// A lens's shading for tests: the cos^4-like fall-off 1 / (1 + s r^2)^2 (r = 1 half the width
// from the centre), a little stronger in red and weaker in blue, as microlenses and IR
// filters make it; about half the light reaches a 4:3 frame's corners.

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"

namespace stereoisp::fixtures {

inline double vignette(int colour, double x, double y, cv::Size size) {
    const double strength[3] = {0.36, 0.30, 0.25};
    const double half = 0.5 * size.width, dx = (x + 0.5 - half) / half, dy = (y + 0.5 - 0.5 * size.height) / half;
    const double r = 1 + strength[colour] * (dx * dx + dy * dy);
    return 1 / (r * r);
}

// Each sample of a linear mosaic darkened by the vignette of its CFA colour.
inline cv::Mat vignetted(const cv::Mat& mosaic, const BayerFormat& format) {
    cv::Mat out(mosaic.size(), CV_32FC1);
    for (int y = 0; y < mosaic.rows; ++y)
        for (int x = 0; x < mosaic.cols; ++x)
            out.at<float>(y, x) = static_cast<float>(
                mosaic.at<float>(y, x) * vignette(static_cast<int>(format.colourAt(x, y)), x, y, mosaic.size()));
    return out;
}

}  // namespace stereoisp::fixtures
