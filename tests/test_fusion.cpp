#include <cmath>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "aligned_pair.h"
#include "isp/fusion.h"
#include "isp/mosaic.h"
#include "isp/network_input.h"
#include "offline/synthesis.h"
#include "test_images.h"

using namespace stereoisp;
using stereoisp::fixtures::AlignedPair;
using stereoisp::fixtures::alignedPair;

namespace {

// Grey detail's amplitude in ThePooledTestRefusesAMismatchThePlanesShare: at P100 the plane tests
// alone let 69 % of it through, with the pooled tests 35 % (session 24).
constexpr double kSharedMismatch = 0.55;

double acceptedShare(const FusedMosaic& fused) { return cv::mean(cv::Mat(fused.views > 1.5f))[0] / 255.0; }

// The pair's secondary with texture of its own added, `amount` of the way to a different scene:
// a view that differs a little everywhere.
cv::Mat secondaryDifferingBy(const AlignedPair& pair, const BayerFormat& format, double amount) {
    const cv::Mat clean = mosaicFromRgb(pair.rgb, format);
    return pair.raw.secondary + 0.6 * (mosaicFromRgb(fixtures::randomTexture(128, 96, 5, 2.0), format) - clean) * amount;
}

}  // namespace

TEST(FuseViews, AveragesAlignedViewsAndHalvesTheNoise) {
    const AlignedPair pair = alignedPair("P10");
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const FusedMosaic fused = fuseViews(pair.raw.primary, pair.warped, format, pair.raw.noise);
    // (not quite 2: windows that pass only narrowly give the warped view less than half)
    EXPECT_GT(cv::mean(fused.views)[0], 1.9) << "aligned views should almost always agree";
    const cv::Mat clean = mosaicFromRgb(pair.rgb, format);
    const double singleMse = std::pow(cv::norm(pair.raw.primary, clean), 2);
    const double fusedMse = std::pow(cv::norm(fused.mosaic, clean), 2);
    EXPECT_NEAR(fusedMse / singleMse, 0.5, 0.05);
}

// A noisier secondary camera (4x the variance, another unit or gain): told its noise, the fusion
// tests agreement against both variances and weighs the views by them (1 / (1 + 1/4): 0.8 of
// the primary's variance); fused as equals it is refused or makes the mosaic noisier.
TEST(FuseViews, ANoisierSecondaryIsWeighedByItsOwnNoise) {
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const cv::Mat rgb = fixtures::randomTexture(128, 96, 31, 2.0);
    std::mt19937_64 rng(1000);
    const NoisyRawPair clean = synthesiseRawPair(rgb, rgb, format, NoiseCondition::clean(), rng);
    const NoiseParams primaryNoise = NoiseCondition::photons(10).paramsFor(cv::mean(clean.primary)[0]);
    const NoiseParams secondaryNoise{4 * primaryNoise.a, 4 * primaryNoise.b};
    cv::Mat primary = clean.primary.clone(), secondary = clean.secondary.clone();
    addNoise(primary, primaryNoise, rng);
    addNoise(secondary, secondaryNoise, rng);
    const cv::Mat allValid(rgb.size(), CV_8UC1, cv::Scalar(255));
    WarpedView known = alignedView(secondary, allValid);
    known.sourceNoise = secondaryNoise;
    const FusedMosaic weighed = fuseViews(primary, known, format, primaryNoise);
    const FusedMosaic asEquals = fuseViews(primary, alignedView(secondary, allValid), format, primaryNoise);
    const double singleMse = std::pow(cv::norm(primary, clean.primary), 2);
    const double weighedRatio = std::pow(cv::norm(weighed.mosaic, clean.primary), 2) / singleMse;
    const double equalRatio = std::pow(cv::norm(asEquals.mosaic, clean.primary), 2) / singleMse;
    std::printf("  mosaic MSE over the primary's: weighed %.3f (views %.3f), as equals %.3f (views %.3f)\n", weighedRatio,
                cv::mean(weighed.views)[0], equalRatio, cv::mean(asEquals.views)[0]);
    EXPECT_NEAR(weighedRatio, 0.8, 0.05);
    EXPECT_NEAR(cv::mean(weighed.views)[0], 1.25, 0.05);  // the noise left, as the network is told
    EXPECT_GT(equalRatio, 0.95);
    // Equal cameras named as such fuse exactly as without a secondary model.
    const AlignedPair pair = alignedPair("P10");
    WarpedView same = pair.warped;
    same.sourceNoise = pair.raw.noise;
    const FusedMosaic named = fuseViews(pair.raw.primary, same, format, pair.raw.noise);
    const FusedMosaic unnamed = fuseViews(pair.raw.primary, pair.warped, format, pair.raw.noise);
    EXPECT_EQ(cv::norm(named.mosaic, unnamed.mosaic, cv::NORM_INF), 0.0);
    EXPECT_EQ(cv::norm(named.views, unnamed.views, cv::NORM_INF), 0.0);
}

