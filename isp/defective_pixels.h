#pragma once
// Defective pixels: hot and dead samples, a few in every sensor and more with heat, gain and
// age, that differ from all their same-colour neighbours by more than noise ever makes them.
// Left in, the restorers spread each into a coloured blob (the networks never saw one) and the
// matcher and fusion take it for a feature. Corrected on the raw, before anything else, as a
// camera ISP's first stages do (libcamera's DPC): dynamically, so no calibration is needed.

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/noise.h"

namespace stereoisp {

struct DefectCorrection {
    // A sample is defective when it lies above the largest (or below the smallest) of its
    // eight same-colour neighbours, and of its eight adjacent samples of any colour, by more
    // than `sigmas` noise standard deviations at that neighbour's level plus `margin` of white.
    // Fine detail passes: a line of light one pixel wide lights adjacent samples; noise alone
    // crosses 6 sigmas about once in a billion draws. What does not pass: a line one pixel wide
    // of a saturated colour on a dark ground, at the few points where it runs between two
    // samples of its colour (a sharp red line on black lost 4 of ~35 red samples so).
    // `--defect-correction off` keeps such scenes whole.
    double sigmas = 6.0;
    double margin = 0.02;
};

// Replaces, in place, each defective sample of a normalised mosaic (CV_32FC1) by the median of
// its same-colour neighbours; returns how many it replaced. Costs about one pass of 3x3
// minimum and maximum filters over the four CFA planes.
int correctDefectivePixels(cv::Mat& mosaic, const BayerFormat& format, const NoiseParams& noise,
                           const DefectCorrection& options = {});

}  // namespace stereoisp
