#include "isp/fusion.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "isp/median.h"
#include "isp/mosaic.h"

namespace stereoisp {

namespace {

// One step of 8-bit data: the tests and the weights allow for it, so that clean views still agree.
constexpr double kQuantum = 1.0 / 255.0;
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

// The agreement bounds of mergeByWindow, as multiples of the valid share of the window, and the
// inverse of the statistics' spread where the views agree (so that a margin reads in standard
// deviations).
struct MergeBounds {
    float filled, measuredExtra, coarse;
    float inverseSigmaFine, inverseSigmaCoarse;
};

// The noise of each camera at a level x: a x + b (+ half the quantisation step's variance, so
// that clean views weigh alike).
struct LevelNoise {
    float aPrimary, bPrimary, aSecondary, bSecondary;
};

// One row of the merge. Branch-free on restrict pointers, so that it vectorises (the loop with
// branches was an eighth of the fusion's time). Cameras of equal noise average with equal
// weights; `Unequal` weighs each view by the inverse of its camera's variance at the level.
// `pooled` is the pooled tests' margin in standard deviations; `rampScale` 1 / (2 rampWidth),
// or 0 for all-or-nothing.
template <bool Unequal>
void mergeRow(int width, const float* __restrict pm, const float* __restrict ps, const float* __restrict ok,
              const float* __restrict e, const float* __restrict ec, const float* __restrict share,
              const float* __restrict pooled, const float* __restrict warpScale, const float* __restrict measured,
              const float* __restrict level, MergeBounds bounds, LevelNoise noise, float rampScale, float* __restrict out,
              float* __restrict count) {
    for (int u = 0; u < width; ++u) {
        const float bound = bounds.filled + measured[u] * bounds.measuredExtra;  // measured is 0 or 1
        // The sample and most of its window must be valid (valid is 0 or 1, and a share of
        // (2r+1)^2 samples is never exactly 1/2).
        const float a = ok[u] - 0.5f, b = share[u] - 0.5f;
        const float valid = (a < b ? a : b) >= 0.f ? 1.f : 0.f;
        // Each test's margin in standard deviations of its statistic; the smallest decides.
        const float inverseShare = 1.f / (share[u] > 0.01f ? share[u] : 0.01f);
        const float fine = (bound * share[u] - e[u]) * inverseShare * bounds.inverseSigmaFine;
        const float coarse = (bounds.coarse * share[u] - ec[u]) * inverseShare * bounds.inverseSigmaCoarse;
        const float planeMargin = fine < coarse ? fine : coarse;
        const float margin = planeMargin < pooled[u] ? planeMargin : pooled[u];
        float weight = rampScale > 0.f ? 0.5f + margin * rampScale : (margin >= 0.f ? 1.f : 0.f);
        weight = valid * (weight < 0.f ? 0.f : (weight > 1.f ? 1.f : weight));
        // The warped view's share h of the average, and its noise variance relative to the
        // primary's: the average's variance is (1 - h)^2 + h^2 rel of the primary's, `views` its inverse.
        float h, rel;
        if constexpr (Unequal) {
            // Weighted by the cameras' variances, not the interpolation's: a warped sample made
            // less noisy by interpolation is also softer (as for the agreement test).
            const float x = level[u] > 0.f ? level[u] : 0.f;
            const float vp = noise.aPrimary * x + noise.bPrimary, vs = noise.aSecondary * x + noise.bSecondary;
            h = weight * vp / (vp + vs);
            rel = warpScale[u] * vs / vp;
        } else {
            h = 0.5f * weight;  // equal weights
            rel = warpScale[u];
        }
        out[u] = pm[u] + h * (ps[u] - pm[u]);
        count[u] = 1.f / ((1.f - h) * (1.f - h) + h * h * rel);
    }
}

// The window statistics of one plane's agreement test (each a window mean over valid samples).
struct PlaneAgreement {
    cv::Mat energy;        // of the squared difference, each divided by its variance
    cv::Mat coarseEnergy;  // the same for the difference box-filtered over lowpass x lowpass
    cv::Mat validShare;    // the valid share of the window
};

PlaneAgreement measureAgreement(const PlanePair& in, const CameraNoise& noise, const FusionOptions& options) {
    const cv::Size testWindow(2 * options.radius + 1, 2 * options.radius + 1);
    // Where both views show the same scene their difference is noise of variance about
    // var_p(x) + var_s(x) per sample. (It stays so even where interpolation made the warped sample
    // less noisy: interpolation also softens its detail, measured to cost more accepted
    // samples than it saves.) Each squared difference is divided by that variance, so the
    // window mean is a chi-square statistic with mean 1 whatever the brightness inside.
    cv::Mat diffVariance;
    cv::max(in.level, 0.0, diffVariance);
    diffVariance = diffVariance * (noise.primary.a + noise.secondary.a) +
                   (noise.primary.b + noise.secondary.b + kQuantum * kQuantum);
    const cv::Mat diff = in.primary - in.warped;
    auto windowMean = [&](const cv::Mat& perSample, cv::Size window) {
        cv::Mat sum;
        cv::blur(perSample.mul(in.valid), sum, window, {-1, -1}, cv::BORDER_REFLECT_101);
        return sum;
    };
    PlaneAgreement out;
    cv::Mat z;
    cv::divide(diff.mul(diff), diffVariance, z);
    out.energy = windowMean(z, testWindow);
    cv::blur(in.valid, out.validShare, testWindow, {-1, -1}, cv::BORDER_REFLECT_101);
    // Coarse structure: the difference box-filtered over k x k samples, whose noise
    // variance is 1 / k^2 of the samples' (k^2 fewer independent values in the window).
    const int k = options.lowpass;
    if (k > 1) {
        cv::Mat coarse, zc;
        cv::blur(diff.mul(in.valid), coarse, {k, k}, {-1, -1}, cv::BORDER_REFLECT_101);
        cv::divide(coarse.mul(coarse) * (k * k), diffVariance, zc);
        out.coarseEnergy = windowMean(zc, testWindow);
    } else {
        out.coarseEnergy = cv::Mat::zeros(in.primary.size(), CV_32FC1);  // 0 <= bound * share: passes
    }
    return out;
}

// Chi-square bounds (the window statistics are means of unit-variance terms) refuse views whose
// texture differs: occlusions, wrong disparity, specularities. `samples`: the terms in a window.
MergeBounds chiSquareBounds(double tolerance, double filledTolerance, double lowpassTolerance, double samples,
                            int lowpass) {
    const double coarseDof = samples / std::max(1, lowpass * lowpass);
    const float measured = static_cast<float>(1.0 + tolerance * std::sqrt(2.0 / samples));
    const float filled = static_cast<float>(1.0 + filledTolerance * std::sqrt(2.0 / samples));
    const float coarse = lowpass > 1 ? static_cast<float>(1.0 + lowpassTolerance * std::sqrt(2.0 / coarseDof)) : 1.f;
    return {filled, measured - filled, coarse, static_cast<float>(1.0 / std::sqrt(2.0 / samples)),
            static_cast<float>(1.0 / std::sqrt(2.0 / coarseDof))};
}

int windowSamples(const FusionOptions& options) { return (2 * options.radius + 1) * (2 * options.radius + 1); }

// One row of pooledMargin, branch-free on restrict pointers so that it vectorises.
void pooledRow(int width, const float* const* __restrict energy, const float* const* __restrict coarse,
               const float* const* __restrict share, const float* const* __restrict measured, MergeBounds bounds,
               float* __restrict margin) {
    const float extraPerPlane = bounds.measuredExtra / kBayerPlanes;
    for (int u = 0; u < width; ++u) {
        const float e = energy[0][u] + energy[1][u] + energy[2][u] + energy[3][u];
        const float c = coarse[0][u] + coarse[1][u] + coarse[2][u] + coarse[3][u];
        const float s = share[0][u] + share[1][u] + share[2][u] + share[3][u];
        const float m = measured[0][u] + measured[1][u] + measured[2][u] + measured[3][u];
        const float bound = bounds.filled + m * extraPerPlane;
        const float inverse = 1.f / (s > 0.04f ? s : 0.04f);
        const float fine = (bound * s - e) * inverse * bounds.inverseSigmaFine;
        const float coarseMargin = (bounds.coarse * s - c) * inverse * bounds.inverseSigmaCoarse;
        margin[u] = fine < coarseMargin ? fine : coarseMargin;
    }
}

// The pooled tests' margin in standard deviations (passes where not negative), one for the four
// planes: their window statistics summed, so four times the terms, judged by bounds of that many.
// Where a cell's planes differ in whether their disparity was measured, the bound lies between.
cv::Mat pooledMargin(const std::array<PlaneAgreement, kBayerPlanes>& planes, const BayerPlanes& measured,
                     const FusionOptions& options) {
    // Sums of four means against bounds on one mean: both sides scale alike but the measured share.
    const MergeBounds bounds = chiSquareBounds(options.pooledTolerance, options.pooledFilledTolerance,
                                               options.pooledLowpassTolerance, kBayerPlanes * windowSamples(options),
                                               options.lowpass);
    cv::Mat margin(planes[0].energy.size(), CV_32FC1);
    cv::parallel_for_(cv::Range(0, margin.rows), [&](const cv::Range& rows) {
        for (int v = rows.start; v < rows.end; ++v) {
            const float *energy[kBayerPlanes], *coarse[kBayerPlanes], *share[kBayerPlanes], *measuredRow[kBayerPlanes];
            for (int p = 0; p < kBayerPlanes; ++p) {
                energy[p] = planes[p].energy.ptr<float>(v);
                coarse[p] = planes[p].coarseEnergy.ptr<float>(v);
                share[p] = planes[p].validShare.ptr<float>(v);
                measuredRow[p] = measured[p].ptr<float>(v);
            }
            pooledRow(margin.cols, energy, coarse, share, measuredRow, bounds, margin.ptr<float>(v));
        }
    });
    return margin;
}

void mergeByWindow(const PlanePair& in, const PlaneAgreement& agreement, const cv::Mat& pooled,
                   const CameraNoise& noise, const FusionOptions& options, cv::Mat& fused, cv::Mat& views) {
    const MergeBounds bounds = chiSquareBounds(options.tolerance, options.filledTolerance, options.lowpassTolerance,
                                               windowSamples(options), options.lowpass);
    const float rampScale = options.rampWidth > 0 ? static_cast<float>(0.5 / options.rampWidth) : 0.f;
    const int width = in.primary.cols;
    const bool unequal = noise.primary.a != noise.secondary.a || noise.primary.b != noise.secondary.b;
    const float halfQuantum = static_cast<float>(0.5 * kQuantum * kQuantum);
    const LevelNoise levelNoise{static_cast<float>(noise.primary.a), static_cast<float>(noise.primary.b) + halfQuantum,
                                static_cast<float>(noise.secondary.a), static_cast<float>(noise.secondary.b) + halfQuantum};
    fused.create(in.primary.size(), CV_32FC1);
    views.create(in.primary.size(), CV_32FC1);
    for (int v = 0; v < in.primary.rows; ++v) {
        const float* pm = in.primary.ptr<float>(v);
        const float* ps = in.warped.ptr<float>(v);
        const float* ok = in.valid.ptr<float>(v);
        const float* e = agreement.energy.ptr<float>(v);
        const float* ec = agreement.coarseEnergy.ptr<float>(v);
        const float* share = agreement.validShare.ptr<float>(v);
        const float* pooledRow = pooled.ptr<float>(v);
        const float* warpScale = in.warpScale.ptr<float>(v);
        const float* measured = in.measured.ptr<float>(v);
        float* out = fused.ptr<float>(v);
        float* count = views.ptr<float>(v);
        const float* level = in.level.ptr<float>(v);
        if (unequal)
            mergeRow<true>(width, pm, ps, ok, e, ec, share, pooledRow, warpScale, measured, level, bounds, levelNoise, rampScale, out,
                           count);
        else
            mergeRow<false>(width, pm, ps, ok, e, ec, share, pooledRow, warpScale, measured, level, bounds, levelNoise, rampScale, out,
                            count);
    }
}

// The median of a sparse sample of the mosaic (every 5th column of every 7th row, co-prime with
// the CFA's period so that all four colours count): enough for a frame's typical level.
double sampledMedian(const cv::Mat& mosaic) {
    std::vector<float> samples;
    samples.reserve(static_cast<size_t>(mosaic.rows / 7 + 1) * (mosaic.cols / 5 + 1));
    for (int v = 0; v < mosaic.rows; v += 7) {
        const float* row = mosaic.ptr<float>(v);
        for (int u = v % 5; u < mosaic.cols; u += 5) samples.push_back(row[u]);
    }
    return median(samples);
}

}  // namespace

std::optional<FusionOptions> parseFusionTolerances(const std::string& text) {
    std::vector<double> values;
    std::size_t at = 0;
    while (at <= text.size()) {
        const std::size_t comma = std::min(text.find(',', at), text.size());
        const std::string field = text.substr(at, comma - at);
        char* end = nullptr;
        const double value = std::strtod(field.c_str(), &end);
        if (field.empty() || *end != '\0' || !std::isfinite(value) || value <= 0 || value > 1000) return std::nullopt;
        values.push_back(value);
        at = comma + 1;
    }
    if (values.size() != 3 && values.size() != 6) return std::nullopt;
    FusionOptions options;
    options.tolerance = values[0];
    options.filledTolerance = values[1];
    options.lowpassTolerance = values[2];
    if (values.size() == 6) {
        options.pooledTolerance = values[3];
        options.pooledFilledTolerance = values[4];
        options.pooledLowpassTolerance = values[5];
    }
    return options;
}

std::string fusionTolerancesText(const FusionOptions& options) {
    const FusionOptions defaults;
    char text[192];
    int n = std::snprintf(text, sizeof text, "%g,%g,%g", options.tolerance, options.filledTolerance, options.lowpassTolerance);
    if (options.pooledTolerance != defaults.pooledTolerance || options.pooledFilledTolerance != defaults.pooledFilledTolerance ||
        options.pooledLowpassTolerance != defaults.pooledLowpassTolerance)
        std::snprintf(text + n, sizeof text - n, ",%g,%g,%g", options.pooledTolerance, options.pooledFilledTolerance,
                      options.pooledLowpassTolerance);
    return text;
}

FusedMosaic fuseViews(const cv::Mat& primary, const WarpedView& warped, const BayerFormat& format,
                      const NoiseParams& noise, const FusionOptions& options) {
    const FusedPlanes planes = fuseViewPlanes(primary, warped, format, noise, options);
    return {unpackPlanes(planes.mosaic, format), unpackPlanes(planes.views, format)};
}

int agreementRadius(const NoiseParams& noise, double medianLevel) {
    const double level = std::max(medianLevel, 1e-4);
    const double relative = std::sqrt(noise.variance(level)) / level;
    return relative > 0.25 ? 3 : relative > 0.125 ? 2 : 1;
}

FusedPlanes fuseViewPlanes(const cv::Mat& primary, const WarpedView& warped, const BayerFormat& format,
                           const NoiseParams& noise, const FusionOptions& requested) {
    CV_Assert(primary.size() == warped.mosaic.size() && warped.valid.size() == primary.size());
    const CameraNoise cameras{noise, warped.sourceNoise.value_or(noise)};
    FusionOptions options = requested;
    // The tests judge the difference of the views, whose noise is both cameras': the rule was
    // chosen on equal cameras, so it reads their mean.
    const NoiseParams meanNoise{0.5 * (cameras.primary.a + cameras.secondary.a),
                                0.5 * (cameras.primary.b + cameras.secondary.b)};
    if (options.radius <= 0) options.radius = agreementRadius(meanNoise, sampledMedian(primary));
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
    std::array<cv::Mat, kBayerPlanes> levelled, primaryLevel;
    std::array<PlaneAgreement, kBayerPlanes> agreement;
    cv::parallel_for_(cv::Range(0, kBayerPlanes), [&](const cv::Range& planes) {
        for (int p = planes.start; p < planes.end; ++p) {
            cv::Mat validShare, coarseValidShare;
            cv::blur(m[p], primaryLevel[p], levelWindow, {-1, -1}, cv::BORDER_REFLECT_101);
            cv::blur(valid[p], validShare, levelWindow, {-1, -1}, cv::BORDER_REFLECT_101);
            cv::blur(valid[p], coarseValidShare, coarseWindow, {-1, -1}, cv::BORDER_REFLECT_101);
            // Coarse first, then fine: what the wide window corrects with little noise (the
            // cameras' gain and colour, smooth lighting changes) the fine one need not. The
            // coarse levels compare the two views on the same (valid) samples.
            levelled[p] = levelOnPrimary(s[p], weightedMean(s[p], valid[p], coarseValidShare, coarseWindow),
                                         weightedMean(m[p], valid[p], coarseValidShare, coarseWindow), cameras,
                                         coarseWindow.area());
            levelled[p] = levelOnPrimary(levelled[p], weightedMean(levelled[p], valid[p], validShare, levelWindow),
                                         primaryLevel[p], cameras, levelWindow.area());
            agreement[p] = measureAgreement({m[p], levelled[p], valid[p], primaryLevel[p], scale[p], measured[p]},
                                            cameras, options);
        }
    });
    const cv::Mat pooled = pooledMargin(agreement, measured, options);
    FusedPlanes out;
    cv::parallel_for_(cv::Range(0, kBayerPlanes), [&](const cv::Range& planes) {
        for (int p = planes.start; p < planes.end; ++p)
            mergeByWindow({m[p], levelled[p], valid[p], primaryLevel[p], scale[p], measured[p]}, agreement[p], pooled,
                          cameras, options, out.mosaic[p], out.views[p]);
    });
    return out;
}

}  // namespace stereoisp
