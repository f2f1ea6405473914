#include "isp/warp.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

#include "isp/mosaic.h"

namespace stereoisp {

Disparity maskOccluded(const Disparity& disparity, float tolerance) {
    CV_Assert(disparity.values.type() == CV_32FC1 && disparity.valid.type() == CV_8UC1 &&
              disparity.valid.size() == disparity.values.size());
    Disparity out{disparity.values, disparity.valid.clone(), disparity.measured};
    for (int y = 0; y < out.values.rows; ++y) {
        const float* d = out.values.ptr<float>(y);
        uint8_t* ok = out.valid.ptr<uint8_t>(y);
        // Scanning from the right: a pixel whose secondary position lies right of where a
        // pixel further right already landed is behind that (nearer) surface.
        float leftmostLanding = std::numeric_limits<float>::infinity();
        for (int x = out.values.cols - 1; x >= 0; --x) {
            if (!ok[x]) continue;
            const float landing = static_cast<float>(x) - d[x];
            if (landing > leftmostLanding + tolerance) ok[x] = 0;
            leftmostLanding = std::min(leftmostLanding, landing);
        }
    }
    return out;
}

WarpedView warpToPrimary(const cv::Mat& secondaryMosaic, const Disparity& unmasked,
                         const BayerFormat& format) {
    CV_Assert(secondaryMosaic.type() == CV_32FC1 && unmasked.values.type() == CV_32FC1 &&
              unmasked.values.size() == secondaryMosaic.size() && unmasked.valid.type() == CV_8UC1);
    const Disparity disparity = maskOccluded(unmasked);
    const BayerPlanes source = packPlanes(secondaryMosaic, format);
    const int w = source[0].cols, h = source[0].rows;
    BayerPlanes warped, validPlanes, scalePlanes;
    cv::Mat mapX(h, w, CV_32FC1), mapY(h, w, CV_32FC1);
    for (int p = 0; p < kBayerPlanes; ++p) {
        const PlaneOffset offset = format.planeOffset(static_cast<BayerPlane>(p));
        validPlanes[p].create(h, w, CV_32FC1);
        scalePlanes[p].create(h, w, CV_32FC1);
        for (int v = 0; v < h; ++v) {
            const float* d = disparity.values.ptr<float>(2 * v + offset.y) + offset.x;
            const uint8_t* ok = disparity.valid.ptr<uint8_t>(2 * v + offset.y) + offset.x;
            float* mx = mapX.ptr<float>(v);
            float* my = mapY.ptr<float>(v);
            float* valid = validPlanes[p].ptr<float>(v);
            float* scale = scalePlanes[p].ptr<float>(v);
            for (int u = 0; u < w; ++u) {
                // Full-resolution x - d, expressed in plane columns: (2u + ox - d - ox) / 2.
                const float sourceU = static_cast<float>(u) - 0.5f * d[2 * u];
                const bool inside = ok[2 * u] && sourceU >= 0.f && sourceU <= static_cast<float>(w - 1);
                mx[u] = inside ? sourceU : -1.f;
                my[u] = static_cast<float>(v);
                valid[u] = inside ? 1.f : 0.f;
                const float t = sourceU - std::floor(sourceU);
                scale[u] = t * t + (1.f - t) * (1.f - t);
            }
        }
        cv::remap(source[p], warped[p], mapX, mapY, cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
    }
    WarpedView out;
    out.mosaic = unpackPlanes(warped, format);
    unpackPlanes(validPlanes, format).convertTo(out.valid, CV_8U, 255.0);
    out.noiseScale = unpackPlanes(scalePlanes, format);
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
