#include "isp/fusion.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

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

// The noise of the two cameras (the same model twice for equal cameras).
struct CameraNoise {
    NoiseParams primary, secondary;
};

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

// One row of levelOnPrimary: the level difference `o`, shrunk by `shrink`, as a gain where
// both levels are lit, as an offset in the dark. Branch-free on restrict pointers, so that it
// vectorises (with branches it was a fifth of the fusion's time).
void levelRow(int width, const float* __restrict level, const float* __restrict theirs, const float* __restrict in,
              const float* __restrict shrink, float* __restrict out) {
    constexpr float kDark = 0.02f;
    for (int u = 0; u < width; ++u) {
        const float difference = level[u] - theirs[u];
        const float excess = std::abs(difference) - shrink[u];
        const float o = std::copysign(excess > 0.f ? excess : 0.f, difference);
        const float dimmer = theirs[u] < level[u] ? theirs[u] : level[u];
        const float lit = dimmer > kDark ? 1.f : 0.f;
        const float denominator = theirs[u] * lit + (1.f - lit);  // 1 in the dark: never 0
        const float scaled = in[u] * (theirs[u] + o) / denominator;
        out[u] = lit * scaled + (1.f - lit) * (in[u] + o);
    }
}

// Two cameras never see the same brightness (gain, vignetting, lighting): the warped view
// keeps only its detail, re-levelled on the primary's local mean. Low frequencies then come
// from the primary alone, so a view that is brighter, or wrongly matched in a flat area,
// cannot bias the result.
cv::Mat levelOnPrimary(const cv::Mat& warped, const cv::Mat& warpedLevel, const cv::Mat& primaryLevel,
                       const CameraNoise& noise, int windowArea) {
    // The level difference is itself noisy (std sqrt((var_p + var_s) / N) over the N-sample window);
    // shrinking it by that much keeps equal-brightness views nearly as they are, so no
    // low-frequency noise is added where nothing needs correcting.
    // Illumination differences are multiplicative: the correction scales the warped view
    // (detail included) where there is light to measure, and shifts it in the dark.
    cv::Mat spread;
    cv::max(primaryLevel, 0.0, spread);
    spread = spread * ((noise.primary.a + noise.secondary.a) / windowArea) +
             (noise.primary.b + noise.secondary.b) / windowArea;
    cv::sqrt(spread, spread);
    cv::Mat levelled(warped.size(), CV_32FC1);
    for (int v = 0; v < levelled.rows; ++v)
        levelRow(levelled.cols, primaryLevel.ptr<float>(v), warpedLevel.ptr<float>(v), warped.ptr<float>(v),
                 spread.ptr<float>(v), levelled.ptr<float>(v));
    return levelled;
}

// The agreement bounds of mergeByWindow, as multiples of the valid share of the window.
struct MergeBounds {
    float filled, measuredExtra, coarse;
};

// The noise of each camera at a level x: a x + b (+ half the quantisation step's variance, so
// that clean views weigh alike).
struct LevelNoise {
    float aPrimary, bPrimary, aSecondary, bSecondary;
};

// One row of the merge. Branch-free on restrict pointers, so that it vectorises (the loop with
// branches was an eighth of the fusion's time). Cameras of equal noise average with equal
// weights; `Unequal` weighs each view by the inverse of its camera's variance at the level.
template <bool Unequal>
void mergeRow(int width, const float* __restrict pm, const float* __restrict ps, const float* __restrict ok,
              const float* __restrict e, const float* __restrict ec, const float* __restrict share,
              const float* __restrict warpScale, const float* __restrict measured, const float* __restrict level,
              MergeBounds bounds, LevelNoise noise, float* __restrict out, float* __restrict count) {
    for (int u = 0; u < width; ++u) {
        const float bound = bounds.filled + measured[u] * bounds.measuredExtra;  // measured is 0 or 1
        // Every test as a margin that must not be negative (valid is 0 or 1, and a share of
        // (2r+1)^2 samples is never exactly 1/2).
        const float a = ok[u] - 0.5f, b = share[u] - 0.5f;
        const float c = bound * share[u] - e[u], d = bounds.coarse * share[u] - ec[u];
        const float ab = a < b ? a : b, cd = c < d ? c : d;
        const float agree = (ab < cd ? ab : cd) >= 0.f ? 1.f : 0.f;
        if constexpr (Unequal) {
            // Weighted by the cameras' variances, not the interpolation's: a warped sample made
            // less noisy by interpolation is also softer (as for the agreement test). The
            // average's variance is (1 - w)^2 var_p + w^2 scale var_s, `views` its ratio to var_p.
            const float x = level[u] > 0.f ? level[u] : 0.f;
            const float vp = noise.aPrimary * x + noise.bPrimary, vs = noise.aSecondary * x + noise.bSecondary;
            const float w = vp / (vp + vs);
            out[u] = pm[u] + agree * w * (ps[u] - pm[u]);
            const float left = (1.f - w) * (1.f - w) + w * w * warpScale[u] * vs / vp;
            count[u] = 1.f + agree * (1.f / left - 1.f);
        } else {
            // Equal weights; the average's variance is (1 + scale) / 4 of one sample's, which
            // `views` records as an equivalent number of averaged samples.
            out[u] = pm[u] + agree * 0.5f * (ps[u] - pm[u]);
            count[u] = 1.f + agree * (4.f / (1.f + warpScale[u]) - 1.f);
        }
    }
}