TEST(FuseViews, RefusesAViewThatDisagrees) {
    const AlignedPair pair = alignedPair("P100");
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const cv::Mat other = mosaicFromRgb(fixtures::randomTexture(128, 96, 99, 2.0), format);
    const WarpedView wrong = alignedView(other, pair.warped.valid);
    const FusedMosaic fused = fuseViews(pair.raw.primary, wrong, format, pair.raw.noise);
    EXPECT_LT(cv::mean(fused.views)[0], 1.2);
    WarpedView invalid = pair.warped;
    invalid.valid.setTo(0);
    EXPECT_EQ(cv::mean(fuseViews(pair.raw.primary, invalid, format, pair.raw.noise).views)[0], 1.0);
}

TEST(FuseViews, TheCoarseTestRefusesASmoothMismatchTheFineTestLetsThrough) {
    // Flat grey seen by both cameras, but the secondary carries a ripple (16 px period, too
    // fine for the re-levelling to remove) of 1.3 noise sigmas: too weak for the window's test on
    // single samples, plain after averaging over 3x3.
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const cv::Mat grey(128, 192, CV_32FC3, cv::Scalar::all(0.5));
    cv::Mat rippled = grey.clone();
    const auto condition = *NoiseCondition::parse("P100");
    const double sigma = std::sqrt(condition.paramsFor(0.5).variance(0.5));
    for (int y = 0; y < rippled.rows; ++y)
        for (int x = 0; x < rippled.cols; ++x)
            rippled.at<cv::Vec3f>(y, x) += cv::Vec3f::all(static_cast<float>(1.3 * sigma * std::sin(2 * CV_PI * x / 16.0)));
    std::mt19937_64 rng(7);
    const NoisyRawPair raw = synthesiseRawPair(grey, rippled, format, condition, rng);
    const WarpedView view = alignedView(raw.secondary, cv::Mat(grey.size(), CV_8UC1, cv::Scalar(255)));
    // In the 7x7 window of low light: in good light the default 3x3 has too few samples for
    // so weak a mismatch (NOTES.md, session 28).
    FusionOptions withCoarse;
    withCoarse.radius = 3;
    FusionOptions fineOnly = withCoarse;  // one plane's fine test: no coarse test, no pooled tests
    fineOnly.lowpass = 0;
    fineOnly.pooledTolerance = fineOnly.pooledFilledTolerance = 1000;
    const double fine = acceptedShare(fuseViews(raw.primary, view, format, raw.noise, fineOnly));
    const double both = acceptedShare(fuseViews(raw.primary, view, format, raw.noise, withCoarse));
    std::printf("  accepted: fine test only %.0f %%, with the coarse test %.0f %%\n", 100 * fine, 100 * both);
    EXPECT_GT(fine, 0.6);               // measured 90 %
    EXPECT_LT(both, 0.6 * fine);        // measured 2 %
}

TEST(FuseViews, FilledDisparityIsTestedMoreStrictly) {
    const AlignedPair pair = alignedPair("P100");
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    // A view that differs a little everywhere: half of it marked as filled, half measured.
    const cv::Mat secondary = secondaryDifferingBy(pair, format, 0.1);
    WarpedView view = alignedView(secondary, pair.warped.valid);
    view.measured = cv::Mat(secondary.size(), CV_8UC1, cv::Scalar(255));
    view.measured.colRange(0, 64).setTo(0);
    const FusedMosaic fused = fuseViews(pair.raw.primary, view, format, pair.raw.noise);
    const cv::Mat accepted = fused.views > 1.5f;
    const double filledShare = cv::mean(accepted.colRange(8, 56))[0] / 255.0;
    const double measuredShare = cv::mean(accepted.colRange(72, 120))[0] / 255.0;
    std::printf("  accepted: measured %.0f %%, filled %.0f %%\n", 100 * measuredShare, 100 * filledShare);
    EXPECT_LT(filledShare, measuredShare);
}

