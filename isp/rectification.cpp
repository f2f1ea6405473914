#include "isp/rectification.h"

#include <cmath>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "isp/warp.h"

namespace stereoisp {
namespace {

const CameraGeometry& cameraOf(const StereoRig& rig, int camera) { return camera == 0 ? rig.primary : rig.secondary; }

// For every native pixel of `camera`, its coordinates in that camera's rectified image.
cv::Mat nativeToRectified(const StereoRig& rig, int camera) {
    const CameraGeometry& c = cameraOf(rig, camera);
    const cv::Size size = rig.imageSize;
    std::vector<cv::Point2f> native;
    native.reserve(static_cast<std::size_t>(size.area()));
    for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x) native.emplace_back(static_cast<float>(x), static_cast<float>(y));
    std::vector<cv::Point2f> rectified;
    cv::undistortPoints(native, rectified, cv::Mat(c.K), c.distortion, cv::Mat(c.R), cv::Mat(c.P),
                        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 20, 1e-4));
    cv::Mat map(size, CV_32FC2);
    std::copy(rectified.begin(), rectified.end(), map.begin<cv::Point2f>());
    return map;
}

}  // namespace

StereoRectifier::StereoRectifier(const StereoRig& rig) : rig_(rig) {
    validateRig(rig_);
    const cv::Size full = rig_.imageSize;
    // The rectified frame is the sensor's size; shifting both cameras' principal points alike
    // leaves every disparity unchanged, so centre the primary's view in it.
    const cv::Mat seen = nativeToRectified(rig_, 0);
    double minX = 1e9, maxX = -1e9, minY = 1e9, maxY = -1e9;
    for (int y = 0; y < seen.rows; ++y)
        for (int x = 0; x < seen.cols; ++x) {
            const cv::Point2f p = seen.at<cv::Point2f>(y, x);
            minX = std::min<double>(minX, p.x), maxX = std::max<double>(maxX, p.x);
            minY = std::min<double>(minY, p.y), maxY = std::max<double>(maxY, p.y);
        }
    const double shiftX = (full.width - 1) / 2.0 - (minX + maxX) / 2, shiftY = (full.height - 1) / 2.0 - (minY + maxY) / 2;
    for (CameraGeometry* c : {&rig_.primary, &rig_.secondary}) {
        c->P(0, 2) += shiftX;
        c->P(1, 2) += shiftY;
    }
    shift_ = {shiftX, shiftY};
    const cv::Size half(full.width / 2, full.height / 2);
    for (int camera = 0; camera < 2; ++camera) {
        const CameraGeometry& c = cameraOf(rig_, camera);
        // Binned pixel u covers full-resolution pixels 2u and 2u + 1: its centre is 2u + 0.5.
        const cv::Matx33d binnedP(c.P(0, 0) / 2, c.P(0, 1) / 2, (c.P(0, 2) - 0.5) / 2, 0, c.P(1, 1) / 2,
                                  (c.P(1, 2) - 0.5) / 2, 0, 0, 1);
        cv::Mat mapX, mapY;
        cv::initUndistortRectifyMap(cv::Mat(c.K), c.distortion, cv::Mat(c.R), cv::Mat(binnedP), half, CV_32FC1, mapX, mapY);
        binnedMapX_[camera] = (mapX - 0.5) * 0.5;  // native full-resolution -> native binned
        binnedMapY_[camera] = (mapY - 0.5) * 0.5;
        const cv::Mat& x = binnedMapX_[camera];
        const cv::Mat& y = binnedMapY_[camera];
        binnedCoverage_[camera] = (x >= 0) & (x <= half.width - 1) & (y >= 0) & (y <= half.height - 1);
    }
    primaryToRectified_ = nativeToRectified(rig_, 0);
    nearestRectified_.create(full, CV_32SC1);
    for (int y = 0; y < full.height; ++y) {
        const cv::Point2f* r = primaryToRectified_.ptr<cv::Point2f>(y);
        int32_t* index = nearestRectified_.ptr<int32_t>(y);
        for (int x = 0; x < full.width; ++x) {
            const int u = static_cast<int>(std::lround(r[x].x)), v = static_cast<int>(std::lround(r[x].y));
            index[x] = u >= 0 && v >= 0 && u < full.width && v < full.height ? v * full.width + u : -1;
        }
    }
    const CameraGeometry& s = rig_.secondary;
    const cv::Matx33d sP(s.P(0, 0), s.P(0, 1), s.P(0, 2), s.P(1, 0), s.P(1, 1), s.P(1, 2), 0, 0, 1);
    cv::initUndistortRectifyMap(cv::Mat(s.K), s.distortion, cv::Mat(s.R), cv::Mat(sP), full, CV_32FC2,
                                secondaryFromRectified_, cv::noArray());
    const CameraGeometry& p = rig_.primary;
    const cv::Matx33d pP(p.P(0, 0), p.P(0, 1), p.P(0, 2), p.P(1, 0), p.P(1, 1), p.P(1, 2), 0, 0, 1);
    cv::initUndistortRectifyMap(cv::Mat(p.K), p.distortion, cv::Mat(p.R), cv::Mat(pP), full, CV_32FC2,
                                primaryFromRectified_, cv::noArray());
}