void mergeByWindow(const PlanePair& in, const CameraNoise& noise, const FusionOptions& options, cv::Mat& fused,
                   cv::Mat& views) {
    const cv::Size testWindow(2 * options.radius + 1, 2 * options.radius + 1);
    const double samples = static_cast<double>(testWindow.area());
    const double quantum = 1.0 / 255.0;
    // Where both views show the same scene their difference is noise of variance about
    // var_p(x) + var_s(x) per sample. (It stays so even where interpolation made the warped sample
    // less noisy: interpolation also softens its detail, measured to cost more accepted
    // samples than it saves.) Each squared difference is divided by that variance, so the
    // window mean is a chi-square statistic with mean 1 whatever the brightness inside.
    cv::Mat diffVariance;
    cv::max(in.level, 0.0, diffVariance);
    diffVariance = diffVariance * (noise.primary.a + noise.secondary.a) +
                   (noise.primary.b + noise.secondary.b + quantum * quantum);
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
    } else {
        coarseEnergy = cv::Mat::zeros(in.primary.size(), CV_32FC1);  // 0 <= bound * share: passes
    }
    const double coarseDof = samples / std::max(1, k * k);
    // Chi-square bounds (the window statistics are means of unit-variance terms) refuse views
    // whose texture differs: occlusions, wrong disparity, specularities.
    const float boundMeasured = static_cast<float>(1.0 + options.tolerance * std::sqrt(2.0 / samples));
    const float boundFilled = static_cast<float>(1.0 + options.filledTolerance * std::sqrt(2.0 / samples));
    const float boundCoarse =
        k > 1 ? static_cast<float>(1.0 + options.lowpassTolerance * std::sqrt(2.0 / coarseDof)) : 1.f;
    const float boundSpan = boundMeasured - boundFilled;
    const int width = in.primary.cols;
    const bool unequal = noise.primary.a != noise.secondary.a || noise.primary.b != noise.secondary.b;
    const float halfQuantum = static_cast<float>(0.5 * quantum * quantum);
    const LevelNoise levelNoise{static_cast<float>(noise.primary.a), static_cast<float>(noise.primary.b) + halfQuantum,
                                static_cast<float>(noise.secondary.a), static_cast<float>(noise.secondary.b) + halfQuantum};
    fused.create(in.primary.size(), CV_32FC1);
    views.create(in.primary.size(), CV_32FC1);
    for (int v = 0; v < in.primary.rows; ++v) {
        const float* pm = in.primary.ptr<float>(v);
        const float* ps = in.warped.ptr<float>(v);
        const float* ok = in.valid.ptr<float>(v);
        const float* e = energy.ptr<float>(v);
        const float* ec = coarseEnergy.ptr<float>(v);
        const float* share = validShare.ptr<float>(v);
        const float* warpScale = in.warpScale.ptr<float>(v);
        const float* measured = in.measured.ptr<float>(v);
        float* out = fused.ptr<float>(v);
        float* count = views.ptr<float>(v);
        const float* level = in.level.ptr<float>(v);
        const MergeBounds bounds{boundFilled, boundSpan, boundCoarse};
        if (unequal)
            mergeRow<true>(width, pm, ps, ok, e, ec, share, warpScale, measured, level, bounds, levelNoise, out, count);
        else
            mergeRow<false>(width, pm, ps, ok, e, ec, share, warpScale, measured, level, bounds, levelNoise, out, count);
    }
}

}  // namespace

std::optional<FusionOptions> parseFusionTolerances(const std::string& text) {
    double values[3];
    char end = 0;
    if (std::sscanf(text.c_str(), "%lf,%lf,%lf%c", &values[0], &values[1], &values[2], &end) != 3) return std::nullopt;
    for (double v : values)
        if (!std::isfinite(v) || v <= 0 || v > 1000) return std::nullopt;
    FusionOptions options;
    options.tolerance = values[0];
    options.filledTolerance = values[1];
    options.lowpassTolerance = values[2];
    return options;
}

std::string fusionTolerancesText(const FusionOptions& options) {
    char text[96];
    std::snprintf(text, sizeof text, "%g,%g,%g", options.tolerance, options.filledTolerance, options.lowpassTolerance);
    return text;
}

FusedMosaic fuseViews(const cv::Mat& primary, const WarpedView& warped, const BayerFormat& format,
                      const NoiseParams& noise, const FusionOptions& options) {
    const FusedPlanes planes = fuseViewPlanes(primary, warped, format, noise, options);
    return {unpackPlanes(planes.mosaic, format), unpackPlanes(planes.views, format)};
}

FusedPlanes fuseViewPlanes(const cv::Mat& primary, const WarpedView& warped, const BayerFormat& format,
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
    const CameraNoise cameras{noise, warped.sourceNoise.value_or(noise)};

    const cv::Size levelWindow(2 * kLevelRadius + 1, 2 * kLevelRadius + 1);
    const cv::Size coarseWindow(2 * kCoarseLevelRadius + 1, 2 * kCoarseLevelRadius + 1);
    // The four planes are independent: one task each on OpenCV's pool, so the fusion uses
    // both cores when the matching stage leaves one free (44 -> 25 ms per 1280x720 frame).
    FusedPlanes out;
    BayerPlanes& fused = out.mosaic;
    BayerPlanes& views = out.views;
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
                                              weightedMean(m[p], valid[p], coarseValidShare, coarseWindow), cameras,
                                              coarseWindow.area());
            levelled = levelOnPrimary(levelled, weightedMean(levelled, valid[p], validShare, levelWindow), primaryLevel, cameras,
                                      levelWindow.area());
            const PlanePair pair{m[p], levelled, valid[p], primaryLevel, scale[p], measured[p]};
            mergeByWindow(pair, cameras, options, fused[p], views[p]);
        }
    });
    return out;
}

}  // namespace stereoisp
