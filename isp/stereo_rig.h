#pragma once
// The geometry of a two-camera rig as a value type: each camera's intrinsics and lens
// distortion in its native (sensor) frame, and the rectification that makes the epipolar lines
// horizontal (OpenCV / ROS conventions: R_i rotates native camera i into the rectified frame,
// P_i projects rectified points to rectified pixels). Everything the matcher, the warp and a
// subscriber computing depth need.

#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace stereoisp {

struct CameraGeometry {
    cv::Matx33d K = cv::Matx33d::eye();  // native intrinsics
    std::vector<double> distortion;      // OpenCV order: k1 k2 p1 p2 [k3 [k4 k5 k6]]
    std::string distortionModel = "plumb_bob";  // "plumb_bob" (5) or "rational_polynomial" (8)
    cv::Matx33d R = cv::Matx33d::eye();  // native -> rectified rotation
    cv::Matx34d P;                       // rectified projection; P(0,3) = -fx * baseline for the secondary
};

struct StereoRig {
    cv::Size imageSize;
    CameraGeometry primary, secondary;
    // The relative pose when known (OpenCV's stereoCalibrate: x2 = R x1 + T), metres.
    std::optional<cv::Matx33d> R;
    std::optional<cv::Vec3d> T;

    // The rectified camera model: depth = focal * baseline / (disparity + doffs).
    double focal() const { return primary.P(0, 0); }
    double baseline() const;  // metres, from the secondary's P
    double cx() const { return primary.P(0, 2); }
    double cy() const { return primary.P(1, 2); }
    double doffs() const { return secondary.P(0, 2) - primary.P(0, 2); }
};

// Throws std::invalid_argument naming the problem: non-finite or singular matrices, an
// unknown distortion model or the wrong number of coefficients, a zero size or baseline,
// rectified rows that differ between the cameras.
void validateRig(const StereoRig& rig);

// The rig from OpenCV's stereo calibration (M1 D1 M2 D2 R T): rectification by
// cv::stereoRectify (CALIB_ZERO_DISPARITY, no scaling: alpha 0).
StereoRig rigFromStereoCalibration(const cv::Size& size, const cv::Matx33d& K1, const std::vector<double>& D1,
                                   const cv::Matx33d& K2, const std::vector<double>& D2, const cv::Matx33d& R,
                                   const cv::Vec3d& T);

// Test data with a known answer: a realistic unrectified rig around a rectified model (lens
// distortion, a rotation between the cameras about all three axes, a focal difference,
// principal points off centre). The rectified projection refers to a canvas `margin` pixels
// larger than the sensor on every side (see rectifiedCanvas in isp/rectification.h).
struct RealisticRigOptions {
    cv::Size size{312, 248};
    double focal = 700;            // rectified, pixels
    double k1 = -0.2;              // the secondary's is 0.9 k1
    double rotationDeg = 1.5;      // between the cameras
    double focalDifference = 0.01;
    double baseline = 0.1;         // metres
    double margin = 14;
};
StereoRig realisticRig(const RealisticRigOptions& options);

// A rig that is rectified already (identity rotations, no distortion), for tests and for
// datasets whose pairs come rectified.
StereoRig rectifiedRig(const cv::Size& size, double focal, double baseline, double cx, double cy);

}  // namespace stereoisp
