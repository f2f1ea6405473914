#pragma once
// Stereo matching on raw mosaics: the disparity of the primary (left) view, in pixels of
// the full-resolution raw frame, so that primary pixel x matches secondary pixel x - d.

#include <memory>
#include <string>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/noise.h"

namespace stereoisp {

struct Disparity {
    cv::Mat values;  // CV_32FC1, full resolution, 0 where invalid
    cv::Mat valid;   // CV_8UC1, 255 where `values` holds a disparity
};

struct MatchInput {
    const cv::Mat& primary;    // normalised mosaic, CV_32FC1
    const cv::Mat& secondary;  // normalised mosaic, same size
    const BayerFormat& format;
    const NoiseParams& noise;
};

// Thread rules: one matcher object is used by one pipeline thread at a time.
class StereoMatcher {
public:
    virtual ~StereoMatcher() = default;
    virtual std::string name() const = 0;
    virtual Disparity match(const MatchInput& input) = 0;
    // The same method on a clean RGB pair (CV_32FC3), for PROTOCOL section 3's comparison of
    // raw-domain with RGB matching: identical resolution, range and parameters.
    virtual Disparity matchRgb(const cv::Mat& leftRgb, const cv::Mat& rightRgb) = 0;
    virtual float maxDisparity() const = 0;
};

struct SgbmOptions {
    float maxDisparity = 128.f;  // full-resolution pixels
    int blockSize = 5;           // on the binned image
    int uniquenessRatio = 10;
    int speckleWindow = 100;
    int disp12MaxDiff = 1;       // left-right consistency, binned pixels
};

// OpenCV StereoSGBM on the 2x2-binned raw: each 2x2 tile averaged to one luminance sample
// (4x the photons, no demosaic needed), square-rooted (variance-stabilising for shot
// noise) and scaled to 8 bits. The half-resolution result is doubled and upsampled.
std::unique_ptr<StereoMatcher> makeSgbmRawMatcher(const SgbmOptions& options);

// Binned luminance used by the matcher, CV_32FC1, half resolution.
cv::Mat binnedLuminance(const cv::Mat& mosaic, const BayerFormat& format);

}  // namespace stereoisp
