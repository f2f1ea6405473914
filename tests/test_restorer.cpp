#include <gtest/gtest.h>

#include "aligned_pair.h"
#include "isp/mosaic.h"
#include "isp/restorer.h"
#include "offline/metrics.h"

using namespace stereoisp;
using stereoisp::fixtures::AlignedPair;
using stereoisp::fixtures::alignedPair;

TEST(Restorers, FusedBilinearBeatsSingleViewBilinearOnAlignedViews) {
    const AlignedPair pair = alignedPair("P10");
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    auto single = makeBilinearRestorer();
    auto fused = makeFusedBilinearRestorer();
    EXPECT_FALSE(single->usesSecondary());
    EXPECT_TRUE(fused->usesSecondary());
    const cv::Mat truth = toRgb8(pair.rgb);
    const double one = psnr8(single->restore({pair.raw.primary, nullptr, format, pair.raw.noise}), truth);
    const double two = psnr8(fused->restore({pair.raw.primary, &pair.warped, format, pair.raw.noise}), truth);
    // Twice the photons are worth up to 3 dB on the noisy input.
    std::printf("  bilinear %.2f dB, fused-bilinear %.2f dB: %+.2f dB\n", one, two, two - one);
    EXPECT_GT(two - one, 2.0);
    EXPECT_LT(two - one, 3.3);
}
