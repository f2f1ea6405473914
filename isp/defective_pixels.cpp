#include "isp/defective_pixels.h"

#include <algorithm>
#include <array>
#include <cstdint>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "isp/mosaic.h"

namespace stereoisp {

int correctDefectivePixels(cv::Mat& mosaic, const BayerFormat& format, const NoiseParams& noise,
                           const DefectCorrection& options) {
    CV_Assert(mosaic.type() == CV_32FC1 && mosaic.rows % 2 == 0 && mosaic.cols % 2 == 0);
    const BayerPlanes planes = packPlanes(mosaic, format);
    // The eight neighbours without the sample itself; outside the plane, none (OpenCV's
    // default morphology border leaves missing neighbours out).
    cv::Mat ring = cv::Mat::ones(3, 3, CV_8U);
    ring.at<uint8_t>(1, 1) = 0;
    // Whether `value` lies beyond a neighbour's `bound` by more than sigmas standard deviations
    // of the noise there plus the margin: (d - margin)^2 > sigmas^2 variance, no square root.
    const float margin = static_cast<float>(options.margin), sigmas2 = static_cast<float>(options.sigmas * options.sigmas);
    const float a = static_cast<float>(noise.a), b = static_cast<float>(noise.b);
    auto beyond = [=](float value, float bound) {
        const float excess = std::abs(value - bound) - margin;
        return excess > 0 && excess * excess > sigmas2 * (a * std::max(bound, 0.f) + b);
    };
    // The eight adjacent samples of any colour (read for the rare candidates only): a line of
    // light one pixel wide passes same-colour neighbours by, but never its adjacent samples.
    auto adjacentExtreme = [&](int my, int mx, bool highest) {
        float extreme = highest ? -1e30f : 1e30f;
        for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
                const int yy = my + dy, xx = mx + dx;
                if ((dy || dx) && yy >= 0 && xx >= 0 && yy < mosaic.rows && xx < mosaic.cols) {
                    const float v = mosaic.at<float>(yy, xx);
                    extreme = highest ? std::max(extreme, v) : std::min(extreme, v);
                }
            }
        return extreme;
    };
    int corrected = 0;
    for (int p = 0; p < kBayerPlanes; ++p) {
        const cv::Mat& plane = planes[static_cast<std::size_t>(p)];
        cv::Mat highest, lowest;
        cv::dilate(plane, highest, ring);
        cv::erode(plane, lowest, ring);
        const PlaneOffset offset = format.planeOffset(static_cast<BayerPlane>(p));
        std::vector<uint8_t> candidate(static_cast<std::size_t>(plane.cols));
        for (int y = 0; y < plane.rows; ++y) {
            const float* v = plane.ptr<float>(y);
            const float* high = highest.ptr<float>(y);
            const float* low = lowest.ptr<float>(y);
            const int my = 2 * y + offset.y;
            // A branch-free pass (it vectorises) marks the few samples beyond their neighbours.
            for (int x = 0; x < plane.cols; ++x) {
                const float above = v[x] - high[x] - margin, below = low[x] - v[x] - margin;
                const float varianceHigh = sigmas2 * (a * std::max(high[x], 0.f) + b);
                const float varianceLow = sigmas2 * (a * std::max(low[x], 0.f) + b);
                candidate[static_cast<std::size_t>(x)] = static_cast<uint8_t>(
                    ((above > 0.f) & (above * above > varianceHigh)) | ((below > 0.f) & (below * below > varianceLow)));
            }
            for (int x = 0; x < plane.cols; ++x) {
                if (!candidate[static_cast<std::size_t>(x)]) continue;
                const int mx = 2 * x + offset.x;
                const bool hot = v[x] > high[x] && beyond(v[x], high[x]) && beyond(v[x], adjacentExtreme(my, mx, true));
                const bool dead = v[x] < low[x] && beyond(v[x], low[x]) && beyond(v[x], adjacentExtreme(my, mx, false));
                if (!hot && !dead) continue;
                std::array<float, 8> around;
                int n = 0;
                for (int dy = -1; dy <= 1; ++dy)
                    for (int dx = -1; dx <= 1; ++dx) {
                        const int yy = y + dy, xx = x + dx;
                        if ((dy || dx) && yy >= 0 && xx >= 0 && yy < plane.rows && xx < plane.cols)
                            around[static_cast<std::size_t>(n++)] = plane.at<float>(yy, xx);
                    }
                std::nth_element(around.begin(), around.begin() + n / 2, around.begin() + n);
                mosaic.at<float>(my, mx) = around[static_cast<std::size_t>(n / 2)];
                ++corrected;
            }
        }
    }
    return corrected;
}

}  // namespace stereoisp
