#pragma once
// From a sensor's linear raw to display sRGB, the stages of a camera pipeline (PROTOCOL.md
// section 6, after Brooks et al. 2019): white balance on the mosaic, then after restoration
// the colour correction from camera RGB to linear sRGB, gamma 1/2.2 and a global smoothstep
// tone curve. Each stage is a plain function on cv::Mat; the metadata is a value type.

#include <array>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/noise.h"

namespace stereoisp {

struct ColourMetadata {
    std::array<double, 3> whiteBalance{1, 1, 1};  // gains on camera R, G, B
    cv::Matx33d cameraToSrgb = cv::Matx33d::eye();  // white-balanced camera RGB -> linear sRGB
    bool estimated = false;                       // the gains came from automatic white balance
    bool lensShading = false;                     // corrected for the lens's shading (isp/lens_shading.h)
    double colourTemperature = 0;                 // K: the light a sensor tuning chose the matrix for; 0 = none
    bool linearOutput = false;                    // the output is linear sRGB (no gamma, no tone)
    bool secondaryLensShading = false;            // a fused view brought to the primary lens's shading
};

// Each sample times the gain of its CFA colour.
cv::Mat whiteBalanceMosaic(const cv::Mat& mosaic, const BayerFormat& format, const std::array<double, 3>& gains);

// Linear camera RGB (CV_32FC3, white balanced) -> display sRGB in [0, 1]: colour matrix,
// clip, gamma 1/2.2, smoothstep 3x^2 - 2x^3.
cv::Mat cameraToDisplay(const cv::Mat& cameraRgb, const cv::Matx33d& cameraToSrgb);
// The same with per-pixel gains on camera RGB first (CV_32FC3 of the frame's size: a lens
// shading map, isp/lens_shading.h), in the same pass; empty gains: none.
cv::Mat cameraToDisplay(const cv::Mat& cameraRgb, const cv::Matx33d& cameraToSrgb, const cv::Mat& gains);
// For machine vision that wants light in proportion (photometry, its own tone): the gains and
// the colour matrix alone, clipped to [0, 1]: linear sRGB primaries, no gamma, no tone curve.
cv::Mat cameraToLinearSrgb(const cv::Mat& cameraRgb, const cv::Matx33d& cameraToSrgb, const cv::Mat& gains);

// The network domain for linear input: the white-balanced mosaic gamma-encoded (x^(1/2.2)),
// where the sRGB-mosaic networks were trained, with the noise carried through the gamma
// (delta method at the mosaic's mean level, green's gain: shot noise is nearly stabilised by
// the gamma, so the result is mostly the constant term). And the way back to linear.
cv::Mat gammaEncode(const cv::Mat& linear);
cv::Mat gammaDecode(const cv::Mat& encoded);
NoiseParams noiseAfterGamma(const NoiseParams& linear, double meanSignal, double gain);

// Mean CIEDE2000 colour difference between two sRGB images in [0, 1] (D65).
double meanCiede2000(const cv::Mat& srgbA, const cv::Mat& srgbB);
// CIEDE2000 of two CIELAB colours (Sharma, Wu and Dalal 2005).
double ciede2000(const cv::Vec3d& lab1, const cv::Vec3d& lab2);

}  // namespace stereoisp
