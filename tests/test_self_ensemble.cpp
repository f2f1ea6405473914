// The geometric self-ensemble: the Bayer order under each map, the maps undone, and a
// restorer that commutes with the maps (bilinear, and the fusion with it) unchanged by it.
#include <gtest/gtest.h>

#include <algorithm>
#include <memory>
#include <optional>
#include <stdexcept>

#include "aligned_pair.h"
#include "isp/mosaic.h"
#include "isp/restorer.h"
#include "isp/self_ensemble.h"
#include "test_images.h"

using namespace stereoisp;
using stereoisp::fixtures::AlignedPair;
using stereoisp::fixtures::alignedPair;
using stereoisp::fixtures::randomTexture;

namespace {

double largestDifference(const cv::Mat& a, const cv::Mat& b) { return cv::norm(a, b, cv::NORM_INF); }

// Fused bilinear that does not say it fuses first: the ensemble must then map the warped view
// (mosaic and validity) along with the primary, as for the stereo networks.
class FusingWithoutSaying final : public Restorer {
public:
    std::string name() const override { return inner_->name(); }
    bool usesSecondary() const override { return true; }
    cv::Mat restore(const RestoreInput& input) override { return inner_->restore(input); }

private:
    std::unique_ptr<Restorer> inner_ = makeFusedBilinearRestorer();
};

// Says it fuses first and records what it is given.
class FusingFirst final : public Restorer {
public:
    std::string name() const override { return "fusing-first"; }
    bool usesSecondary() const override { return true; }
    std::optional<FusionOptions> fusesFirst() const override { return FusionOptions{}; }
    cv::Mat restore(const RestoreInput& input) override {
        ++calls;
        if (input.warped) ++withWarpedView;
        if (input.views) largestViews = std::max(largestViews, cv::norm(*input.views, cv::NORM_INF));
        return inner_->restore(input);
    }
    int calls = 0, withWarpedView = 0;
    double largestViews = 0;

private:
    std::unique_ptr<Restorer> inner_ = makeBilinearRestorer();
};

}  // namespace

TEST(SelfEnsemble, AMappedMosaicIsTheMosaicOfTheMappedImageInTheMappedOrder) {
    // Odd sizes move the phase too; a square one maps onto its own size.
    for (const cv::Size size : {cv::Size(12, 8), cv::Size(11, 7), cv::Size(10, 10)}) {
        const cv::Mat rgb = randomTexture(size.width, size.height, 3, 1.0);
        for (const auto order : {BayerFormat::Order::RGGB, BayerFormat::Order::GRBG, BayerFormat::Order::GBRG,
                                 BayerFormat::Order::BGGR}) {
            const BayerFormat format(order, 12);
            for (const SquareSymmetry symmetry : kSquareSymmetries) {
                const BayerFormat mapped = transformedFormat(format, symmetry, size);
                EXPECT_EQ(mapped.bitDepth(), 12u);
                EXPECT_EQ(largestDifference(applySymmetry(mosaicFromRgb(rgb, format), symmetry),
                                            mosaicFromRgb(applySymmetry(rgb, symmetry), mapped)),
                          0.0)
                    << BayerFormat::orderName(order) << " " << size << " transpose " << symmetry.transpose << " flip "
                    << symmetry.flip;
                const cv::Mat original = rgb.clone();
                EXPECT_EQ(largestDifference(undoSymmetry(applySymmetry(rgb, symmetry), symmetry), original), 0.0);
                EXPECT_EQ(largestDifference(rgb, original), 0.0) << "the input must stay as it was";
            }
        }
    }
}

