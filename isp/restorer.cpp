#include "isp/restorer.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

#include "isp/classic.h"
#include "isp/demosaic.h"
#include "isp/mosaic.h"

namespace stereoisp {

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
    explicit FusedBilinearRestorer(const FusionOptions& fusion) : fusion_(fusion) {}
    std::string name() const override { return "fused-bilinear"; }
    bool usesSecondary() const override { return true; }
    std::optional<FusionOptions> fusesFirst() const override { return fusion_; }
    cv::Mat restore(const RestoreInput& input) override {
        if (!input.warped) return demosaicBilinear(input.primary, input.format);
        const FusedMosaic fused = fuseViews(input.primary, *input.warped, input.format, input.noise, fusion_);
        return demosaicBilinear(fused.mosaic, input.format);
    }

private:
    FusionOptions fusion_;
};

class ClassicRestorer final : public Restorer {
public:
    std::string name() const override { return "classic"; }
    bool usesSecondary() const override { return false; }
    cv::Mat restore(const RestoreInput& input) override {
        return classicRestore(input.primary, input.format, input.noise);
    }
};

}  // namespace

std::unique_ptr<Restorer> makeBilinearRestorer() { return std::make_unique<BilinearRestorer>(); }
std::unique_ptr<Restorer> makeClassicRestorer() { return std::make_unique<ClassicRestorer>(); }
std::unique_ptr<Restorer> makeFusedBilinearRestorer(const FusionOptions& fusion) {
    return std::make_unique<FusedBilinearRestorer>(fusion);
}

namespace {

class LinearColourRestorer final : public Restorer {
public:
    LinearColourRestorer(std::unique_ptr<Restorer> inner, std::optional<FusionOptions> fusion, const ColourMetadata& colour,
                         ColourStageOptions stages)
        : inner_(std::move(inner)), fuse_(fusion.has_value()), fusion_(fusion.value_or(FusionOptions{})), colour_(colour),
          automatic_(std::move(stages.automaticWhiteBalance)),
          shading_(std::move(stages.lensShading)), tuning_(std::move(stages.tuning)),
          whiteBalancePeriod_(static_cast<uint64_t>(std::max(stages.whiteBalancePeriod, 1))) {
        if (shading_) {
            shadingGains_ = lensShadingGainMap(shading_->table());
            colour_.lensShading = true;
            // The ratio of the two lenses at one light: their colour shading moves with the light
            // alike, the vignetting not at all.
            if (fuse_ && stages.secondaryLensShading) {
                validateLensShading(*stages.secondaryLensShading);
                const cv::Size secondary = stages.secondaryLensShading->imageSize, primary = shading_->table().imageSize;
                if (secondary != primary)
                    throw std::invalid_argument("the secondary lens's shading table is for " + std::to_string(secondary.width) +
                                                "x" + std::to_string(secondary.height) + " frames, the primary's for " +
                                                std::to_string(primary.width) + "x" + std::to_string(primary.height));
                secondaryShading_ = std::move(stages.secondaryLensShading);
                primaryAtFirstLight_ = shading_->table();
            }
        }
        colour_.linearOutput = stages.linearOutput;
    }
    std::string name() const override { return (fuse_ ? "linear-fused(" : "linear(") + inner_->name() + ")"; }
    bool usesSecondary() const override { return fuse_; }
    std::optional<ColourMetadata> colourUsed() const override { return used_; }
    std::optional<LensShading> secondaryLensShading() const override { return secondaryShading_; }

