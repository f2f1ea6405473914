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
    }
    primaryToRectified_ = nativeToRectified(rig_, 0);
    const CameraGeometry& s = rig_.secondary;
    const cv::Matx33d sP(s.P(0, 0), s.P(0, 1), s.P(0, 2), s.P(1, 0), s.P(1, 1), s.P(1, 2), 0, 0, 1);
    cv::initUndistortRectifyMap(cv::Mat(s.K), s.distortion, cv::Mat(s.R), cv::Mat(sP), full, CV_32FC2,
                                secondaryFromRectified_, cv::noArray());
}

cv::Mat StereoRectifier::rectifyBinned(const cv::Mat& nativeBinned, int camera) const {
    cv::Mat out;
    cv::remap(nativeBinned, out, binnedMapX_[camera], binnedMapY_[camera], cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    return out;
}

cv::Mat StereoRectifier::toRectifierFrame(const cv::Mat& calibrationFrame) const {
    const cv::Matx23d move(1, 0, shift_.x, 0, 1, shift_.y);
    cv::Mat out;
    cv::warpAffine(calibrationFrame, out, move, rig_.imageSize, cv::INTER_NEAREST, cv::BORDER_CONSTANT, cv::Scalar::all(0));
    return out;
}

Disparity StereoRectifier::toPrimaryNative(const Disparity& rectified) const {
    Disparity out;
    cv::remap(rectified.values, out.values, primaryToRectified_, cv::noArray(), cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
    cv::remap(rectified.valid, out.valid, primaryToRectified_, cv::noArray(), cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
    if (!rectified.measured.empty())
        cv::remap(rectified.measured, out.measured, primaryToRectified_, cv::noArray(), cv::INTER_NEAREST,
                  cv::BORDER_CONSTANT, 0);
    return out;
}

cv::Mat StereoRectifier::secondaryCoordinates(const Disparity& rectified, cv::Mat& valid, cv::Mat& measured) const {
    const Disparity native = toPrimaryNative(rectified);
    const cv::Size size = rig_.imageSize;
    // Where each primary pixel's match lies in the secondary's rectified image...
    cv::Mat target(size, CV_32FC2);
    for (int y = 0; y < size.height; ++y) {
        const cv::Point2f* r = primaryToRectified_.ptr<cv::Point2f>(y);
        const float* d = native.values.ptr<float>(y);
        cv::Point2f* t = target.ptr<cv::Point2f>(y);
        for (int x = 0; x < size.width; ++x) t[x] = {r[x].x - d[x], r[x].y};
    }
    // ... and there in its native frame.
    cv::Mat coordinates;
    cv::remap(secondaryFromRectified_, coordinates, target, cv::noArray(), cv::INTER_LINEAR, cv::BORDER_CONSTANT,
              cv::Scalar(-1e6, -1e6));
    valid = native.valid;
    measured = native.measured;
    return coordinates;
}

WarpedView warpThroughRectification(const cv::Mat& secondaryMosaic, const Disparity& rectifiedDisparity,
                                    const StereoRectifier& rectifier, const BayerFormat& format) {
    cv::Mat valid, measured;
    const cv::Mat coordinates = rectifier.secondaryCoordinates(maskOccluded(rectifiedDisparity), valid, measured);
    return warpByCoordinates(secondaryMosaic, coordinates, valid, measured, format);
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
