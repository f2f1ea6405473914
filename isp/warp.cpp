#include "isp/warp.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "isp/mosaic.h"

namespace stereoisp {

namespace {

// maskOccluded for one row: `visible[x]` is 1 where the pixel is valid and not hidden.
void occlusionMaskOfRow(const float* d, const uint8_t* ok, int width, float tolerance, uint8_t* visible) {
    // Scanning from the right: a pixel whose secondary position lies right of where a
    // pixel further right already landed is behind that (nearer) surface.
    float leftmostLanding = std::numeric_limits<float>::infinity();
    for (int x = width - 1; x >= 0; --x) {
        visible[x] = 0;
        if (!ok[x]) continue;
        const float landing = static_cast<float>(x) - d[x];
        visible[x] = landing > leftmostLanding + tolerance ? 0 : 1;
        leftmostLanding = std::min(leftmostLanding, landing);
    }
}

}  // namespace

Disparity maskOccluded(const Disparity& disparity, float tolerance) {
    CV_Assert(disparity.values.type() == CV_32FC1 && disparity.valid.type() == CV_8UC1 &&
              disparity.valid.size() == disparity.values.size());
    Disparity out{disparity.values, cv::Mat(disparity.valid.size(), CV_8UC1), disparity.measured};
    for (int y = 0; y < out.values.rows; ++y) {
        uint8_t* ok = out.valid.ptr<uint8_t>(y);
        occlusionMaskOfRow(disparity.values.ptr<float>(y), disparity.valid.ptr<uint8_t>(y), out.values.cols, tolerance, ok);
        for (int x = 0; x < out.values.cols; ++x) ok[x] = ok[x] ? 255 : 0;
    }
    return out;
}

// In every 2x2 CFA a colour keeps to one column parity within a row, so the order itself is
// not needed here.
WarpedView warpToPrimary(const cv::Mat& secondaryMosaic, const Disparity& disparity, const BayerFormat& /*format*/) {
    CV_Assert(secondaryMosaic.type() == CV_32FC1 && disparity.values.type() == CV_32FC1 &&
              disparity.values.size() == secondaryMosaic.size() && disparity.valid.type() == CV_8UC1 &&
              disparity.valid.size() == secondaryMosaic.size() && secondaryMosaic.cols % 2 == 0 &&
              secondaryMosaic.rows % 2 == 0);
    // One pass per row, straight from and to the full-resolution mosaics: every pixel reads
    // only its own row and CFA phase (rectified pair, colours kept apart), so no plane packing,
    // maps or remap are needed (17 -> 6 ms CPU per 1280x720 frame, NOTES.md session 8).
    const int width = secondaryMosaic.cols;
    const int planeWidth = width / 2;
    WarpedView out;
    out.mosaic.create(secondaryMosaic.size(), CV_32FC1);
    out.valid.create(secondaryMosaic.size(), CV_8UC1);
    out.noiseScale.create(secondaryMosaic.size(), CV_32FC1);
    cv::parallel_for_(cv::Range(0, secondaryMosaic.rows), [&](const cv::Range& rows) {
        std::vector<uint8_t> visible(static_cast<std::size_t>(width));
        for (int y = rows.start; y < rows.end; ++y) {
            const float* d = disparity.values.ptr<float>(y);
            const uint8_t* ok = disparity.valid.ptr<uint8_t>(y);
            occlusionMaskOfRow(d, ok, width, kOcclusionTolerance, visible.data());
            const float* source = secondaryMosaic.ptr<float>(y);
            float* mosaic = out.mosaic.ptr<float>(y);
            uint8_t* valid = out.valid.ptr<uint8_t>(y);
            float* scale = out.noiseScale.ptr<float>(y);
            for (int x = 0; x < width; ++x) {
                // Plane column u = (x - phase) / 2 samples its match at u - d / 2, between the
                // same-colour samples `phase + 2 * floor` and the next.
                const int phase = x & 1;
                const float sourceU = static_cast<float>(x >> 1) - 0.5f * d[x];
                const bool inside = visible[x] && sourceU >= 0.f && sourceU <= static_cast<float>(planeWidth - 1);
                const float whole = std::floor(sourceU);
                const float t = sourceU - whole;
                scale[x] = t * t + (1.f - t) * (1.f - t);
                valid[x] = inside ? 255 : 0;
                if (!inside) {
                    mosaic[x] = 0.f;
                    continue;
                }
                const int u0 = static_cast<int>(whole), u1 = std::min(u0 + 1, planeWidth - 1);
                mosaic[x] = (1.f - t) * source[2 * u0 + phase] + t * source[2 * u1 + phase];
            }
        }
    });
    if (!disparity.measured.empty()) out.measured = disparity.measured & out.valid;
    return out;
}

WarpedView warpByCoordinates(const cv::Mat& secondaryMosaic, const cv::Mat& coordinates, const cv::Mat& valid,
                             const cv::Mat& measured, const BayerFormat& format) {
    CV_Assert(coordinates.type() == CV_32FC2 && coordinates.size() == secondaryMosaic.size() && valid.type() == CV_8UC1);
    return warpPlanesFrom(secondaryMosaic, format, measured, [&](int x, int y, float& sx, float& sy) {
        if (!valid.at<uint8_t>(y, x)) return false;
        const cv::Point2f c = coordinates.at<cv::Point2f>(y, x);
        sx = c.x, sy = c.y;
        return true;
    });
}

Disparity disparityFromTruth(const cv::Mat& truth) {
    CV_Assert(truth.type() == CV_32FC1);
    Disparity out;
    out.values = cv::Mat::zeros(truth.size(), CV_32FC1);
    out.valid = cv::Mat::zeros(truth.size(), CV_8UC1);
    for (int y = 0; y < truth.rows; ++y) {
        const float* in = truth.ptr<float>(y);
        float* values = out.values.ptr<float>(y);
        uint8_t* valid = out.valid.ptr<uint8_t>(y);
        for (int x = 0; x < truth.cols; ++x) {
            if (std::isfinite(in[x]) && in[x] >= 0.f) {
                values[x] = in[x];
                valid[x] = 255;
            }
        }
    }
    return out;
}

}  // namespace stereoisp
