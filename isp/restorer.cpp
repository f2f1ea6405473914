#include "isp/restorer.h"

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
