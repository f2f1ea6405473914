#include "isp/self_ensemble.h"

#include <optional>
#include <stdexcept>
#include <string>

#include <opencv2/core.hpp>

namespace stereoisp {

BayerFormat transformedFormat(const BayerFormat& format, SquareSymmetry symmetry, cv::Size size) {
    const cv::Size mapped = symmetry.transpose ? cv::Size(size.height, size.width) : size;
    // Each sample of the mapped 2x2 tile comes from one place in the original; the tile's
    // colours, read in order, name the mapped order ("BGGR").
    std::string name;
    for (int i = 0; i < 4; ++i) {
        int x = i % 2, y = i / 2;
        if (symmetry.flip == 1 || symmetry.flip == -1) x = mapped.width - 1 - x;
        if (symmetry.flip == 0 || symmetry.flip == -1) y = mapped.height - 1 - y;
        name += "RGB"[static_cast<int>(symmetry.transpose ? format.colourAt(y, x) : format.colourAt(x, y))];
    }
    // The maps keep a Bayer tile a Bayer tile, so the name is always one of the four orders.
    return BayerFormat(BayerFormat::orderFromString(name).value(), format.bitDepth(), format.packing());
}

namespace {

// Every step writes a new image: an output header that shares the input's buffer would be
// written in place (cv::transpose of a square image transposed the caller's mosaic).
cv::Mat transposed(const cv::Mat& image) {
    cv::Mat out;
    cv::transpose(image, out);
    return out;
}
cv::Mat flipped(const cv::Mat& image, int flip) {
    cv::Mat out;
    cv::flip(image, out, flip);
    return out;
}

}  // namespace

cv::Mat applySymmetry(const cv::Mat& image, SquareSymmetry symmetry) {
    if (image.empty()) return image;
    const cv::Mat out = symmetry.transpose ? transposed(image) : image;
    return symmetry.flip == SquareSymmetry::kNoFlip ? out : flipped(out, symmetry.flip);
}

cv::Mat undoSymmetry(const cv::Mat& image, SquareSymmetry symmetry) {
    if (image.empty()) return image;
    // Flips undo themselves; the transpose was first, so it is undone last.
    const cv::Mat out = symmetry.flip == SquareSymmetry::kNoFlip ? image : flipped(image, symmetry.flip);
    return symmetry.transpose ? transposed(out) : out;
}

namespace {

class SelfEnsembleRestorer final : public Restorer {
public:
    SelfEnsembleRestorer(std::unique_ptr<Restorer> inner, int transforms)
        : inner_(std::move(inner)), transforms_(transforms) {}

    std::string name() const override { return inner_->name() + " x" + std::to_string(transforms_); }
    bool usesSecondary() const override { return inner_->usesSecondary(); }
    Domain domain() const override { return inner_->domain(); }
    std::optional<ColourMetadata> colourUsed() const override { return inner_->colourUsed(); }

    cv::Mat restore(const RestoreInput& in) override {
        // A restorer that fuses first gets the fusion, made once, as its one view: the maps then
        // share it (the fusion is what every map would make, up to its windows' borders).
        if (in.warped && !in.views) {
            if (const std::optional<FusionOptions> fusion = inner_->fusesFirst()) {
                const FusedMosaic fused = fuseViews(in.primary, *in.warped, in.format, in.noise, *fusion);
                return restoreMapped({fused.mosaic, nullptr, in.format, in.noise, &fused.views});
            }
        }
        return restoreMapped(in);
    }

    std::optional<FusionOptions> fusesFirst() const override { return inner_->fusesFirst(); }

private:
    cv::Mat restoreMapped(const RestoreInput& in) {
        cv::Mat sum;
        for (int i = 0; i < transforms_; ++i) {
            const SquareSymmetry symmetry = kSquareSymmetries[static_cast<std::size_t>(i)];
            const cv::Mat primary = applySymmetry(in.primary, symmetry);
            const BayerFormat format = transformedFormat(in.format, symmetry, in.primary.size());
            std::optional<WarpedView> warped;
            if (in.warped)
                warped = WarpedView{applySymmetry(in.warped->mosaic, symmetry), applySymmetry(in.warped->valid, symmetry),
                                    applySymmetry(in.warped->noiseScale, symmetry),
                                    applySymmetry(in.warped->measured, symmetry),
                                    applySymmetry(in.warped->sourceGains, symmetry), in.warped->sourceNoise};
            const cv::Mat views = in.views ? applySymmetry(*in.views, symmetry) : cv::Mat();
            const cv::Mat rgb = undoSymmetry(
                inner_->restore({primary, warped ? &*warped : nullptr, format, in.noise, in.views ? &views : nullptr}),
                symmetry);
            if (i == 0)
                sum = rgb.clone();
            else
                sum += rgb;
        }
        return sum / transforms_;
    }

    std::unique_ptr<Restorer> inner_;
    int transforms_;
};

}  // namespace

std::unique_ptr<Restorer> makeSelfEnsembleRestorer(std::unique_ptr<Restorer> inner, int transforms) {
    if (!isSelfEnsembleSize(transforms))
        throw std::invalid_argument("self-ensemble takes 1, 2, 4 or 8 transforms, not " + std::to_string(transforms));
    if (transforms == 1) return inner;
    return std::make_unique<SelfEnsembleRestorer>(std::move(inner), transforms);
}

}  // namespace stereoisp
