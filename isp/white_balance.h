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
#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"

namespace stereoisp {

// Square bins of log chroma (log G/R down, log G/B across): bin (i, j) is centred on
// origin + (i, j) * step.
struct ChromaGrid {
    cv::Vec2d origin{0, 0};
    double step = 1.0 / 32;
    int bins = 0;  // per axis; 0: no histogram
    bool operator==(const ChromaGrid& other) const {
        return origin == other.origin && step == other.step && bins == other.bins;
    }
};

// Every cue is a light's log chroma, (log G/R, log G/B) of one statistic of the camera RGB:
// the white-balance gains it implies are exp of those.
struct WhiteBalanceCues {
    static constexpr int kCues = 6;
    static constexpr int kValues = 2 * kCues;
    static const std::array<const char*, kCues>& names();
    std::array<double, kValues> values{};  // cue c at 2c (red) and 2c + 1 (blue)
    // On a grid, when asked for: the log-chroma histograms of the usable pixels (0) and of
    // their local contrast (1), CV_32FC1 bins x bins, each summing to 1 (chroma beyond the
    // grid counts in its edge bins). A light moves them; their shape is the scene's.
    std::array<cv::Mat, 2> histograms;
};

// From a normalised linear mosaic (CV_32FC1, black 0, white 1), binned (one RGB pixel per 2x2
// CFA tiles: no demosaicking), smoothed 3x3 against the noise; pixels near black or clipped are
// left out. Without enough usable pixels every cue is grey (0) and the histograms are empty.
WhiteBalanceCues measureWhiteBalanceCues(const cv::Mat& mosaic, const BayerFormat& format, const ChromaGrid& grid = {});

// The histogram term of the model (fast Fourier colour constancy, Barron and Tsai 2017): every
// light on an output grid scores filter (x) histogram plus a bias (where lights lie), minus a
// Gaussian about the cue fit's estimate; the estimate is the softmax-weighted mean light.
// Output bin (a, b) is the light origin + (a + size / 2, b + size / 2) * step of the histogram
// grid, so that the filter's centre tap weighs the pixels this light makes grey.
struct ChromaFilter {
    ChromaGrid grid;                  // of the histograms
    int size = 0;                     // filter taps per axis
    std::array<cv::Mat, 2> filters;   // CV_32FC1 size x size, per histogram
    cv::Mat bias;                     // CV_32FC1 (bins - size + 1)^2
    double cueSigma = 0.1;            // log units
    int lights() const { return grid.bins - size + 1; }
    cv::Vec2d lightAt(int a, int b) const {
        return grid.origin + cv::Vec2d(a + size / 2, b + size / 2) * grid.step;
    }
    // The softmax-weighted light given the histograms and the cue fit's log gains.
    cv::Vec2d estimate(const std::array<cv::Mat, 2>& histograms, const cv::Vec2d& cueEstimate) const;
};

// log gains = weights * [cues, 1], clamped to the range the fit saw (widened by its margin).
// The angle, in degrees, between the lights two sets of white-balance gains (camera R, G, B;
// any common scale) imply: the usual error of an illuminant estimate.
double lightAngleDegrees(const std::array<double, 3>& gains, const std::array<double, 3>& trueGains);

class WhiteBalanceModel {
public:
    using Weights = cv::Matx<double, 2, WhiteBalanceCues::kValues + 1>;
    WhiteBalanceModel(const Weights& weights, const cv::Vec2d& lowLogGain, const cv::Vec2d& highLogGain,
                      std::optional<ChromaFilter> filter = std::nullopt);

    // The text format save() writes; throws std::runtime_error naming the file and line.
    static WhiteBalanceModel load(const std::string& path);
    void save(const std::string& path, const std::string& comment) const;

    // Gains on camera R, G, B with green 1 (cues measured on histogramGrid() when it has one).
    std::array<double, 3> estimate(const WhiteBalanceCues& cues) const;
    std::array<double, 3> estimate(const cv::Mat& mosaic, const BayerFormat& format) const {
        return estimate(measureWhiteBalanceCues(mosaic, format, histogramGrid()));
    }
    // The cue fit alone, clamped: log gains of red and blue.
    cv::Vec2d cueEstimate(const WhiteBalanceCues& cues) const;

    const Weights& weights() const { return weights_; }
    const cv::Vec2d& rangeLow() const { return low_; }
    const cv::Vec2d& rangeHigh() const { return high_; }
    const std::optional<ChromaFilter>& filter() const { return filter_; }
    ChromaGrid histogramGrid() const { return filter_ ? filter_->grid : ChromaGrid{}; }

private:
    Weights weights_;
    cv::Vec2d low_, high_;
    std::optional<ChromaFilter> filter_;
};

}  // namespace stereoisp
