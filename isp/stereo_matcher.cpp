#include "isp/stereo_matcher.h"

#include <algorithm>
#include <cmath>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "isp/mosaic.h"

namespace stereoisp {

cv::Mat binnedLuminance(const cv::Mat& mosaic, const BayerFormat& format) {
    const BayerPlanes planes = packPlanes(mosaic, format);
    cv::Mat sum = planes[0] + planes[1] + planes[2] + planes[3];
    return sum * 0.25;
}

namespace {

cv::Mat toMatchImage(const cv::Mat& luminance, double blurSigma) {
    cv::Mat stabilised;
    cv::max(luminance, 0.0, stabilised);
    cv::sqrt(stabilised, stabilised);
    if (blurSigma > 0) cv::GaussianBlur(stabilised, stabilised, {0, 0}, blurSigma);
    cv::Mat image8;
    stabilised.convertTo(image8, CV_8U, 255.0);
    return image8;
}

class SgbmRawMatcher final : public StereoMatcher {
public:
    explicit SgbmRawMatcher(const SgbmOptions& options) : options_(options) {
        const int binnedRange = static_cast<int>(std::ceil(options.maxDisparity / 2.0f));
        numDisparities_ = std::max(16, (binnedRange + 15) / 16 * 16);
        const int block = options.blockSize;
        sgbm_ = cv::StereoSGBM::create(0, numDisparities_, block, 8 * block * block, 32 * block * block,
                                       options.disp12MaxDiff, 0, options.uniquenessRatio,
                                       options.speckleWindow, 2, cv::StereoSGBM::MODE_SGBM_3WAY);
    }

    std::string name() const override { return "sgbm-raw"; }
    float maxDisparity() const override { return 2.0f * static_cast<float>(numDisparities_); }

    Disparity match(const MatchInput& input) override {
        return matchBinned(binnedLuminance(input.primary, input.format), binnedLuminance(input.secondary, input.format),
                           input.noise, input.primary.size());
    }

    Disparity matchRgb(const cv::Mat& leftRgb, const cv::Mat& rightRgb) override {
        auto binned = [](const cv::Mat& rgb) {
            cv::Mat grey, half;
            cv::cvtColor(rgb, grey, cv::COLOR_RGB2GRAY);
            cv::resize(grey, half, {rgb.cols / 2, rgb.rows / 2}, 0, 0, cv::INTER_AREA);
            return half;
        };
        return matchBinned(binned(leftRgb), binned(rightRgb), NoiseParams{}, leftRgb.size());
    }

private:
    Disparity matchBinned(const cv::Mat& leftBinned, const cv::Mat& rightBinned, const NoiseParams& noise,
                          cv::Size fullSize) {
        // Smooth more when the binned signal is noisy: sigma of shot noise at mid-grey,
        // relative to the signal, decides how much texture survives.
        const double noiseStd = std::sqrt(noise.variance(0.25) / 4.0);
        const double blurSigma = noiseStd > 0.02 ? 1.0 : (noiseStd > 0.005 ? 0.6 : 0.0);
        const cv::Mat left = toMatchImage(leftBinned, blurSigma);
        const cv::Mat right = toMatchImage(rightBinned, blurSigma);

        // StereoSGBM leaves the first numDisparities columns invalid because it searches the
        // whole range there. Padding both views on the left lets it search the part of the
        // range that stays inside the image, so pixels near the left edge get a disparity too.
        cv::Mat paddedLeft, paddedRight, paddedDisparity;
        cv::copyMakeBorder(left, paddedLeft, 0, 0, numDisparities_, 0, cv::BORDER_REPLICATE);
        cv::copyMakeBorder(right, paddedRight, 0, 0, numDisparities_, 0, cv::BORDER_REPLICATE);
        sgbm_->compute(paddedLeft, paddedRight, paddedDisparity);  // CV_16S, 16 x disparity, < 0 invalid
        cv::Mat fixedPoint = paddedDisparity.colRange(numDisparities_, paddedDisparity.cols);
        // A match that lands in the padding has no real source pixel.
        for (int v = 0; v < fixedPoint.rows; ++v) {
            int16_t* row = fixedPoint.ptr<int16_t>(v);
            for (int u = 0; u < fixedPoint.cols; ++u)
                if (row[u] >= 0 && row[u] > 16 * u) row[u] = -16;
        }

        cv::Mat binned, validBinned;
        fixedPoint.convertTo(binned, CV_32F, 2.0 / 16.0);  // x2: full-resolution pixels
        validBinned = fixedPoint >= 0;
        // StereoSGBM reports 0 instead of "invalid" in the last columns, where its block
        // leaves the image: measured here on shifted textures, the last blockSize/2 + 1.
        const int edge = std::min(validBinned.cols, options_.blockSize / 2 + 1);
        validBinned.colRange(validBinned.cols - edge, validBinned.cols).setTo(0);
        binned.setTo(0, ~validBinned);

        Disparity out;
        cv::resize(binned, out.values, fullSize, 0, 0, cv::INTER_NEAREST);
        cv::resize(validBinned, out.valid, fullSize, 0, 0, cv::INTER_NEAREST);
        return out;
    }

    SgbmOptions options_;
    int numDisparities_ = 64;
    cv::Ptr<cv::StereoSGBM> sgbm_;
};

}  // namespace

std::unique_ptr<StereoMatcher> makeSgbmRawMatcher(const SgbmOptions& options) {
    return std::make_unique<SgbmRawMatcher>(options);
}

}  // namespace stereoisp
