#pragma once
// Automatic white balance: the gains of camera red and blue against green, from the raw
// picture alone.
//
// Each classic estimator (grey world, shades of grey, the brightest pixels, grey edge, the
// achromatic pixels, the median chroma) points at the light with its own bias: on a colourful
// scene grey world alone was 10 CIEDE2000 units off (NOTES.md, session 3). So they are measured
// together as cues, in log chroma, and a linear model fitted on the train split (`stereoisp
// fit-awb`, with its model card beside the weights) weighs them and knows where a sensor's
// lights lie (its intercept and the range it clamps to: the camera prior libcamera's AWB keeps
// as a colour temperature curve).

#include <array>
#include <string>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"

namespace stereoisp {

// Every cue is a light's log chroma, (log G/R, log G/B) of one statistic of the camera RGB:
// the white-balance gains it implies are exp of those.
struct WhiteBalanceCues {
    static constexpr int kCues = 6;
    static constexpr int kValues = 2 * kCues;
    static const std::array<const char*, kCues>& names();
    std::array<double, kValues> values{};  // cue c at 2c (red) and 2c + 1 (blue)
};

// From a normalised linear mosaic (CV_32FC1, black 0, white 1), binned (one RGB pixel per 2x2
// CFA tiles: no demosaicking), smoothed 3x3 against the noise; pixels near black or clipped are
// left out. Without enough usable pixels every cue is grey (0).
WhiteBalanceCues measureWhiteBalanceCues(const cv::Mat& mosaic, const BayerFormat& format);

// log gains = weights * [cues, 1], clamped to the range the fit saw (widened by its margin).
class WhiteBalanceModel {
public:
    using Weights = cv::Matx<double, 2, WhiteBalanceCues::kValues + 1>;
    WhiteBalanceModel(const Weights& weights, const cv::Vec2d& lowLogGain, const cv::Vec2d& highLogGain);

    // The text format save() writes; throws std::runtime_error naming the file and line.
    static WhiteBalanceModel load(const std::string& path);
    void save(const std::string& path, const std::string& comment) const;

    // Gains on camera R, G, B with green 1.
    std::array<double, 3> estimate(const WhiteBalanceCues& cues) const;
    std::array<double, 3> estimate(const cv::Mat& mosaic, const BayerFormat& format) const {
        return estimate(measureWhiteBalanceCues(mosaic, format));
    }

    const Weights& weights() const { return weights_; }

private:
    Weights weights_;
    cv::Vec2d low_, high_;
};

}  // namespace stereoisp
