#pragma once
// Stereo calibration in the formats users already have:
//   - a ROS camera_info YAML pair (left, right), as `camera_calibration` writes it in stereo
//     mode: image size, camera_matrix, distortion_model (plumb_bob, rational_polynomial),
//     distortion_coefficients, rectification_matrix, projection_matrix;
//   - an OpenCV stereo calibration file (cv::FileStorage YAML or XML) with M1 D1 M2 D2 R T and
//     optionally R1 R2 P1 P2 (else rectified by cv::stereoRectify) and image_width/image_height.

#include <stdexcept>
#include <string>

#include <opencv2/core.hpp>

#include "isp/stereo_rig.h"

namespace stereoisp {

// A calibration that cannot be used; the message names the file and the problem.
class CalibrationError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

// "FILE" (OpenCV) or "LEFT,RIGHT" (ROS pair). `sensorSize` (if not empty) is the size the
// calibration must describe; a file without a size takes it.
StereoRig readCalibration(const std::string& spec, const cv::Size& sensorSize = {});

// Writes FILE as an OpenCV stereo calibration (XML when FILE ends in .xml, else YAML).
void writeOpenCvCalibration(const StereoRig& rig, const std::string& file);
// Writes the ROS camera_info pair.
void writeRosCalibration(const StereoRig& rig, const std::string& left, const std::string& right);

}  // namespace stereoisp
