#include "isp/restorer.h"

#include <cmath>

#include <opencv2/imgproc.hpp>

#include "isp/demosaic.h"
#include "isp/mosaic.h"

namespace stereoisp {

namespace {
constexpr int kLevelRadius = 3;  // 7x7 plane samples (14x14 pixels) set the local brightness
}  // namespace

FusedMosaic fuseViews(const cv::Mat& primary, const WarpedView& warped, const BayerFormat& format,
                      const NoiseParams& noise, int radius, double tolerance) {
    CV_Assert(primary.size() == warped.mosaic.size() && warped.valid.size() == primary.size());
    const BayerPlanes m = packPlanes(primary, format);
    const BayerPlanes s = packPlanes(warped.mosaic, format);
    cv::Mat validFloat;
    warped.valid.convertTo(validFloat, CV_32F, 1.0 / 255.0);
    const BayerPlanes valid = packPlanes(validFloat, format);
    const cv::Mat unitScale(primary.size(), CV_32FC1, cv::Scalar(1.f));
    const BayerPlanes scale = packPlanes(warped.noiseScale.empty() ? unitScale : warped.noiseScale, format);

    const cv::Size testWindow(2 * radius + 1, 2 * radius + 1);
    const cv::Size levelWindow(2 * kLevelRadius + 1, 2 * kLevelRadius + 1);
    const double samples = static_cast<double>(testWindow.area());
    const double quantum = 1.0 / 255.0;
    BayerPlanes fused, views;
    for (int p = 0; p < kBayerPlanes; ++p) {
        // Two cameras never see the same brightness (gain, vignetting, lighting): the warped
        // view keeps only its detail, re-levelled on the primary's local mean. Low
        // frequencies then come from the primary alone, so a view that is brighter, or
        // wrongly matched in a flat area, cannot bias the result.
        auto localMean = [&](const cv::Mat& plane, const cv::Mat& weight) {
            cv::Mat sum, count, mean;
            cv::blur(plane.mul(weight), sum, levelWindow, {-1, -1}, cv::BORDER_REFLECT_101);
            cv::blur(weight, count, levelWindow, {-1, -1}, cv::BORDER_REFLECT_101);
            cv::divide(sum, cv::max(count, 1e-6), mean);
            return mean;
        };
        const cv::Mat ones(m[p].size(), CV_32FC1, cv::Scalar(1.f));
        const cv::Mat primaryLevel = localMean(m[p], ones);
        // The level difference is itself noisy (std sqrt(2 var / N) over the N-sample window);
        // shrinking it by that much keeps equal-brightness views nearly as they are, so
        // no low-frequency noise is added where nothing needs correcting.
        // Illumination differences are multiplicative: the correction scales the warped
        // view (detail included) where there is light to measure, and shifts it in the dark.
        const cv::Mat warpedLevel = localMean(s[p], valid[p]);
        cv::Mat levelled(s[p].size(), CV_32FC1);
        for (int v = 0; v < levelled.rows; ++v) {
            const float* level = primaryLevel.ptr<float>(v);
            const float* theirs = warpedLevel.ptr<float>(v);
            const float* in = s[p].ptr<float>(v);
            float* out = levelled.ptr<float>(v);
            for (int u = 0; u < levelled.cols; ++u) {
                const float spread = static_cast<float>(std::sqrt(2.0 * noise.variance(level[u]) / levelWindow.area()));
                float o = level[u] - theirs[u];
                o = o > spread ? o - spread : (o < -spread ? o + spread : 0.f);
                constexpr float kDark = 0.02f;
                out[u] = theirs[u] > kDark && level[u] > kDark ? in[u] * (theirs[u] + o) / theirs[u] : in[u] + o;
            }
        }
        const cv::Mat diff = m[p] - levelled;
        cv::Mat energy, validShare;
        cv::blur(diff.mul(diff).mul(valid[p]), energy, testWindow, {-1, -1}, cv::BORDER_REFLECT_101);
        cv::blur(valid[p], validShare, testWindow, {-1, -1}, cv::BORDER_REFLECT_101);
        fused[p].create(m[p].size(), CV_32FC1);
        views[p].create(m[p].size(), CV_32FC1);
        for (int v = 0; v < m[p].rows; ++v) {
            const float* pm = m[p].ptr<float>(v);
            const float* ps = levelled.ptr<float>(v);
            const float* ok = valid[p].ptr<float>(v);
            const float* e = energy.ptr<float>(v);
            const float* share = validShare.ptr<float>(v);
            const float* level = primaryLevel.ptr<float>(v);
            const float* warpScale = scale[p].ptr<float>(v);
            float* out = fused[p].ptr<float>(v);
            float* count = views[p].ptr<float>(v);
            for (int u = 0; u < m[p].cols; ++u) {
                // Where both views show the same scene their detail difference is noise of
                // variance about 2 var(x); a chi-square bound on its window energy refuses
                // views whose texture differs (occlusions, wrong disparity, specularities).
                // (The bound keeps 2 var(x) even where interpolation made the warped sample
                // less noisy: interpolation also softens its detail, measured to cost more
                // accepted samples than it saves.)
                const double diffVariance = 2.0 * noise.variance(level[u]);
                const double bound = diffVariance * (1.0 + tolerance * std::sqrt(2.0 / samples)) + quantum * quantum;
                const bool agree = ok[u] > 0.5f && share[u] > 0.5f && e[u] <= bound * share[u];
                // Equal weights; the average's variance is (1 + scale) / 4 of one sample's,
                // which `views` records as an equivalent number of averaged samples.
                out[u] = agree ? 0.5f * (pm[u] + ps[u]) : pm[u];
                count[u] = agree ? 4.f / (1.f + warpScale[u]) : 1.f;
            }
        }
    }
    return {unpackPlanes(fused, format), unpackPlanes(views, format)};
}

namespace {

class BilinearRestorer final : public Restorer {
public:
    std::string name() const override { return "bilinear"; }
    bool usesSecondary() const override { return false; }
    cv::Mat restore(const RestoreInput& input) override {
        return demosaicBilinear(input.primary, input.format);
    }
};

class FusedBilinearRestorer final : public Restorer {
public:
    std::string name() const override { return "fused-bilinear"; }
    bool usesSecondary() const override { return true; }
    cv::Mat restore(const RestoreInput& input) override {
        if (!input.warped) return demosaicBilinear(input.primary, input.format);
        const FusedMosaic fused = fuseViews(input.primary, *input.warped, input.format, input.noise);
        return demosaicBilinear(fused.mosaic, input.format);
    }
};

}  // namespace

std::unique_ptr<Restorer> makeBilinearRestorer() { return std::make_unique<BilinearRestorer>(); }
std::unique_ptr<Restorer> makeFusedBilinearRestorer() { return std::make_unique<FusedBilinearRestorer>(); }

}  // namespace stereoisp