// The networks take the fusion's planes directly (no unpack and pack again): the same input,
// noise plane included, as from the unpacked mosaic and views.
TEST(FuseViews, ThePlanesGiveTheNetworkTheSameInputAsTheMosaic) {
    const AlignedPair pair = alignedPair("P10");
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const FusedMosaic fused = fuseViews(pair.raw.primary, pair.warped, format, pair.raw.noise);
    const FusedPlanes planes = fuseViewPlanes(pair.raw.primary, pair.warped, format, pair.raw.noise);
    ASSERT_GT(cv::mean(fused.views)[0], 1.5);  // the views map matters in the noise plane
    const NetworkInput fromMosaic = singleViewInput(fused.mosaic, pair.raw.noise, &fused.views);
    const NetworkInput fromPlanes = singleViewInput(planes.mosaic, pair.raw.noise, planes.views);
    ASSERT_EQ(fromMosaic.data.size(), fromPlanes.data.size());
    EXPECT_EQ(fromMosaic.halfWidth, fromPlanes.halfWidth);
    double worst = 0;
    for (std::size_t i = 0; i < fromMosaic.data.size(); ++i)
        worst = std::max(worst, static_cast<double>(std::abs(fromMosaic.data[i] - fromPlanes.data[i])));
    EXPECT_LT(worst, 1e-6);
}

// A network's own tolerances come from command lines and config files as "T,F,L"; anything
// else is refused, and a stricter test lets less of a slightly different view through.
TEST(FuseViews, TolerancesAreReadAsThreeNumbersAndAStricterTestRefusesMore) {
    const std::optional<FusionOptions> strict = parseFusionTolerances("1.5,0.75,1");
    ASSERT_TRUE(strict.has_value());
    EXPECT_DOUBLE_EQ(strict->tolerance, 1.5);
    EXPECT_DOUBLE_EQ(strict->filledTolerance, 0.75);
    EXPECT_DOUBLE_EQ(strict->lowpassTolerance, 1);
    EXPECT_EQ(strict->radius, FusionOptions{}.radius);
    EXPECT_EQ(fusionTolerancesText(*strict), "1.5,0.75,1");
    EXPECT_EQ(parseFusionTolerances(fusionTolerancesText(FusionOptions{}))->tolerance, FusionOptions{}.tolerance);
    for (const char* bad : {"", "2", "2,1", "2,1,1.5,3", "2,1,x", "0,1,1", "2,-1,1", "nan,1,1", "2,1,1.5 ", "2;1;1.5",
                            "2,1,1.5,", "2,1,1.5,4,2", "2,1,1.5,4,2,2.5,1", "2,1,1.5,4,0,2.5"})
        EXPECT_FALSE(parseFusionTolerances(bad).has_value()) << "'" << bad << "'";
    // Six numbers set the pooled tests too, and come back as six.
    const std::optional<FusionOptions> six = parseFusionTolerances("2,1,1.5,5,2.5,3");
    ASSERT_TRUE(six.has_value());
    EXPECT_DOUBLE_EQ(six->pooledTolerance, 5);
    EXPECT_DOUBLE_EQ(six->pooledFilledTolerance, 2.5);
    EXPECT_DOUBLE_EQ(six->pooledLowpassTolerance, 3);
    EXPECT_EQ(fusionTolerancesText(*six), "2,1,1.5,5,2.5,3");
    EXPECT_DOUBLE_EQ(strict->pooledTolerance, FusionOptions{}.pooledTolerance);

    const AlignedPair pair = alignedPair("P100");
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const cv::Mat secondary = secondaryDifferingBy(pair, format, 0.3);
    const WarpedView view = alignedView(secondary, pair.warped.valid);
    const double lenient = acceptedShare(fuseViews(pair.raw.primary, view, format, pair.raw.noise));
    const double stricter = acceptedShare(fuseViews(pair.raw.primary, view, format, pair.raw.noise, *strict));
    std::printf("  accepted: default %.0f %%, 1.5,0.75,1 %.0f %%\n", 100 * lenient, 100 * stricter);
    EXPECT_LT(stricter, lenient - 0.05);
}