TEST(SelfEnsemble, ARestorerThatCommutesWithTheMapsIsUnchanged) {
    // Bilinear demosaicking and the fusion (square windows, mirrored borders) commute with
    // every map, so their self-ensemble must give their own result: a wrong order or a map
    // not undone would differ by whole colours. Square views too: there a map keeps the size.
    const AlignedPair wide = alignedPair("P10");
    const cv::Rect squareCrop(0, 0, 96, 96);
    const AlignedPair square{
        wide.rgb(squareCrop).clone(),
        {wide.raw.primary(squareCrop).clone(), wide.raw.secondary(squareCrop).clone(), wide.raw.noise},
        alignedView(wide.warped.mosaic(squareCrop).clone(), wide.warped.valid(squareCrop).clone())};
    for (const AlignedPair* pair : {&wide, &square}) {
        for (const auto order : {BayerFormat::Order::RGGB, BayerFormat::Order::GBRG}) {
            const BayerFormat format(order, 12);
            const cv::Mat primary = pair->raw.primary.clone();
            const RestoreInput input{primary, &pair->warped, format, pair->raw.noise};
            for (int transforms : {2, 4, 8}) {
                auto single = makeBilinearRestorer(), fused = makeFusedBilinearRestorer();
                auto singleEnsemble = makeSelfEnsembleRestorer(makeBilinearRestorer(), transforms);
                auto fusedEnsemble = makeSelfEnsembleRestorer(makeFusedBilinearRestorer(), transforms);
                auto mappedFusionEnsemble = makeSelfEnsembleRestorer(std::make_unique<FusingWithoutSaying>(), transforms);
                EXPECT_EQ(fusedEnsemble->usesSecondary(), fused->usesSecondary());
                EXPECT_NE(fusedEnsemble->name().find("x" + std::to_string(transforms)), std::string::npos);
                EXPECT_LT(largestDifference(singleEnsemble->restore(input), single->restore(input)), 1e-5)
                    << pair->rgb.size() << " x" << transforms;
                EXPECT_LT(largestDifference(fusedEnsemble->restore(input), fused->restore(input)), 1e-4)
                    << pair->rgb.size() << " x" << transforms;
                EXPECT_LT(largestDifference(mappedFusionEnsemble->restore(input), fused->restore(input)), 1e-4)
                    << pair->rgb.size() << " x" << transforms << ", the warped view mapped";
                EXPECT_EQ(largestDifference(primary, pair->raw.primary), 0.0) << "the input must stay as it was";
            }
        }
    }
}

TEST(SelfEnsemble, OnlyWholeSubgroupsOfTheEightMaps) {
    EXPECT_THROW(makeSelfEnsembleRestorer(makeBilinearRestorer(), 3), std::invalid_argument);
    EXPECT_THROW(makeSelfEnsembleRestorer(makeBilinearRestorer(), 0), std::invalid_argument);
    EXPECT_NO_THROW(makeSelfEnsembleRestorer(makeBilinearRestorer(), 1));
}

TEST(SelfEnsemble, ARestorerThatFusesFirstGetsTheFusionMadeOnce) {
    // Every map then restores the one fusion as a single view told how many views it averages.
    const AlignedPair pair = alignedPair("P10");
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const RestoreInput input{pair.raw.primary, &pair.warped, format, pair.raw.noise};
    auto recorder = std::make_unique<FusingFirst>();
    FusingFirst& seen = *recorder;
    auto ensemble = makeSelfEnsembleRestorer(std::move(recorder), 4);
    ASSERT_TRUE(ensemble->fusesFirst().has_value());
    const cv::Mat restored = ensemble->restore(input);
    EXPECT_EQ(seen.calls, 4);
    EXPECT_EQ(seen.withWarpedView, 0);
    EXPECT_GT(seen.largestViews, 1.5);  // the aligned views were averaged
    // Bilinear commutes with the maps: the result is the fused mosaic demosaicked.
    EXPECT_LT(largestDifference(restored, makeFusedBilinearRestorer()->restore(input)), 1e-5);
    EXPECT_FALSE(makeSelfEnsembleRestorer(makeBilinearRestorer(), 2)->fusesFirst().has_value());
}
