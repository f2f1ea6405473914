#include "isp/restorer.h"

#include <cmath>

#include <opencv2/imgproc.hpp>

#include "isp/demosaic.h"
#include "isp/mosaic.h"

namespace stereoisp {

FusedMosaic fuseViews(const cv::Mat& primary, const WarpedView& warped, const BayerFormat& format,
                      const NoiseParams& noise, int radius, double tolerance) {
    CV_Assert(primary.size() == warped.mosaic.size() && warped.valid.size() == primary.size());
    const BayerPlanes m = packPlanes(primary, format);
    const BayerPlanes s = packPlanes(warped.mosaic, format);
    cv::Mat validFloat;
    warped.valid.convertTo(validFloat, CV_32F, 1.0 / 255.0);
    const BayerPlanes valid = packPlanes(validFloat, format);

    const cv::Size window(2 * radius + 1, 2 * radius + 1);
    const double samples = static_cast<double>(window.area());
    BayerPlanes fused, views;
    for (int p = 0; p < kBayerPlanes; ++p) {
        const cv::Mat diff = m[p] - s[p];
        cv::Mat meanDiff, meanSquaredDiff, meanSignal;
        cv::blur(diff, meanDiff, window, {-1, -1}, cv::BORDER_REFLECT_101);
        cv::blur(diff.mul(diff), meanSquaredDiff, window, {-1, -1}, cv::BORDER_REFLECT_101);
        cv::blur(m[p], meanSignal, window, {-1, -1}, cv::BORDER_REFLECT_101);
        fused[p].create(m[p].size(), CV_32FC1);
        views[p].create(m[p].size(), CV_32FC1);
        for (int v = 0; v < m[p].rows; ++v) {
            const float* pm = m[p].ptr<float>(v);
            const float* ps = s[p].ptr<float>(v);
            const float* ok = valid[p].ptr<float>(v);
            const float* diff = meanDiff.ptr<float>(v);
            const float* squared = meanSquaredDiff.ptr<float>(v);
            const float* signal = meanSignal.ptr<float>(v);
            float* out = fused[p].ptr<float>(v);
            float* count = views[p].ptr<float>(v);
            for (int u = 0; u < m[p].cols; ++u) {
                // Where the views show the same scene, their difference is pure noise of
                // variance 2 var(x): its window mean must be near 0 (no offset) and its
                // window energy near 2 var(x) (no texture mismatch, a chi-square bound).
                const double diffVariance = 2.0 * noise.variance(signal[u]);
                const double quantum = 1.0 / 255.0;
                const bool meanAgrees = std::abs(diff[u]) <= tolerance * std::sqrt(diffVariance / samples) + quantum;
                const bool energyAgrees =
                    squared[u] <= diffVariance * (1.0 + tolerance * std::sqrt(2.0 / samples)) + quantum * quantum;
                const bool agree = ok[u] > 0.5f && meanAgrees && energyAgrees;
                out[u] = agree ? 0.5f * (pm[u] + ps[u]) : pm[u];
                count[u] = agree ? 2.f : 1.f;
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