cv::Mat StereoRectifier::rectifyBinned(const cv::Mat& nativeBinned, int camera) const {
    cv::Mat out;
    cv::remap(nativeBinned, out, binnedMapX_[camera], binnedMapY_[camera], cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    return out;
}

cv::Mat StereoRectifier::rectifyPrimary(const cv::Mat& native) const {
    cv::Mat out;
    cv::remap(native, out, primaryFromRectified_, cv::noArray(), cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar::all(0));
    return out;
}

cv::Mat StereoRectifier::toRectifierFrame(const cv::Mat& calibrationFrame) const {
    const cv::Matx23d move(1, 0, shift_.x, 0, 1, shift_.y);
    cv::Mat out;
    cv::warpAffine(calibrationFrame, out, move, rig_.imageSize, cv::INTER_NEAREST, cv::BORDER_CONSTANT, cv::Scalar::all(0));
    return out;
}

Disparity StereoRectifier::toPrimaryNative(const Disparity& rectified) const {
    // A gather through the nearest-pixel index computed once: no coordinates per frame.
    const cv::Size size = rig_.imageSize;
    CV_Assert(rectified.values.size() == size && rectified.values.isContinuous() && rectified.valid.isContinuous());
    Disparity out{cv::Mat(size, CV_32FC1), cv::Mat(size, CV_8UC1), {}};
    const bool measured = !rectified.measured.empty();
    if (measured) out.measured.create(size, CV_8UC1);
    const float* values = rectified.values.ptr<float>();
    const uint8_t* valid = rectified.valid.ptr<uint8_t>();
    const uint8_t* known = measured ? rectified.measured.ptr<uint8_t>() : nullptr;
    const int32_t* index = nearestRectified_.ptr<int32_t>();
    float* outValues = out.values.ptr<float>();
    uint8_t* outValid = out.valid.ptr<uint8_t>();
    uint8_t* outMeasured = measured ? out.measured.ptr<uint8_t>() : nullptr;
    for (int i = 0; i < size.area(); ++i) {
        const int32_t k = index[i];
        outValues[i] = k >= 0 ? values[k] : 0.f;
        outValid[i] = k >= 0 ? valid[k] : 0;
        if (measured) outMeasured[i] = k >= 0 ? known[k] : 0;
    }
    return out;
}

cv::Mat StereoRectifier::secondaryCoordinates(const Disparity& rectified, cv::Mat& valid, cv::Mat& measured) const {
    const Disparity native = toPrimaryNative(rectified);
    const cv::Size size = rig_.imageSize;
    // Where each primary pixel's match lies in the secondary's rectified image, and there in
    // its native frame: the rectified-to-native map sampled bilinearly, in the same pass.
    cv::Mat coordinates(size, CV_32FC2);
    const float maxX = static_cast<float>(size.width - 1), maxY = static_cast<float>(size.height - 1);
    for (int y = 0; y < size.height; ++y) {
        const cv::Point2f* r = primaryToRectified_.ptr<cv::Point2f>(y);
        const float* d = native.values.ptr<float>(y);
        const uint8_t* ok = native.valid.ptr<uint8_t>(y);
        cv::Point2f* out = coordinates.ptr<cv::Point2f>(y);
        for (int x = 0; x < size.width; ++x) {
            const float tx = r[x].x - d[x], ty = r[x].y;
            if (!ok[x] || !(tx >= 0.f && ty >= 0.f && tx < maxX && ty < maxY)) {
                out[x] = {-1e6f, -1e6f};
                continue;
            }
            const int u = static_cast<int>(tx), v = static_cast<int>(ty);
            const float fx = tx - static_cast<float>(u), fy = ty - static_cast<float>(v);
            const cv::Point2f* row0 = secondaryFromRectified_.ptr<cv::Point2f>(v) + u;
            const cv::Point2f* row1 = secondaryFromRectified_.ptr<cv::Point2f>(v + 1) + u;
            out[x] = (row0[0] * (1.f - fx) + row0[1] * fx) * (1.f - fy) + (row1[0] * (1.f - fx) + row1[1] * fx) * fy;
        }
    }
    valid = native.valid;
    measured = native.measured;
    return coordinates;
}

WarpedView warpThroughRectification(const cv::Mat& secondaryMosaic, const Disparity& rectifiedDisparity,
                                    const StereoRectifier& rectifier, const BayerFormat& format) {
    return rectifier.warp(secondaryMosaic, maskOccluded(rectifiedDisparity), format);
}

WarpedView StereoRectifier::warp(const cv::Mat& secondaryMosaic, const Disparity& rectified, const BayerFormat& format) const {
    const cv::Size size = rig_.imageSize;
    CV_Assert(rectified.values.size() == size && rectified.values.isContinuous() && rectified.valid.isContinuous());
    const float* values = rectified.values.ptr<float>();
    const uint8_t* valid = rectified.valid.ptr<uint8_t>();
    const float maxX = static_cast<float>(size.width - 1), maxY = static_cast<float>(size.height - 1);
    cv::Mat measured;
    if (!rectified.measured.empty()) measured = toPrimaryNative(rectified).measured;
    // One pass per sample: the nearest rectified disparity, the match's rectified position, and
    // the rectified-to-native map of the secondary sampled there bilinearly.
    return warpPlanesFrom(secondaryMosaic, format, measured, [&](int x, int y, float& sx, float& sy) {
        const int32_t k = nearestRectified_.at<int32_t>(y, x);
        if (k < 0 || !valid[k]) return false;
        const cv::Point2f r = primaryToRectified_.at<cv::Point2f>(y, x);
        const float tx = r.x - values[k], ty = r.y;
        if (!(tx >= 0.f && ty >= 0.f && tx < maxX && ty < maxY)) return false;
        const int u = static_cast<int>(tx), v = static_cast<int>(ty);
        const float fx = tx - static_cast<float>(u), fy = ty - static_cast<float>(v);
        const cv::Point2f* row0 = secondaryFromRectified_.ptr<cv::Point2f>(v) + u;
        const cv::Point2f* row1 = secondaryFromRectified_.ptr<cv::Point2f>(v + 1) + u;
        const cv::Point2f s = (row0[0] * (1.f - fx) + row0[1] * fx) * (1.f - fy) + (row1[0] * (1.f - fx) + row1[1] * fx) * fy;
        sx = s.x, sy = s.y;
        return true;
    });
}

cv::Size rectifiedCanvas(const StereoRig& rig) {
    return {static_cast<int>(std::lround(2 * rig.primary.P(0, 2) + 1)), static_cast<int>(std::lround(2 * rig.primary.P(1, 2) + 1))};
}

cv::Mat nativeFromRectified(const cv::Mat& rectified, const StereoRig& rig, int camera, bool nearest, cv::Mat* inside) {
    const cv::Mat map = nativeToRectified(rig, camera);
    cv::Mat out;
    cv::remap(rectified, out, map, cv::noArray(), nearest ? cv::INTER_NEAREST : cv::INTER_LINEAR, cv::BORDER_CONSTANT,
              cv::Scalar::all(0));
    if (inside) {
        inside->create(rig.imageSize, CV_8UC1);
        for (int y = 0; y < map.rows; ++y)
            for (int x = 0; x < map.cols; ++x) {
                const cv::Point2f p = map.at<cv::Point2f>(y, x);
                inside->at<uint8_t>(y, x) =
                    p.x >= 0 && p.y >= 0 && p.x <= rectified.cols - 1 && p.y <= rectified.rows - 1 ? 255 : 0;
            }
    }
    return out;
}

}  // namespace stereoisp
