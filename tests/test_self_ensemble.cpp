// The geometric self-ensemble: the Bayer order under each map, the maps undone, and a
// restorer that commutes with the maps (bilinear, and the fusion with it) unchanged by it.
#include <gtest/gtest.h>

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

const SquareSymmetry kAll[8] = {{false, SquareSymmetry::kNoFlip}, {true, SquareSymmetry::kNoFlip}, {false, -1}, {true, -1},
                                {false, 1}, {false, 0}, {true, 1}, {true, 0}};

double largestDifference(const cv::Mat& a, const cv::Mat& b) { return cv::norm(a, b, cv::NORM_INF); }

}  // namespace

TEST(SelfEnsemble, AMappedMosaicIsTheMosaicOfTheMappedImageInTheMappedOrder) {
    for (const cv::Size size : {cv::Size(12, 8), cv::Size(11, 7)}) {  // odd sizes move the phase too
        const cv::Mat rgb = randomTexture(size.width, size.height, 3, 1.0);
        for (const auto order : {BayerFormat::Order::RGGB, BayerFormat::Order::GRBG, BayerFormat::Order::GBRG,
                                 BayerFormat::Order::BGGR}) {
            const BayerFormat format(order, 12);
            for (const SquareSymmetry symmetry : kAll) {
                const BayerFormat mapped = transformedFormat(format, symmetry, size);
                EXPECT_EQ(mapped.bitDepth(), 12u);
                EXPECT_EQ(largestDifference(applySymmetry(mosaicFromRgb(rgb, format), symmetry),
                                            mosaicFromRgb(applySymmetry(rgb, symmetry), mapped)),
                          0.0)
                    << BayerFormat::orderName(order) << " " << size << " transpose " << symmetry.transpose << " flip "
                    << symmetry.flip;
                EXPECT_EQ(largestDifference(undoSymmetry(applySymmetry(rgb, symmetry), symmetry), rgb), 0.0);
            }
        }
    }
}

TEST(SelfEnsemble, ARestorerThatCommutesWithTheMapsIsUnchanged) {
    // Bilinear demosaicking and the fusion (square windows, mirrored borders) commute with
    // every map, so their self-ensemble must give their own result: a wrong order or a map
    // not undone would differ by whole colours.
    const AlignedPair pair = alignedPair("P10");
    for (const auto order : {BayerFormat::Order::RGGB, BayerFormat::Order::GBRG}) {
        const BayerFormat format(order, 12);
        const RestoreInput input{pair.raw.primary, &pair.warped, format, pair.raw.noise};
        for (int transforms : {2, 4, 8}) {
            auto single = makeBilinearRestorer(), fused = makeFusedBilinearRestorer();
            auto singleEnsemble = makeSelfEnsembleRestorer(makeBilinearRestorer(), transforms);
            auto fusedEnsemble = makeSelfEnsembleRestorer(makeFusedBilinearRestorer(), transforms);
            EXPECT_EQ(fusedEnsemble->usesSecondary(), fused->usesSecondary());
            EXPECT_NE(fusedEnsemble->name().find("x" + std::to_string(transforms)), std::string::npos);
            EXPECT_LT(largestDifference(singleEnsemble->restore(input), single->restore(input)), 1e-5) << transforms;
            EXPECT_LT(largestDifference(fusedEnsemble->restore(input), fused->restore(input)), 1e-4) << transforms;
        }
    }
}

TEST(SelfEnsemble, OnlyWholeSubgroupsOfTheEightMaps) {
    EXPECT_THROW(makeSelfEnsembleRestorer(makeBilinearRestorer(), 3), std::invalid_argument);
    EXPECT_THROW(makeSelfEnsembleRestorer(makeBilinearRestorer(), 0), std::invalid_argument);
    EXPECT_NO_THROW(makeSelfEnsembleRestorer(makeBilinearRestorer(), 1));
}
