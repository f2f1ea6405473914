#pragma once
// Rectification in the raw domain for a rig whose cameras are not rectified (issue: two
// boards, two lenses, a few tenths of a degree between them).
//
// The primary's samples are never resampled before restoration, so the restorer sees them as
// the sensor took them and the noise model stays exact. Only what needs rectified geometry
// is rectified:
//   - matching runs on the rectified 2x2-binned views (rectifyBinned), giving a disparity in
//     the rectified frame;
//   - the secondary is mapped onto the primary's own sensor grid through the composed map
//     primary native -> rectified -> disparity -> secondary rectified -> secondary native,
//     per CFA plane (warpThroughRectification);
//   - the published disparity is the rectified one seen from each primary pixel
//     (toPrimaryNative), so depth = f * B / (d + doffs) with the rig's rectified model.
// Maps are computed once, in the constructor. Thread rules: const after construction, so
// the match and restore stages may share one.

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/stereo_matcher.h"
#include "isp/stereo_rig.h"

namespace stereoisp {

struct WarpedView;

class StereoRectifier {
public:
    explicit StereoRectifier(const StereoRig& rig);

    // The rig as rectified here: the calibration's, with both principal points shifted alike
    // so that the primary's view is centred in a rectified frame of the sensor's size
    // (disparities are unchanged by that shift).
    const StereoRig& rig() const { return rig_; }
    // Camera 0 (primary) or 1: its native binned image (half resolution, CV_32FC1) resampled
    // onto the rectified binned grid (linear; outside the native frame: the nearest edge).
    cv::Mat rectifyBinned(const cv::Mat& nativeBinned, int camera) const;
    // Where rectifyBinned's output shows camera 0 or 1 rather than its nearest edge: CV_8UC1, 255
    // where the rectified binned pixel comes from inside the native binned frame (computed once).
    const cv::Mat& binnedCoverage(int camera) const { return binnedCoverage_[camera]; }
    // The rectified full-resolution disparity as seen from each primary native pixel.
    Disparity toPrimaryNative(const Disparity& rectified) const;
    // For each primary native pixel, where its match lies in the secondary's native frame
    // (CV_32FC2, full-resolution pixels); `valid` 255 where the disparity there was valid.
    cv::Mat secondaryCoordinates(const Disparity& rectified, cv::Mat& valid, cv::Mat& measured) const;
    // The secondary mosaic on the primary's native grid by a rectified disparity (see
    // warpThroughRectification, which masks occlusions first).
    WarpedView warp(const cv::Mat& secondaryMosaic, const Disparity& rectified, const BayerFormat& format) const;
    // Primary native pixel -> rectified coordinates (CV_32FC2), for tests and tools.
    const cv::Mat& primaryToRectified() const { return primaryToRectified_; }
    // An image of the primary's native geometry (e.g. the restored RGB) in the rectified
    // frame, as ROS stereo_image_proc publishes it (linear; black outside the view).
    cv::Mat rectifyPrimary(const cv::Mat& native) const;
    // A map in the calibration's rectified frame (e.g. a dataset's ground-truth disparity)
    // moved into this rectifier's frame (see rig()); nearest-neighbour, 0 outside.
    cv::Mat toRectifierFrame(const cv::Mat& calibrationFrame) const;

private:
    StereoRig rig_;
    cv::Point2d shift_;                      // rig_'s principal points minus the calibration's
    cv::Mat binnedMapX_[2], binnedMapY_[2];  // rectified binned grid -> native binned
    cv::Mat binnedCoverage_[2];              // see binnedCoverage
    cv::Mat primaryToRectified_;             // full resolution
    cv::Mat nearestRectified_;               // CV_32SC1: index of the nearest rectified pixel, -1 outside
    cv::Mat secondaryFromRectified_;         // rectified secondary grid -> secondary native, full resolution
    cv::Mat primaryFromRectified_;           // rectified primary grid -> primary native, full resolution
};

// The secondary warped onto the primary's native sensor grid through the rig (see above).
// `rectifiedDisparity` is the matcher's, in the rectified frame; occluded pixels are masked
// there first (maskOccluded).
WarpedView warpThroughRectification(const cv::Mat& secondaryMosaic, const Disparity& rectifiedDisparity,
                                    const StereoRectifier& rectifier, const BayerFormat& format);

// Offline (synthesis, evaluation). The rectified image a calibration's projection matrices
// refer to is centred on the primary's rectified principal point: its size.
cv::Size rectifiedCanvas(const StereoRig& rig);

// Offline (synthesis, evaluation): what camera `camera` of the rig sees of a rectified image,
// for each of its native pixels; `inside` (optional) is 255 where that pixel falls inside the
// rectified image. Linear interpolation, or nearest for maps such as disparity.
cv::Mat nativeFromRectified(const cv::Mat& rectified, const StereoRig& rig, int camera, bool nearest = false,
                            cv::Mat* inside = nullptr);

}  // namespace stereoisp
