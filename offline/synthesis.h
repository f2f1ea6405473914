#pragma once
// Raw pairs synthesised from RGB stereo data, PROTOCOL.md section 1.

#include <array>
#include <string>
#include <optional>
#include <random>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/colour_tuning.h"
#include "isp/noise.h"
#include "isp/stereo_rig.h"

namespace stereoisp {

struct NoisyRawPair {
    cv::Mat primary;    // normalised noisy mosaic, CV_32FC1
    cv::Mat secondary;
    NoiseParams noise;
};

// PROTOCOL.md section 6: sRGB images unprocessed into a sensor's linear raw (Brooks et al.
// 2019). One draw of metadata per image (both views share it: one rig).
struct LinearRawMetadata {
    cv::Matx33d rgbToCamera;                    // rows normalised to sum 1
    cv::Matx33d cameraToSrgb;                   // its inverse
    std::array<double, 3> whiteBalance{1, 1, 1};  // red_gain * rgb_gain, rgb_gain, blue_gain * rgb_gain
};
// Draws, in this order: the four XYZ-to-camera weights, rgb_gain, red_gain, blue_gain.
LinearRawMetadata drawLinearRawMetadata(std::mt19937_64& rng);
// A real sensor's camera instead of section 6's random one (`stereoisp fit-awb --tuning`): a light
// drawn uniformly in mired along the tuning's white-point curve and uniformly across it within
// its transverse allowance, the tuning's matrix for that light, and section 6's brightness draw.
LinearRawMetadata drawTunedSensorMetadata(const ColourTuning& tuning, std::mt19937_64& rng);
// Inverse smoothstep, inverse gamma 2.2, rgb2cam, gains divided out with the highlight-
// preserving mask (inflection 0.9), clip to [0, 1]. CV_32FC3 in and out.
cv::Mat unprocessToLinear(const cv::Mat& srgb, const LinearRawMetadata& metadata);

// Section 6's noise conditions: LP<alpha> (photons on the linear mosaic), LREAD (Brooks et
// al.'s shot / read pair, drawn from `rng`), Lclean.
struct LinearCondition {
    std::string name;
    double photons = 0;
    bool shotRead = false;
};
std::optional<LinearCondition> parseLinearCondition(const std::string& text);
NoiseParams linearNoiseFor(const LinearCondition& condition, const cv::Mat& primaryMosaic, std::mt19937_64& rng);

// A sensor tuning's lens (its rpi.alsc tables), to synthesise views through (`synth --lens`,
// `eval --lens`). Throws std::runtime_error naming the file when it has none.
TunedLensShading lensOfTuning(const std::string& nameOrPath);
// Both linear views darkened by a lens's mosaic gains, each where its own pixels lie; before
// their noise, with the photon level set on the unshaded primary (one exposure: the corners get
// fewer photons). Empty gains: no lens.
void shadeThroughLens(cv::Mat& primary, cv::Mat& secondary, const cv::Mat& lensGains);

// A rectified dataset pair as a calibrated rig's native cameras would have seen it.
struct UnrectifiedPair {
    cv::Mat left, right;          // native views, CV_32FC3 (black where they see beyond the data)
    cv::Mat disparity;            // the rectified disparity seen from each primary native pixel,
                                  // non-finite where unknown or outside the data (CV_32FC1)
    cv::Mat rectifiedDisparity;   // the dataset's, cropped to the rig's rectified canvas
    cv::Mat rectifiedLeft, rectifiedRight;  // the dataset's views, cropped likewise
    double outsideShare = 0;      // share of primary native pixels that see beyond the data
};

// Centre-crops the pair to the rig's rectified canvas (rectifiedCanvas) and resamples each
// view into its camera's native frame. Throws std::invalid_argument when the scene is smaller
// than the canvas.
UnrectifiedPair unrectifyPair(const cv::Mat& left, const cv::Mat& right, const cv::Mat& disparity, const StereoRig& rig);

// Crop to even width and height (drop the last row / column).
cv::Mat cropToEven(const cv::Mat& image);

// Mosaics both views with `format`'s CFA and adds independent Poisson-Gaussian noise.
// The photon level is set on the primary's mosaic mean and applied to both views, as one
// gain and exposure would be on a rig; `rng` draws the primary's noise first.
NoisyRawPair synthesiseRawPair(const cv::Mat& primaryRgb, const cv::Mat& secondaryRgb,
                               const BayerFormat& format, const NoiseCondition& condition,
                               std::mt19937_64& rng);

}  // namespace stereoisp
