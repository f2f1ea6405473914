#include "learned/learned_restorer.h"

#include "isp/network_input.h"
#include "models/demosaicnet.h"
#include "models/trainer.h"

namespace stereoisp {
namespace {

class LearnedRestorer final : public Restorer {
public:
    LearnedRestorer(LearnedKind kind, models::DemosaicNet net, const FusionOptions& fusion)
        : kind_(kind), net_(std::move(net)), fusion_(fusion) {}

    std::string name() const override {
        switch (kind_) {
        case LearnedKind::Single: return "demosaicnet(" + describeNet() + ")";
        case LearnedKind::Fused: return "fused-demosaicnet(" + describeNet() + ")";
        case LearnedKind::Stereo: return "stereo-demosaicnet(" + describeNet() + ")";
        case LearnedKind::FusedStereo: return "fused-stereonet(" + describeNet() + ")";
        }
        return "learned";
    }
    bool usesSecondary() const override { return kind_ != LearnedKind::Single; }
    Domain domain() const override {
        return net_.architecture().domain == models::Architecture::Domain::LinearRaw ? Domain::LinearRaw
                                                                                     : Domain::SrgbMosaic;
    }

    std::optional<FusionOptions> fusesFirst() const override {
        return kind_ == LearnedKind::Fused ? std::optional<FusionOptions>(fusion_) : std::nullopt;
    }

    cv::Mat restore(const RestoreInput& in) override {
        const RggbAlignment align = rggbAlignment(in.format);
        const cv::Mat primary = align.pad(in.primary);
        NetworkInput input;
        if (kind_ == LearnedKind::Stereo && in.warped) {
            input = stereoViewInput(primary, align.pad(in.warped->mosaic), align.pad(in.warped->valid), in.noise,
                                    net_.architecture().validity);
        } else if (kind_ == LearnedKind::Fused && in.warped && !align.padLeft && !align.padTop) {
            // RGGB: the fused planes are the network's planes (no unpacking and packing again).
            const FusedPlanes fused = fuseViewPlanes(in.primary, *in.warped, in.format, in.noise, fusion_);
            input = singleViewInput(fused.mosaic, in.noise, fused.views);
        } else if (kind_ == LearnedKind::Fused && in.warped) {
            const FusedMosaic fused = fuseViews(in.primary, *in.warped, in.format, in.noise, fusion_);
            const cv::Mat views = align.pad(fused.views);
            input = singleViewInput(align.pad(fused.mosaic), in.noise, &views);
        } else if (kind_ == LearnedKind::FusedStereo) {
            input = fusedStereoInputFor(in, align, primary);
        } else if (kind_ == LearnedKind::Stereo) {
            // No second view: the primary stands in for it, marked invalid.
            input = stereoViewInput(primary, primary, cv::Mat::zeros(primary.size(), CV_8UC1), in.noise,
                                    net_.architecture().validity);
        } else if (in.views) {
            const cv::Mat views = align.pad(*in.views);
            input = singleViewInput(primary, in.noise, &views);
        } else {
            input = singleViewInput(primary, in.noise);
        }
        output_.resize(3u * primary.total());
        net_.infer(input.data.data(), input.halfHeight, input.halfWidth, output_.data());
        const cv::Mat rgb = rgbFromPlanar(output_, primary.rows, primary.cols);
        if (!align.padLeft && !align.padTop) return rgb;  // already its own, uncropped
        return align.crop(rgb, in.primary.size()).clone();
    }

private:
    // The fusion's planes, the warped view and its validity; with no second view the primary
    // stands in as a fusion of one view, its warped copy marked invalid.
    NetworkInput fusedStereoInputFor(const RestoreInput& in, const RggbAlignment& align, const cv::Mat& primary) const {
        if (in.warped && !align.padLeft && !align.padTop) {
            const FusedPlanes fused = fuseViewPlanes(in.primary, *in.warped, in.format, in.noise, fusion_);
            return fusedStereoInput(fused.mosaic, fused.views, in.warped->mosaic, in.warped->valid, in.noise);
        }
        const BayerFormat rggb(BayerFormat::Order::RGGB, in.format.bitDepth());
        if (in.warped) {
            const FusedMosaic fused = fuseViews(in.primary, *in.warped, in.format, in.noise, fusion_);
            return fusedStereoInput(packPlanes(align.pad(fused.mosaic), rggb), packPlanes(align.pad(fused.views), rggb),
                                    align.pad(in.warped->mosaic), align.pad(in.warped->valid), in.noise);
        }
        const cv::Mat one(primary.size(), CV_32FC1, cv::Scalar(1));
        return fusedStereoInput(packPlanes(primary, rggb), packPlanes(one, rggb), primary,
                                cv::Mat::zeros(primary.size(), CV_8UC1), in.noise);
    }

    std::string describeNet() const {
        return net_.architecture().describe() + (net_.precision() == models::Precision::BFloat16 ? ", bf16" : "") +
               (net_.inferenceEngineName() == "onednn" ? ", onednn" : "");
    }
    LearnedKind kind_;
    models::DemosaicNet net_;
    FusionOptions fusion_;
    std::vector<float> output_;  // reused between frames
};

}  // namespace

LearnedKind learnedKindOf(const std::string& weights) {
    const models::Architecture arch = models::readArchitecture(weights);
    if (arch.kind == models::Architecture::Kind::Single) return LearnedKind::Fused;
    return arch.fused ? LearnedKind::FusedStereo : LearnedKind::Stereo;
}

std::unique_ptr<Restorer> makeLearnedRestorer(LearnedKind kind, const std::string& weights, const std::string& device,
                                              int threads, const FusionOptions& fusion, const std::string& precision) {
    models::setTorchThreads(threads);
    models::DemosaicNet net = models::DemosaicNet::load(weights);
    const models::Architecture& arch = net.architecture();
    const bool stereoNet = arch.kind == models::Architecture::Kind::Stereo;
    const bool fits = kind == LearnedKind::Stereo        ? stereoNet && !arch.fused
                      : kind == LearnedKind::FusedStereo ? stereoNet && arch.fused
                                                         : !stereoNet;
    if (!fits)
        throw models::ModelError(weights + " holds a " + arch.describe() + " network; this restorer needs a " +
                                 (kind == LearnedKind::Stereo        ? "stereo"
                                  : kind == LearnedKind::FusedStereo ? "fused stereo (stereo:...:fused)"
                                                                     : "single") +
                                 " one");
    net.to(device);
    net.setPrecision(models::resolvePrecision(precision, device));
    return std::make_unique<LearnedRestorer>(kind, std::move(net), fusion);
}

}  // namespace stereoisp