    cv::Mat restore(const RestoreInput& in) override {
        const cv::Size shadingSize = shading_ ? shading_->table().imageSize : cv::Size();
        if (shading_ && in.primary.size() != shadingSize)
            throw std::invalid_argument("lens shading for " + std::to_string(shadingSize.width) + "x" +
                                        std::to_string(shadingSize.height) + " frames, but a frame is " +
                                        std::to_string(in.primary.cols) + "x" + std::to_string(in.primary.rows));
        ColourMetadata colour = colour_;
        if (automatic_) colour.whiteBalance = smoothedWhiteBalance(in.primary, in.format), colour.estimated = true;
        std::optional<WarpedView> shadedSecondary;
        if (fuse_ && in.warped && secondaryShading_ && !in.warped->sourceGains.empty()) {
            if (primaryGainsForSecondary_.empty())
                primaryGainsForSecondary_ = lensShadingMosaicGains(primaryAtFirstLight_, in.format);
            shadedSecondary =
                shadedLikePrimary(*in.warped, primaryGainsForSecondary_, in.warped->sourceNoise.value_or(in.noise));
        }
        colour.secondaryLensShading = shadedSecondary.has_value();
        const WarpedView* warped = fuse_ ? (shadedSecondary ? &*shadedSecondary : in.warped) : nullptr;
        cv::Mat camera = restoreLinearRaw(*inner_, in.primary, warped, in.format, in.noise, colour.whiteBalance, fusion_);
        if (tuning_) {
            // The matrix measured nearest the light these gains balance.
            colour.colourTemperature = tuning_->colourTemperatureOf(colour.whiteBalance);
            colour.cameraToSrgb = tuning_->matrixAt(colour.colourTemperature);
            // A tuning's colour shading follows that light too (the next estimate sees it).
            if (shading_ && shading_->follow(colour.colourTemperature)) {
                shadingGains_ = lensShadingGainMap(shading_->table());
                shadingMosaicGains_.release();
            }
        }
        used_ = colour;
        const cv::Mat gains = shading_ ? shadingGains_ : cv::Mat();
        return colour.linearOutput ? cameraToLinearSrgb(camera, colour.cameraToSrgb, gains)
                                   : cameraToDisplay(camera, colour.cameraToSrgb, gains);
    }

private:
    // An estimate now and then (each frame at first), and on every frame an exponential average
    // of the log gains towards the latest: a static scene gets steady gains (no flicker); a new
    // light is followed within about 20 frames of the next estimate.
    std::array<double, 3> smoothedWhiteBalance(const cv::Mat& mosaic, const BayerFormat& format) {
        if (frames_ < kWhiteBalanceStartupFrames || frames_ % whiteBalancePeriod_ == 0) {
            // The corners' colour shading would otherwise tint the estimate.
            if (shading_ && shadingMosaicGains_.empty())
                shadingMosaicGains_ = lensShadingMosaicGains(shading_->table(), format);
            auto estimate = automatic_->estimate(shading_ ? cv::Mat(mosaic.mul(shadingMosaicGains_)) : mosaic, format);
            // A sensor's lights lie near its white-point curve (libcamera's AWB searches along it).
            if (tuning_) estimate = tuning_->constrainedToCurve(estimate);
            const double exposure = colour_.whiteBalance[1];  // the camera's brightness gain stays
            for (int c = 0; c < 3; ++c) targetLogGains_[c] = std::log(estimate[c] * exposure);
        }
        for (int c = 0; c < 3; ++c)
            logGains_[c] = frames_ == 0 ? targetLogGains_[c] : logGains_[c] + 0.1 * (targetLogGains_[c] - logGains_[c]);
        ++frames_;
        return {std::exp(logGains_[0]), std::exp(logGains_[1]), std::exp(logGains_[2])};
    }

    std::unique_ptr<Restorer> inner_;
    bool fuse_;
    FusionOptions fusion_;
    ColourMetadata colour_;
    std::optional<WhiteBalanceModel> automatic_;
    std::optional<LensShadingSource> shading_;
    std::optional<ColourTuning> tuning_;
    cv::Mat shadingGains_;        // CV_32FC3, the frame's size
    cv::Mat shadingMosaicGains_;  // CV_32FC1, per CFA sample; made at the first estimate after a new table
    std::optional<LensShading> secondaryShading_;
    LensShading primaryAtFirstLight_;   // the primary's table at the light secondaryShading_ holds
    cv::Mat primaryGainsForSecondary_;  // its mosaic gains, made at the first fused frame
    uint64_t whiteBalancePeriod_;
    std::array<double, 3> targetLogGains_{0, 0, 0};  // the latest estimate's
    std::array<double, 3> logGains_{0, 0, 0};
    uint64_t frames_ = 0;
    std::optional<ColourMetadata> used_;
};

}  // namespace

cv::Mat restoreLinearRaw(Restorer& restorer, const cv::Mat& primary, const WarpedView* warped,
                         const BayerFormat& format, const NoiseParams& noise, const std::array<double, 3>& wb,
                         const FusionOptions& fusion) {
    if (restorer.domain() == Restorer::Domain::LinearRaw && restorer.usesSecondary()) {
        // A linear-raw stereo restorer (fused-stereonet) fuses the views itself.
        cv::Mat rgb = restorer.restore({primary, warped, format, noise});
        cv::multiply(rgb, cv::Scalar(wb[0], wb[1], wb[2]), rgb);
        return rgb;
    }
    cv::Mat raw = primary;
    std::optional<cv::Mat> views;
    if (warped) {
        FusedMosaic fused = fuseViews(primary, *warped, format, noise, fusion);
        raw = fused.mosaic;
        views = fused.views;
    }
    const cv::Mat* viewsPointer = views ? &*views : nullptr;
    if (restorer.domain() == Restorer::Domain::LinearRaw) {
        cv::Mat rgb = restorer.restore({raw, nullptr, format, noise, viewsPointer});
        cv::multiply(rgb, cv::Scalar(wb[0], wb[1], wb[2]), rgb);
        return rgb;
    }
    const cv::Mat balanced = whiteBalanceMosaic(raw, format, wb);
    const NoiseParams encodedNoise = noiseAfterGamma(noise, cv::mean(whiteBalanceMosaic(primary, format, wb))[0], wb[1]);
    return gammaDecode(restorer.restore({gammaEncode(balanced), nullptr, format, encodedNoise, viewsPointer}));
}

std::unique_ptr<Restorer> makeLinearColourRestorer(std::unique_ptr<Restorer> singleView, std::optional<FusionOptions> fusion,
                                                   const ColourMetadata& colour, ColourStageOptions stages) {
    return std::make_unique<LinearColourRestorer>(std::move(singleView), fusion, colour, std::move(stages));
}

}  // namespace stereoisp
