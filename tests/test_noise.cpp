#include <cmath>
#include <cstdio>
#include <stdexcept>

#include <gtest/gtest.h>

#include "isp/noise.h"
#include "isp/raw_pair.h"
#include "offline/synthesis.h"
#include "test_images.h"

using namespace stereoisp;

TEST(NoiseCondition, ParsesProtocolConditions) {
    EXPECT_EQ(NoiseCondition::parse("P10")->name(), "P10");
    EXPECT_EQ(NoiseCondition::parse("G10")->name(), "G10");
    EXPECT_EQ(NoiseCondition::parse("clean")->name(), "clean");
    EXPECT_FALSE(NoiseCondition::parse("P"));
    EXPECT_FALSE(NoiseCondition::parse("Q10"));
    EXPECT_FALSE(NoiseCondition::parse("P-3"));
    EXPECT_FALSE(NoiseCondition::parse("P10x"));
}

TEST(NoiseCondition, ParametersFollowPhotonsAndSigma) {
    // alpha = 10 photons at mean 0.4: k = 25, a = 1 / k.
    EXPECT_NEAR(NoiseCondition::parse("P10")->paramsFor(0.4).a, 0.04, 1e-12);
    EXPECT_EQ(NoiseCondition::parse("P10")->paramsFor(0.4).b, 0.0);
    EXPECT_NEAR(NoiseCondition::parse("G10")->paramsFor(0.4).b, std::pow(10.0 / 255, 2), 1e-12);
    EXPECT_TRUE(NoiseCondition::clean().paramsFor(0.4).isClean());
}

TEST(NoiseCondition, OracleDoublesThePhotons) {
    EXPECT_EQ(NoiseCondition::parse("P10")->doubledPhotons().name(), "P20");
    const NoiseParams g = NoiseCondition::parse("G10")->doubledPhotons().paramsFor(0.5);
    EXPECT_NEAR(g.b, std::pow(10.0 / 255, 2) / 2, 1e-12);
}

TEST(Noise, PoissonGaussianMomentsMatchTheModel) {
    const NoiseParams params{0.02, 0.0004};
    cv::Mat mosaic(200, 200, CV_32FC1, cv::Scalar(0.3f));
    std::mt19937_64 rng(7);
    addNoise(mosaic, params, rng);
    cv::Scalar mean, stddev;
    cv::meanStdDev(mosaic, mean, stddev);
    EXPECT_NEAR(mean[0], 0.3, 0.003);
    EXPECT_NEAR(stddev[0] * stddev[0], params.variance(0.3), params.variance(0.3) * 0.05);
}

TEST(Noise, DarkPixelsAreNotClippedAtZero) {
    cv::Mat mosaic(100, 100, CV_32FC1, cv::Scalar(0.01f));
    std::mt19937_64 rng(8);
    addNoise(mosaic, {0.01, 0.0004}, rng);
    double minValue;
    cv::minMaxLoc(mosaic, &minValue);
    EXPECT_LT(minValue, -0.03) << "no clipping below 0 before the network";
    EXPECT_NEAR(cv::mean(mosaic)[0], 0.01, 0.002) << "so the mean stays unbiased";
}

// Nearly no shot noise (a training draw on a dark patch can give a = 1e-20): the noise is still
// drawn, by its Gaussian limit, rather than stalling the Poisson sampler on a mean of 1e19.
TEST(Noise, NearlyNoShotNoiseIsDrawnByItsGaussianLimit) {
    cv::Mat mosaic(64, 64, CV_32FC1, cv::Scalar(0.8f));
    std::mt19937_64 rng(9);
    const NoiseParams params{1e-20, 1e-6};
    addNoise(mosaic, params, rng);
    cv::Scalar mean, stddev;
    cv::meanStdDev(mosaic, mean, stddev);
    EXPECT_NEAR(mean[0], 0.8, 1e-4);
    EXPECT_NEAR(stddev[0] * stddev[0], params.variance(0.8), 0.1 * params.variance(0.8));
    // And a shot noise still large enough to see, just past the Poisson sampler's range.
    cv::Mat bright(64, 64, CV_32FC1, cv::Scalar(0.5f));
    const NoiseParams shot{2e-8, 0};
    addNoise(bright, shot, rng);
    cv::meanStdDev(bright, mean, stddev);
    EXPECT_NEAR(stddev[0] * stddev[0], shot.variance(0.5), 0.1 * shot.variance(0.5));
}

TEST(Noise, SameSeedSameDraw) {
    const cv::Mat rgb = fixtures::randomTexture(32, 32, 4);
    std::mt19937_64 a(1000), b(1000), c(1001);
    const auto condition = *NoiseCondition::parse("P10");
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const NoisyRawPair first = synthesiseRawPair(rgb, rgb, format, condition, a);
    const NoisyRawPair second = synthesiseRawPair(rgb, rgb, format, condition, b);
    const NoisyRawPair other = synthesiseRawPair(rgb, rgb, format, condition, c);
    EXPECT_EQ(cv::norm(first.primary, second.primary, cv::NORM_INF), 0.0);
    EXPECT_GT(cv::norm(first.primary, other.primary, cv::NORM_INF), 0.0);
    EXPECT_GT(cv::norm(first.primary, first.secondary, cv::NORM_INF), 0.0) << "views get independent noise";
}

