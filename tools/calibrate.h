#pragma once
// `stereoisp calibrate`: stereo calibration of a rig from a recording of a chessboard.

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "isp/stereo_rig.h"

namespace stereoisp {

struct CalibrateOptions {
    std::string recording;
    cv::Size board;         // chessboard: inner corners, columns x rows
    cv::Size charuco;       // or a ChArUco board: squares, columns x rows (then `board` is unused)
    double squareM = 0;     // square side, metres
    double markerM = 0;     // ChArUco marker side, metres
    std::string dictionary = "DICT_5X5_100";  // ChArUco marker dictionary
    std::string out;        // OpenCV calibration file
    std::string ros;        // "LEFT,RIGHT", optional
    std::string dump;       // folder for the grey views with the corners found drawn, optional
    int minViews = 8;       // fewer boards found: refused
    double outlierFactor = 2.0;  // views whose error exceeds this x the median are dropped
};

struct CalibrationReport {
    StereoRig rig;
    double rms = 0;                        // stereo reprojection error, pixels
    std::vector<int> views;                // records used
    std::vector<double> viewErrors;        // per used view, pixels
    std::vector<int> dropped;              // records whose error was an outlier
    int found = 0, searched = 0;           // boards found in both views / records read
    double coverage[2] = {0, 0};           // share of a 6x4 grid of image cells the corners touched
};

// Throws std::runtime_error naming the recording and the problem (too few boards, ...).
CalibrationReport calibrateRig(const CalibrateOptions& options);

// The ArUco dictionary by OpenCV's name ("DICT_5X5_100", ...); -1 when unknown.
int arucoDictionary(const std::string& name);

}  // namespace stereoisp