// A mismatch every CFA plane shares (grey detail that only the secondary has, as a shifted edge
// or a moved shadow gives) at an amplitude one plane's test lets through: the pooled test, four
// planes' terms against bounds of that many, refuses it; truly equal views it leaves alone.
TEST(FuseViews, ThePooledTestRefusesAMismatchThePlanesShare) {
    const AlignedPair pair = alignedPair("P100");
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    cv::Mat grey;
    cv::cvtColor(fixtures::randomTexture(128, 96, 5, 1.0), grey, cv::COLOR_RGB2GRAY);
    cv::cvtColor(grey, grey, cv::COLOR_GRAY2RGB);
    const cv::Mat detail = mosaicFromRgb(grey, format);
    const cv::Mat secondary = pair.raw.secondary + kSharedMismatch * (detail - cv::mean(detail)[0]);
    const WarpedView view = alignedView(secondary, pair.warped.valid);
    FusionOptions withPooled;  // the 7x7 window, as in TheCoarseTestRefusesASmoothMismatch...
    withPooled.radius = 3;
    FusionOptions planesOnly = withPooled;
    planesOnly.pooledTolerance = planesOnly.pooledFilledTolerance = planesOnly.pooledLowpassTolerance = 1000;
    const double pooled = acceptedShare(fuseViews(pair.raw.primary, view, format, pair.raw.noise, withPooled));
    const double alone = acceptedShare(fuseViews(pair.raw.primary, view, format, pair.raw.noise, planesOnly));
    const double equalViews = acceptedShare(fuseViews(pair.raw.primary, pair.warped, format, pair.raw.noise, withPooled));
    const double equalAlone = acceptedShare(fuseViews(pair.raw.primary, pair.warped, format, pair.raw.noise, planesOnly));
    std::printf("  accepted: shared mismatch %.0f %% (plane tests alone %.0f %%), equal views %.1f %% (%.1f %%)\n",
                100 * pooled, 100 * alone, 100 * equalViews, 100 * equalAlone);
    EXPECT_GT(alone, 0.5);
    EXPECT_LT(pooled, alone - 0.2);
    EXPECT_GT(equalViews, equalAlone - 0.02);
}

// The verdict is a weight: with the ramp a view that differs a little gets partial shares
// (the views count between 1 and 2); all or nothing (rampWidth 0) gives none, and the view
// counts either not at all or fully.
TEST(FuseViews, AViewThatBarelyAgreesGetsAPartialShare) {
    const AlignedPair pair = alignedPair("P100");
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const cv::Mat secondary = secondaryDifferingBy(pair, format, 0.3);
    const WarpedView view = alignedView(secondary, pair.warped.valid);
    auto partialShare = [](const FusedMosaic& fused) {
        return cv::mean(cv::Mat((fused.views > 1.05f) & (fused.views < 1.9f)))[0] / 255.0;
    };
    FusionOptions allOrNothing;
    allOrNothing.rampWidth = 0;
    const double ramped = partialShare(fuseViews(pair.raw.primary, view, format, pair.raw.noise));
    const double stepped = partialShare(fuseViews(pair.raw.primary, view, format, pair.raw.noise, allOrNothing));
    std::printf("  partial shares: ramp %.0f %%, all or nothing %.1f %%\n", 100 * ramped, 100 * stepped);
    EXPECT_GT(ramped, 0.2);
    EXPECT_EQ(stepped, 0.0);
}

// The agreement window follows the noise: 7x7 plane samples where it is a third of the level
// (P10), 3x3 in good light, where a mismatch shows in few samples and a wide window would also
// refuse the good samples around it.
TEST(FuseViews, TheAgreementWindowNarrowsAsTheNoiseFalls) {
    auto radiusAt = [](const char* condition) {
        return agreementRadius(NoiseCondition::parse(condition)->paramsFor(0.5), 0.5);
    };
    EXPECT_EQ(radiusAt("P10"), 3);
    EXPECT_EQ(radiusAt("P30"), 2);
    EXPECT_EQ(radiusAt("P100"), 1);
    EXPECT_EQ(radiusAt("G10"), 1);
    EXPECT_EQ(agreementRadius(NoiseParams{}, 0.5), 1) << "clean views";
    EXPECT_EQ(agreementRadius(NoiseCondition::parse("P100")->paramsFor(0.5), 0.0), 3) << "black: all noise";

    // At P100, a 4x4-pixel patch the secondary does not share (a speck, a small occlusion).
    const AlignedPair pair = alignedPair("P100");
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    cv::Mat secondary = pair.raw.secondary.clone();
    const cv::Rect speck(60, 44, 4, 4);
    secondary(speck) += 0.4;
    const WarpedView view = alignedView(secondary, pair.warped.valid);
    FusionOptions wide;
    wide.radius = 3;
    const FusedMosaic adaptive = fuseViews(pair.raw.primary, view, format, pair.raw.noise);
    const FusedMosaic fixed = fuseViews(pair.raw.primary, view, format, pair.raw.noise, wide);
    auto refused = [](const FusedMosaic& fused, const cv::Rect& area) {
        return cv::countNonZero(cv::Mat(fused.views(area) < 1.5f));
    };
    const cv::Rect around(speck.x - 16, speck.y - 16, speck.width + 32, speck.height + 32);
    std::printf("  refused around the speck: %d samples with the adaptive window, %d with 7x7\n",
                refused(adaptive, around), refused(fixed, around));
    EXPECT_EQ(refused(adaptive, speck), speck.area()) << "the speck itself is refused either way";
    EXPECT_EQ(refused(fixed, speck), speck.area());
    EXPECT_LT(refused(adaptive, around), refused(fixed, around) / 2);
}