TEST(Synthesis, CropsToEvenSizeAndSetsPhotonLevelOnTheMean) {
    const cv::Mat rgb = fixtures::randomTexture(33, 21, 5);
    std::mt19937_64 rng(1);
    const NoisyRawPair pair = synthesiseRawPair(rgb, rgb, BayerFormat(BayerFormat::Order::RGGB, 12),
                                                *NoiseCondition::parse("P100"), rng);
    EXPECT_EQ(pair.primary.size(), cv::Size(32, 20));
    // a = mean / alpha, where mean is that of the clean mosaic; close to the noisy mean.
    EXPECT_NEAR(pair.noise.a * 100, cv::mean(pair.primary)[0], 0.01);
}

namespace {

// Frames of one still scene (a ramp from black to white) with Poisson-Gaussian noise,
// clipped where a sensor clips: at the black floor and at white.
std::vector<cv::Mat> stillFrames(const NoiseParams& noise, int count) {
    cv::Mat ramp(96, 256, CV_32FC1);
    for (int y = 0; y < ramp.rows; ++y)
        for (int x = 0; x < ramp.cols; ++x) ramp.at<float>(y, x) = static_cast<float>(x) / (ramp.cols - 1);
    std::mt19937_64 rng(9);
    std::vector<cv::Mat> frames;
    for (int i = 0; i < count; ++i) {
        cv::Mat frame = ramp.clone();
        addNoise(frame, noise, rng);
        cv::min(cv::max(frame, -0.06), 1.0, frame);
        frames.push_back(frame);
    }
    return frames;
}

}  // namespace

TEST(NoiseFit, RecoversShotAndReadNoiseDespiteClipping) {
    const NoiseParams truth{0.02, 4e-4};
    const NoiseFit fit = fitNoiseModel(stillFrames(truth, 16));
    std::printf("  fitted a=%.5f b=%.6f (true 0.02, 0.0004) over %d levels\n", fit.params.a, fit.params.b, fit.bins);
    EXPECT_NEAR(fit.params.a, truth.a, 0.05 * truth.a);
    EXPECT_NEAR(fit.params.b, truth.b, 0.25 * truth.b);
    EXPECT_GT(fit.bins, 10);
}

TEST(NoiseFit, GaussianOnlyNoiseGivesNoShotTerm) {
    const NoiseParams truth{0.0, 1e-3};
    const NoiseFit fit = fitNoiseModel(stillFrames(truth, 8));
    EXPECT_LT(fit.params.a, 1e-4);
    EXPECT_NEAR(fit.params.b, truth.b, 0.05 * truth.b);
}

TEST(NoiseFit, RefusesTooFewOrMismatchedFrames) {
    EXPECT_THROW(fitNoiseModel(stillFrames({0.01, 0}, 1)), std::invalid_argument);
    std::vector<cv::Mat> frames = stillFrames({0.01, 0}, 3);
    frames[1] = frames[1].colRange(0, 100).clone();
    EXPECT_THROW(fitNoiseModel(frames), std::invalid_argument);
}

// A rig's exposure moves both cameras alike: the secondary's own model keeps its ratio to the
// primary's, part by part, and a pair's noise carries it along.
TEST(Noise, TheSecondarysNoiseFollowsThePrimarysInTheSameRatio) {
    const NoiseParams primaryThen{1e-3, 2e-5}, secondaryThen{3e-3, 1e-5};
    const NoiseParams now = noiseFollowing(secondaryThen, primaryThen, {2e-3, 8e-5});
    EXPECT_DOUBLE_EQ(now.a, 6e-3);
    EXPECT_DOUBLE_EQ(now.b, 4e-5);
    // A part the primary had none of stays as measured.
    EXPECT_DOUBLE_EQ(noiseFollowing(secondaryThen, {1e-3, 0}, {2e-3, 5e-5}).b, 1e-5);
    SensorInfo sensor;
    sensor.noise = primaryThen;
    RawPair pair;
    EXPECT_FALSE(secondaryNoiseOf(sensor, pair));  // no model of its own: the primary's
    sensor.secondaryNoise = secondaryThen;
    EXPECT_DOUBLE_EQ(secondaryNoiseOf(sensor, pair)->a, 3e-3);
    pair.noise = NoiseParams{2e-3, 8e-5};
    EXPECT_DOUBLE_EQ(secondaryNoiseOf(sensor, pair)->b, 4e-5);
    pair.secondaryNoise = NoiseParams{5e-3, 7e-5};  // the pair's own (a still shot at its own gain)
    EXPECT_DOUBLE_EQ(secondaryNoiseOf(sensor, pair)->a, 5e-3);
    sensor.secondaryNoise.reset();
    EXPECT_DOUBLE_EQ(secondaryNoiseOf(sensor, pair)->b, 7e-5);
}
