#include "isp/stereo_matcher.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "isp/mosaic.h"
#include "isp/rectification.h"
#include "isp/semi_global_matching.h"

namespace stereoisp {

cv::Mat binnedLuminance(const cv::Mat& mosaic, const BayerFormat& format) {
    const BayerPlanes planes = packPlanes(mosaic, format);
    cv::Mat sum = planes[0] + planes[1] + planes[2] + planes[3];
    return sum * 0.25;
}

cv::Mat Disparity::validityCode() const {
    cv::Mat code = cv::Mat::zeros(valid.size(), CV_8UC1);
    code.setTo(kValidityFilled, valid);
    code.setTo(kValidityMeasured, measuredMask());
    return code;
}

Disparity fillHoles(const Disparity& disparity) {
    CV_Assert(disparity.values.type() == CV_32FC1 && disparity.valid.type() == CV_8UC1);
    Disparity out{disparity.values.clone(), disparity.valid.clone(), disparity.valid.clone()};
    for (int y = 0; y < out.values.rows; ++y) {
        float* d = out.values.ptr<float>(y);
        uint8_t* ok = out.valid.ptr<uint8_t>(y);
        const int width = out.values.cols;
        for (int start = 0; start < width;) {
            if (ok[start]) {
                ++start;
                continue;
            }
            int end = start;
            while (end < width && !ok[end]) ++end;
            const float inf = std::numeric_limits<float>::infinity();
            const float fill = std::min(start > 0 ? d[start - 1] : inf, end < width ? d[end] : inf);
            if (fill != inf)
                for (int x = start; x < end; ++x) {
                    d[x] = fill;
                    ok[x] = 255;
                }
            start = end;
        }
    }
    return out;
}

namespace {

// Edge-preserving, and as cheap as a box filter: each sample moves towards its 7x7 mean by the
// share of the local variance that the noise explains (Lee 1980).
void localWiener(cv::Mat& image, double noiseVariance) {
    cv::Mat mean, meanOfSquares;
    const cv::Size window(7, 7);
    cv::blur(image, mean, window, {-1, -1}, cv::BORDER_REFLECT_101);
    cv::blur(image.mul(image), meanOfSquares, window, {-1, -1}, cv::BORDER_REFLECT_101);
    const cv::Mat variance = meanOfSquares - mean.mul(mean);
    cv::Mat keep;
    cv::max(variance - noiseVariance, 0.0, keep);
    cv::divide(keep, cv::max(variance, 1e-12), keep);
    image = mean + keep.mul(image - mean);
}

// The Lucas-Kanade step of SgbmOptions::refineWindow on binned disparities (binned pixels
// times 2, as `disparity` holds them): where left(u) = right(u - d - delta), to first order
// r = left - right_w = -delta g for g = right_w', so delta = -cov(r, g) / var(g) over the
// window, limited to half a binned pixel (SGBM's own sub-pixel fit is rarely further off).
void refineSubpixel(cv::Mat& disparity, const cv::Mat& valid, const cv::Mat& leftBinned, const cv::Mat& rightBinned,
                    int window) {
    cv::Mat left, right, gradient;
    leftBinned.convertTo(left, CV_32F);
    rightBinned.convertTo(right, CV_32F);
    cv::Sobel(right, gradient, CV_32F, 1, 0, 1, 0.5);  // central difference
    cv::Mat mapX(left.size(), CV_32FC1), mapY(left.size(), CV_32FC1);
    for (int v = 0; v < left.rows; ++v) {
        const float* d = disparity.ptr<float>(v);
        float* mx = mapX.ptr<float>(v);
        float* my = mapY.ptr<float>(v);
        for (int u = 0; u < left.cols; ++u) {
            mx[u] = static_cast<float>(u) - 0.5f * d[u];
            my[u] = static_cast<float>(v);
        }
    }
    cv::Mat warped, warpedGradient, weight;
    cv::remap(right, warped, mapX, mapY, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    cv::remap(gradient, warpedGradient, mapX, mapY, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    valid.convertTo(weight, CV_32F, 1.0 / 255.0);
    // Centred in the window (covariances, not sums of products): a brightness offset between
    // the views, as two cameras lit or exposed differently have, then does not move the
    // disparity (train split: equal or +0.002 dB against uncentred).
    const cv::Mat weightedGradient = warpedGradient.mul(weight);
    const cv::Mat residual = left - warped;
    const cv::Size box(window, window);
    cv::Mat share, meanResidual, meanGradient, residualGradient, gradientEnergy;  // window means
    cv::boxFilter(weight, share, -1, box);
    cv::boxFilter(residual.mul(weight), meanResidual, -1, box);
    cv::boxFilter(weightedGradient, meanGradient, -1, box);
    cv::boxFilter(residual.mul(weightedGradient), residualGradient, -1, box);
    cv::boxFilter(warpedGradient.mul(weightedGradient), gradientEnergy, -1, box);
    const cv::Mat inverseShare = 1.0 / cv::max(share, 1e-6);
    residualGradient -= meanResidual.mul(meanGradient).mul(inverseShare);
    gradientEnergy -= meanGradient.mul(meanGradient).mul(inverseShare);
    for (int v = 0; v < left.rows; ++v) {
        float* d = disparity.ptr<float>(v);
        const uint8_t* ok = valid.ptr<uint8_t>(v);
        const float* rg = residualGradient.ptr<float>(v);
        const float* gg = gradientEnergy.ptr<float>(v);
        for (int u = 0; u < left.cols; ++u) {
            if (!ok[u] || gg[u] <= 1e-12f) continue;
            const float delta = std::max(-0.5f, std::min(0.5f, -rg[u] / gg[u]));
            d[u] += 2.f * delta;  // full-resolution pixels
        }
    }
}

// The binned luminance as the matcher's input: square-rooted (variance-stabilising for shot
// noise, so one filter strength fits every brightness) and pre-filtered by `options.prefilter`
// at the noise's standard deviation there, sqrt(a / 16 + b / 4) at mid-grey of the binned signal.
cv::Mat toMatchImage(const cv::Mat& luminance, const SgbmOptions& options, const NoiseParams& noise) {
    cv::Mat stabilised;
    cv::max(luminance, 0.0, stabilised);
    cv::sqrt(stabilised, stabilised);
    const double ownStrength = options.cost == SgbmOptions::Cost::Intensity ? 1.0 : 1.5;
    const double strength = options.prefilterStrength > 0 ? options.prefilterStrength : ownStrength;
    const double noiseStd = std::sqrt(noise.a / 16.0 + noise.b / 4.0) * strength;
    if (noiseStd > 0) {
        if (options.prefilter == SgbmOptions::Prefilter::LocalWiener)
            localWiener(stabilised, noiseStd * noiseStd);
        else
            stabilised = nonLocalMeans(stabilised, static_cast<float>(noiseStd), options.nonLocalMeans);
    }
    return stabilised;
}

class SgbmRawMatcher final : public StereoMatcher {
public:
    explicit SgbmRawMatcher(const SgbmOptions& options) : options_(options) {
        const int binnedRange = static_cast<int>(std::ceil(options.maxDisparity / 2.0f));
        numDisparities_ = std::max(16, (binnedRange + 15) / 16 * 16);
        if (options.cost == SgbmOptions::Cost::Intensity) {
            SemiGlobalOptions semiGlobal = options.semiGlobal;
            semiGlobal.numDisparities = numDisparities_;
            semiGlobal.disp12MaxDiff = options.disp12MaxDiff;
            semiGlobal.speckleWindow = options.speckleWindow;
            semiGlobal_.emplace(semiGlobal);
            return;
        }
        const int block = options.blockSize;
        sgbm_ = cv::StereoSGBM::create(0, numDisparities_, block, options.p1 * block * block,
                                       options.p2 * block * block, options.disp12MaxDiff, 0, options.uniquenessRatio,
                                       options.speckleWindow, 2,
                                       options.fullPaths ? cv::StereoSGBM::MODE_HH : cv::StereoSGBM::MODE_SGBM_3WAY);
    }

    std::string name() const override {
        if (semiGlobal_) return "sgbm-raw";
        if (options_.prefilter == SgbmOptions::Prefilter::NonLocalMeans && options_.nonLocalMeans.stride == 1)
            return "sgbm-raw-nlm";
        return options_.fullPaths ? "sgbm-raw-8path" : "sgbm-raw-opencv";
    }
    float maxDisparity() const override { return 2.0f * static_cast<float>(numDisparities_); }

    Disparity match(const MatchInput& input) override {
        cv::Mat left = binnedLuminance(input.primary, input.format);
        cv::Mat right = binnedLuminance(input.secondary, input.format);
        if (!input.rectifier) return matchBinned(left, right, input.noise, input.primary.size());
        left = input.rectifier->rectifyBinned(left, 0);
        right = input.rectifier->rectifyBinned(right, 1);
        return matchBinned(left, right, input.noise, input.primary.size(), input.rectifier->binnedCoverage(0),
                           input.rectifier->binnedCoverage(1));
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
    // `leftCoverage`, `rightCoverage` (optional, CV_8UC1): where the rectified views show their
    // cameras rather than the edge rectifyBinned repeats; a match from or into the rest is refused.
    Disparity matchBinned(const cv::Mat& leftBinned, const cv::Mat& rightBinned, const NoiseParams& noise,
                          cv::Size fullSize, const cv::Mat& leftCoverage = {}, const cv::Mat& rightCoverage = {}) {
        const cv::Mat left = toMatchImage(leftBinned, options_, noise);
        const cv::Mat right = toMatchImage(rightBinned, options_, noise);
        cv::Mat fixedPoint;  // CV_16S, 16 x disparity, < 0 invalid
        int invalidEdge = 0;
        if (semiGlobal_)
            fixedPoint = semiGlobal_->compute(left, right);
        else
            fixedPoint = matchWithOpenCv(left, right, invalidEdge);
        if (!leftCoverage.empty()) refuseUncovered(fixedPoint, leftCoverage, rightCoverage);
        cv::Mat binned, validBinned;
        fixedPoint.convertTo(binned, CV_32F, 2.0 / 16.0);  // x2: full-resolution pixels
        validBinned = fixedPoint >= 0;
        validBinned.colRange(validBinned.cols - invalidEdge, validBinned.cols).setTo(0);
        binned.setTo(0, ~validBinned);
        if (options_.refineWindow > 1) refineSubpixel(binned, validBinned, leftBinned, rightBinned, options_.refineWindow);
        Disparity half{binned, validBinned, {}};
        if (options_.fillHoles || options_.medianPasses > 0) {
            Disparity filled = fillHoles(half);
            // On the filled map, so that holes do not pull their borders towards zero.
            for (int pass = 0; pass < options_.medianPasses; ++pass) cv::medianBlur(filled.values.clone(), filled.values, 5);
            if (options_.fillHoles) {
                half = filled;
            } else {
                half.values = filled.values;
                half.values.setTo(0, ~half.valid);
            }
        }

        // Linear upsampling keeps slanted surfaces smooth at full resolution; normalised by the
        // upsampled validity so that invalid (zero) neighbours do not pull values down. Train
        // split, fused gain over nearest upsampling: +0.013 dB at P10, +0.006 dB at P100.
        Disparity out;
        cv::Mat weight, weighted, weightFull;
        half.valid.convertTo(weight, CV_32F, 1.0 / 255.0);
        cv::resize(half.values.mul(weight), weighted, fullSize, 0, 0, cv::INTER_LINEAR);
        cv::resize(weight, weightFull, fullSize, 0, 0, cv::INTER_LINEAR);
        cv::resize(half.valid, out.valid, fullSize, 0, 0, cv::INTER_NEAREST);
        cv::divide(weighted, cv::max(weightFull, 1e-6), out.values);
        out.values.setTo(0, ~out.valid);
        if (!half.measured.empty()) cv::resize(half.measured, out.measured, fullSize, 0, 0, cv::INTER_NEAREST);
        return out;
    }

    static void refuseUncovered(cv::Mat& fixedPoint, const cv::Mat& leftCoverage, const cv::Mat& rightCoverage) {
        for (int v = 0; v < fixedPoint.rows; ++v) {
            int16_t* d = fixedPoint.ptr<int16_t>(v);
            const uint8_t* primary = leftCoverage.ptr<uint8_t>(v);
            const uint8_t* secondary = rightCoverage.ptr<uint8_t>(v);
            for (int u = 0; u < fixedPoint.cols; ++u) {
                if (d[u] < 0) continue;
                const int x = u - ((d[u] + 8) >> 4);
                if (!primary[u] || x < 0 || !secondary[x]) d[u] = -16;
            }
        }
    }

    // StereoSGBM on the 8-bit images. `invalidEdge`: the last columns, which it reports as 0
    // instead of invalid where its block leaves the image (measured on shifted textures: the
    // last blockSize/2 + 1).
    cv::Mat matchWithOpenCv(const cv::Mat& leftFloat, const cv::Mat& rightFloat, int& invalidEdge) {
        cv::Mat left, right;
        leftFloat.convertTo(left, CV_8U, 255.0);
        rightFloat.convertTo(right, CV_8U, 255.0);
        // StereoSGBM leaves the first numDisparities columns invalid because it searches the
        // whole range there. Padding both views on the left lets it search the part of the
        // range that stays inside the image, so pixels near the left edge get a disparity too.
        cv::Mat paddedLeft, paddedRight, paddedDisparity;
        cv::copyMakeBorder(left, paddedLeft, 0, 0, numDisparities_, 0, cv::BORDER_REPLICATE);
        cv::copyMakeBorder(right, paddedRight, 0, 0, numDisparities_, 0, cv::BORDER_REPLICATE);
        sgbm_->compute(paddedLeft, paddedRight, paddedDisparity);
        cv::Mat fixedPoint = paddedDisparity.colRange(numDisparities_, paddedDisparity.cols);
        // A match that lands in the padding has no real source pixel.
        for (int v = 0; v < fixedPoint.rows; ++v) {
            int16_t* row = fixedPoint.ptr<int16_t>(v);
            for (int u = 0; u < fixedPoint.cols; ++u)
                if (row[u] >= 0 && row[u] > 16 * u) row[u] = -16;
        }
        invalidEdge = std::min(fixedPoint.cols, options_.blockSize / 2 + 1);
        return fixedPoint;
    }

    SgbmOptions options_;
    int numDisparities_ = 64;
    std::optional<SemiGlobalMatching> semiGlobal_;  // the Intensity cost
    cv::Ptr<cv::StereoSGBM> sgbm_;                  // the OpenCvSobel cost
};

}  // namespace

std::unique_ptr<StereoMatcher> makeSgbmRawMatcher(const SgbmOptions& options) {
    return std::make_unique<SgbmRawMatcher>(options);
}

std::unique_ptr<StereoMatcher> makeStereoMatcher(const std::string& name, SgbmOptions options) {
    if (name == "sgbm-raw") {
        options.cost = SgbmOptions::Cost::Intensity;
        return makeSgbmRawMatcher(options);
    }
    if (name == "sgbm-raw-opencv" || name == "sgbm-raw-8path" || name == "sgbm-raw-nlm") {
        options.cost = SgbmOptions::Cost::OpenCvSobel;
        options.fullPaths = name != "sgbm-raw-opencv";
        if (name == "sgbm-raw-nlm") {  // every offset of a wider window
            options.prefilter = SgbmOptions::Prefilter::NonLocalMeans;
            options.nonLocalMeans = {5, 15, 1};
        }
        return makeSgbmRawMatcher(options);
    }
    throw std::invalid_argument("unknown matcher '" + name + "' (available: " + stereoMatcherNames() + ")");
}

const char* stereoMatcherNames() { return "sgbm-raw, sgbm-raw-opencv, sgbm-raw-8path, sgbm-raw-nlm"; }

}  // namespace stereoisp
