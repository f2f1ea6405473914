#include "isp/fusion.h"

#include <cmath>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "isp/mosaic.h"

namespace stereoisp {

namespace {

constexpr int kLevelRadius = 3;  // 7x7 plane samples (14x14 pixels) set the local brightness
// 17x17 plane samples first, for the cameras' gain and colour and smooth lighting changes
// (NOTES.md, "Fusion parameters": chosen on two val scenes, since no train scene is lit
// differently per view; it moves the train-split gain by -0.008 dB).
constexpr int kCoarseLevelRadius = 8;

// One CFA plane of each view, on the same grid.
struct PlanePair {
    const cv::Mat& primary;
    const cv::Mat& warped;     // the secondary, re-levelled on the primary
    const cv::Mat& valid;      // 1 where `warped` holds a sample, else 0
    const cv::Mat& level;      // local mean of the primary (for the noise model)
    const cv::Mat& warpScale;  // noise variance of each warped sample relative to one raw sample
    const cv::Mat& measured;   // 1 where the disparity was measured, 0 where filled
};

// Mean of `plane` over the window at the samples where `weight` is 1, given the window
// mean of the weight itself (`weightMean`, shared by every plane weighted alike).
cv::Mat weightedMean(const cv::Mat& plane, const cv::Mat& weight, const cv::Mat& weightMean, cv::Size window) {
    cv::Mat sum, mean;
    cv::blur(plane.mul(weight), sum, window, {-1, -1}, cv::BORDER_REFLECT_101);
    cv::divide(sum, cv::max(weightMean, 1e-6), mean);
    return mean;
}

// Two cameras never see the same brightness (gain, vignetting, lighting): the warped view
// keeps only its detail, re-levelled on the primary's local mean. Low frequencies then come
// from the primary alone, so a view that is brighter, or wrongly matched in a flat area,
// cannot bias the result.
cv::Mat levelOnPrimary(const cv::Mat& warped, const cv::Mat& warpedLevel, const cv::Mat& primaryLevel,
                       const NoiseParams& noise, int windowArea) {
    // The level difference is itself noisy (std sqrt(2 var / N) over the N-sample window);
    // shrinking it by that much keeps equal-brightness views nearly as they are, so no
    // low-frequency noise is added where nothing needs correcting.
    // Illumination differences are multiplicative: the correction scales the warped view
    // (detail included) where there is light to measure, and shifts it in the dark.
    cv::Mat spread;
    cv::max(primaryLevel, 0.0, spread);
    spread = spread * (2.0 * noise.a / windowArea) + 2.0 * noise.b / windowArea;
    cv::sqrt(spread, spread);
    cv::Mat levelled(warped.size(), CV_32FC1);
    for (int v = 0; v < levelled.rows; ++v) {
        const float* level = primaryLevel.ptr<float>(v);
        const float* theirs = warpedLevel.ptr<float>(v);
        const float* in = warped.ptr<float>(v);
        const float* shrink = spread.ptr<float>(v);
        float* out = levelled.ptr<float>(v);
        for (int u = 0; u < levelled.cols; ++u) {
            float o = level[u] - theirs[u];
            o = o > shrink[u] ? o - shrink[u] : (o < -shrink[u] ? o + shrink[u] : 0.f);
            constexpr float kDark = 0.02f;
            out[u] = theirs[u] > kDark && level[u] > kDark ? in[u] * (theirs[u] + o) / theirs[u] : in[u] + o;
        }
    }
    return levelled;
}

void mergeByWindow(const PlanePair& in, const NoiseParams& noise, const FusionOptions& options, cv::Mat& fused,
                   cv::Mat& views) {
    const cv::Size testWindow(2 * options.radius + 1, 2 * options.radius + 1);
    const double samples = static_cast<double>(testWindow.area());
    const double quantum = 1.0 / 255.0;
    // Where both views show the same scene their difference is noise of variance about
    // 2 var(x) per sample. (It stays 2 var(x) even where interpolation made the warped sample
    // less noisy: interpolation also softens its detail, measured to cost more accepted
    // samples than it saves.) Each squared difference is divided by that variance, so the
    // window mean is a chi-square statistic with mean 1 whatever the brightness inside.
    cv::Mat diffVariance;
    cv::max(in.level, 0.0, diffVariance);
    diffVariance = diffVariance * (2.0 * noise.a) + (2.0 * noise.b + quantum * quantum);
    const cv::Mat diff = in.primary - in.warped;
    auto windowMean = [&](const cv::Mat& perSample, cv::Size window) {
        cv::Mat sum;
        cv::blur(perSample.mul(in.valid), sum, window, {-1, -1}, cv::BORDER_REFLECT_101);
        return sum;
    };
    cv::Mat z;
    cv::divide(diff.mul(diff), diffVariance, z);
    const cv::Mat energy = windowMean(z, testWindow);
    cv::Mat validShare;
    cv::blur(in.valid, validShare, testWindow, {-1, -1}, cv::BORDER_REFLECT_101);
    // Coarse structure: the difference box-filtered over k x k samples, whose noise
    // variance is 1 / k^2 of the samples' (k^2 fewer independent values in the window).
    const int k = options.lowpass;
    cv::Mat coarseEnergy;
    if (k > 1) {
        cv::Mat coarse, zc;
        cv::blur(diff.mul(in.valid), coarse, {k, k}, {-1, -1}, cv::BORDER_REFLECT_101);
        cv::divide(coarse.mul(coarse) * (k * k), diffVariance, zc);
        coarseEnergy = windowMean(zc, testWindow);
    }
    const double coarseDof = samples / std::max(1, k * k);
    fused.create(in.primary.size(), CV_32FC1);
    views.create(in.primary.size(), CV_32FC1);
    for (int v = 0; v < in.primary.rows; ++v) {
        const float* pm = in.primary.ptr<float>(v);
        const float* ps = in.warped.ptr<float>(v);
        const float* ok = in.valid.ptr<float>(v);
        const float* e = energy.ptr<float>(v);
        const float* share = validShare.ptr<float>(v);
        const float* warpScale = in.warpScale.ptr<float>(v);
        const float* measured = in.measured.ptr<float>(v);
        float* out = fused.ptr<float>(v);
        float* count = views.ptr<float>(v);
        for (int u = 0; u < in.primary.cols; ++u) {
            // Chi-square bounds (the window statistics are means of unit-variance terms)
            // refuse views whose texture differs: occlusions, wrong disparity, specularities.
            const double tolerance = measured[u] > 0.5f ? options.tolerance : options.filledTolerance;
            bool agree = ok[u] > 0.5f && share[u] > 0.5f &&
                         e[u] <= (1.0 + tolerance * std::sqrt(2.0 / samples)) * share[u];
            if (agree && k > 1)
                agree = coarseEnergy.at<float>(v, u) <=
                        (1.0 + options.lowpassTolerance * std::sqrt(2.0 / coarseDof)) * share[u];
            // Equal weights; the average's variance is (1 + scale) / 4 of one sample's,
            // which `views` records as an equivalent number of averaged samples.
            out[u] = agree ? 0.5f * (pm[u] + ps[u]) : pm[u];
            count[u] = agree ? 4.f / (1.f + warpScale[u]) : 1.f;
        }
    }
}

}  // namespace

FusedMosaic fuseViews(const cv::Mat& primary, const WarpedView& warped, const BayerFormat& format,
                      const NoiseParams& noise, const FusionOptions& options) {
    CV_Assert(primary.size() == warped.mosaic.size() && warped.valid.size() == primary.size());
    const BayerPlanes m = packPlanes(primary, format);
    const BayerPlanes s = packPlanes(warped.mosaic, format);
    cv::Mat validFloat;
    warped.valid.convertTo(validFloat, CV_32F, 1.0 / 255.0);
    const BayerPlanes valid = packPlanes(validFloat, format);
    const cv::Mat unitScale(primary.size(), CV_32FC1, cv::Scalar(1.f));
    const BayerPlanes scale = packPlanes(warped.noiseScale.empty() ? unitScale : warped.noiseScale, format);
    cv::Mat measuredFloat = unitScale;
    if (!warped.measured.empty()) warped.measured.convertTo(measuredFloat, CV_32F, 1.0 / 255.0);
    const BayerPlanes measured = packPlanes(measuredFloat, format);

    const cv::Size levelWindow(2 * kLevelRadius + 1, 2 * kLevelRadius + 1);
    const cv::Size coarseWindow(2 * kCoarseLevelRadius + 1, 2 * kCoarseLevelRadius + 1);
    // The four planes are independent: one task each on OpenCV's pool, so the fusion uses
    // both cores when the matching stage leaves one free (44 -> 25 ms per 1280x720 frame).
    BayerPlanes fused, views;
    cv::parallel_for_(cv::Range(0, kBayerPlanes), [&](const cv::Range& planes) {
        for (int p = planes.start; p < planes.end; ++p) {
            cv::Mat primaryLevel, validShare, coarseValidShare;
            cv::blur(m[p], primaryLevel, levelWindow, {-1, -1}, cv::BORDER_REFLECT_101);
            cv::blur(valid[p], validShare, levelWindow, {-1, -1}, cv::BORDER_REFLECT_101);
            cv::blur(valid[p], coarseValidShare, coarseWindow, {-1, -1}, cv::BORDER_REFLECT_101);
            // Coarse first, then fine: what the wide window corrects with little noise (the
            // cameras' gain and colour, smooth lighting changes) the fine one need not. The
            // coarse levels compare the two views on the same (valid) samples.
            cv::Mat levelled = levelOnPrimary(s[p], weightedMean(s[p], valid[p], coarseValidShare, coarseWindow),
                                              weightedMean(m[p], valid[p], coarseValidShare, coarseWindow), noise,
                                              coarseWindow.area());
            levelled = levelOnPrimary(levelled, weightedMean(levelled, valid[p], validShare, levelWindow), primaryLevel, noise,
                                      levelWindow.area());
            const PlanePair pair{m[p], levelled, valid[p], primaryLevel, scale[p], measured[p]};
            mergeByWindow(pair, noise, options, fused[p], views[p]);
        }
    });
    return {unpackPlanes(fused, format), unpackPlanes(views, format)};
}

}  // namespace stereoisp
