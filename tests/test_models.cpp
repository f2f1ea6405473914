// The LibTorch networks: layout, weights files, batch-norm folding, training, and the
// restorers built on them.
#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "isp/demosaic.h"
#include "isp/mosaic.h"
#include "isp/network_input.h"
#include "learned/learned_restorer.h"
#include "models/demosaicnet.h"
#include "models/trainer.h"
#include "offline/metrics.h"
#include "offline/training_data.h"
#include "recording_fixture.h"
#include "test_images.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;
using models::Architecture;
using models::DemosaicNet;

namespace {

std::vector<float> randomInput(const Architecture& a, int h, int w, uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<float> uniform(0.f, 1.f);
    std::vector<float> input(static_cast<std::size_t>(a.inputPlanes()) * h * w);
    for (float& v : input) v = uniform(rng);
    return input;
}

std::vector<float> infer(DemosaicNet& net, const std::vector<float>& input, int h, int w) {
    std::vector<float> out(3u * 4 * h * w);
    net.infer(input.data(), h, w, out.data());
    return out;
}

}  // namespace

TEST(Architecture, ParsesAndRefuses) {
    const Architecture a = models::parseArchitecture("stereo:D15xW128:F16:validity");
    EXPECT_EQ(a.kind, Architecture::Kind::Stereo);
    EXPECT_EQ(a.depth, 15);
    EXPECT_EQ(a.width, 128);
    EXPECT_TRUE(a.validity);
    EXPECT_EQ(a.inputPlanes(), 10);
    EXPECT_EQ(models::parseArchitecture(a.describe()), a);
    EXPECT_EQ(models::parseArchitecture("single:D5xW32:F16").inputPlanes(), 5);
    EXPECT_THROW(models::parseArchitecture("triple:D5xW32"), models::ModelError);
    EXPECT_THROW(models::parseArchitecture("single:D5xW32:validity"), models::ModelError);
    EXPECT_THROW(models::parseArchitecture("single:D0xW32"), models::ModelError);
}

TEST(DemosaicNet, PaperConfigurationHasAboutTheStatedParameters) {
    // StereoISP: D = 15 layers of 2W = 128 channels, "~2.2 M parameters".
    const DemosaicNet paper(models::parseArchitecture("stereo:D15xW128:F16"), 1);
    EXPECT_GT(paper.parameterCount(), 2000000);
    EXPECT_LT(paper.parameterCount(), 2400000);
}

TEST(DemosaicNet, OutputHasTheInputsFullResolution) {
    DemosaicNet net(models::parseArchitecture("single:D2xW8:F6"), 3);
    const auto out = infer(net, randomInput(net.architecture(), 6, 10, 1), 6, 10);
    EXPECT_EQ(out.size(), 3u * 12 * 20);
    for (float v : out) ASSERT_TRUE(std::isfinite(v));
}

TEST(DemosaicNet, WeightsRoundTripAndBadFilesAreRefused) {
    TempDir dir;
    DemosaicNet net(models::parseArchitecture("stereo:D2xW8:F6:validity"), 4);
    const auto input = randomInput(net.architecture(), 4, 4, 2);
    const auto before = infer(net, input, 4, 4);
    net.save((dir / "a.sispnet").string());
    DemosaicNet loaded = DemosaicNet::load((dir / "a.sispnet").string());
    EXPECT_EQ(loaded.architecture(), net.architecture());
    EXPECT_EQ(infer(loaded, input, 4, 4), before);

    auto errorOf = [&](const std::string& file) {
        try {
            DemosaicNet::load(file);
        } catch (const models::ModelError& e) {
            return std::string(e.what());
        }
        return std::string();
    };
    EXPECT_NE(errorOf((dir / "missing.sispnet").string()).find("not found"), std::string::npos);
    writeFile(dir / "png.sispnet", "\x89PNG not weights");
    EXPECT_NE(errorOf((dir / "png.sispnet").string()).find("bad magic"), std::string::npos);
    std::string bytes = readFile(dir / "a.sispnet");
    std::string flipped = bytes;
    flipped[bytes.size() - 100] ^= 0x20;
    writeFile(dir / "flipped.sispnet", flipped);
    EXPECT_NE(errorOf((dir / "flipped.sispnet").string()).find("checksum"), std::string::npos);
    writeFile(dir / "cut.sispnet", bytes.substr(0, bytes.size() / 2));
    EXPECT_NE(errorOf((dir / "cut.sispnet").string()).find("truncated"), std::string::npos);
    // A file claiming another architecture than its tensors hold.
    std::string lying = bytes;
    const std::string arch = net.architecture().describe();
    const std::string other = "stereo:D2xW9:F6:validity";
    ASSERT_EQ(arch.size(), other.size());
    lying.replace(12, arch.size(), other);
    writeFile(dir / "lying.sispnet", lying);
    EXPECT_NE(errorOf((dir / "lying.sispnet").string()).find("do not match architecture"), std::string::npos);

    // The header alone: what the file declares, and the same refusals of what is not one.
    EXPECT_EQ(models::readArchitecture((dir / "a.sispnet").string()), net.architecture());
    EXPECT_EQ(models::readArchitecture((dir / "cut.sispnet").string()), net.architecture());
    EXPECT_THROW(models::readArchitecture((dir / "png.sispnet").string()), models::ModelError);
    EXPECT_THROW(models::readArchitecture((dir / "missing.sispnet").string()), models::ModelError);
    writeFile(dir / "short.sispnet", bytes.substr(0, 14));
    EXPECT_THROW(models::readArchitecture((dir / "short.sispnet").string()), models::ModelError);
}

TEST(DemosaicNet, FoldedBatchNormInferenceMatchesTheTrainedNetwork) {
    // Train a few steps so the batch-norm statistics are not the identity, then compare
    // inference (folded) with the unfolded eval-mode network, and after a save and reload.
    DemosaicNet net(models::parseArchitecture("stereo:D2xW8:F6"), 5);
    models::Trainer trainer(net, 1e-3);
    models::TrainingBatch batch{2, 4, 4, randomInput(net.architecture(), 4, 4, 7), std::vector<float>(2 * 3 * 8 * 8, 0.5f)};
    batch.input.resize(2 * 9 * 16);
    for (int i = 0; i < 5; ++i) trainer.step(batch);
    const auto input = randomInput(net.architecture(), 4, 4, 8);
    const auto folded = infer(net, input, 4, 4);
    std::vector<float> reference(folded.size());
    net.inferUnfolded(input.data(), 4, 4, reference.data());
    for (std::size_t i = 0; i < folded.size(); ++i) ASSERT_NEAR(folded[i], reference[i], 1e-4);
    TempDir dir;
    net.save((dir / "n.sispnet").string());
    DemosaicNet reloaded = DemosaicNet::load((dir / "n.sispnet").string());
    const auto again = infer(reloaded, input, 4, 4);
    for (std::size_t i = 0; i < folded.size(); ++i) ASSERT_NEAR(folded[i], again[i], 1e-5);
    DemosaicNet fresh(net.architecture(), 5);
    EXPECT_NE(infer(fresh, input, 4, 4), folded);
}

// The paper's stage 1 counted honestly: a stereo network made from a trained single-view one
// restores exactly as that one does, whatever its second view holds, until it is trained.
TEST(DemosaicNet, AStereoNetworkStartedFromASingleOneRestoresAsItDoes) {
    DemosaicNet single(models::parseArchitecture("single:D2xW8:F6"), 3);
    models::Trainer trainer(single, 1e-3);
    models::TrainingBatch batch{2, 4, 4, randomInput(single.architecture(), 4, 4, 1), std::vector<float>(2 * 3 * 8 * 8, 0.5f)};
    batch.input.resize(2 * 5 * 16);
    for (int i = 0; i < 5; ++i) trainer.step(batch);  // biases and weights away from their start
    DemosaicNet stereo = DemosaicNet::stereoFromSingle(single, true);
    EXPECT_EQ(stereo.architecture().describe(), "stereo:D2xW8:F6:validity");
    const auto singleInput = randomInput(single.architecture(), 4, 4, 2);
    auto stereoInput = randomInput(stereo.architecture(), 4, 4, 3);  // a random second view and validity
    const std::size_t plane = 16;
    std::copy_n(singleInput.begin(), 4 * plane, stereoInput.begin());                   // the primary
    std::copy_n(singleInput.begin() + 4 * plane, plane, stereoInput.begin() + 8 * plane);  // the noise plane
    const auto expected = infer(single, singleInput, 4, 4), got = infer(stereo, stereoInput, 4, 4);
    ASSERT_EQ(expected.size(), got.size());
    for (std::size_t i = 0; i < got.size(); ++i) ASSERT_NEAR(got[i], expected[i], 1e-5) << i;
    EXPECT_THROW(DemosaicNet::stereoFromSingle(stereo, false), models::ModelError);

    // Training starts from that function only with frozen batch norms: batch statistics
    // would normalise the inherited features into others (its first loss is not the single's).
    const std::vector<float> target(2 * 3 * 8 * 8, 0.25f);
    auto stereoBatchInput = randomInput(stereo.architecture(), 4, 4, 4);
    stereoBatchInput.resize(2 * 10 * plane);
    const auto secondInput = randomInput(stereo.architecture(), 4, 4, 5);
    std::copy_n(secondInput.begin(), 10 * plane, stereoBatchInput.begin() + 10 * plane);
    std::vector<float> singleBatchInput;
    for (int n = 0; n < 2; ++n) {
        const auto* image = stereoBatchInput.data() + n * 10 * plane;
        singleBatchInput.insert(singleBatchInput.end(), image, image + 4 * plane);
        singleBatchInput.insert(singleBatchInput.end(), image + 8 * plane, image + 9 * plane);
    }
    models::Trainer still(single, 0.0);
    const double singleLoss = still.step({2, 4, 4, singleBatchInput, target});
    DemosaicNet frozen = DemosaicNet::stereoFromSingle(single, true), free = DemosaicNet::stereoFromSingle(single, true);
    models::Trainer frozenTrainer(frozen, 0.0, true), freeTrainer(free, 0.0, false);
    EXPECT_NEAR(frozenTrainer.step({2, 4, 4, stereoBatchInput, target}), singleLoss, 1e-6 * singleLoss);
    EXPECT_GT(std::abs(freeTrainer.step({2, 4, 4, stereoBatchInput, target}) - singleLoss), 1e-3 * singleLoss);
}

TEST(Trainer, LossFallsOnSynthesisedPatchesAndCheckpointsResume) {
    std::vector<cv::Mat> images;
    for (uint64_t s = 0; s < 4; ++s) images.push_back(randomTexture(160, 96, s, 2.0));
    const TrainingSampler sampler(images, 32);
    DemosaicNet net(models::parseArchitecture("single:D3xW16:F8"), 7);
    models::Trainer trainer(net, 1e-3);
    auto batch = [&](uint64_t seed) {
        std::mt19937_64 rng(seed);
        models::TrainingBatch b{8, 16, 16, {}, {}};
        for (int i = 0; i < 8; ++i) {
            const TrainingSample sample = sampler.single(rng);
            b.input.insert(b.input.end(), sample.input.data.begin(), sample.input.data.end());
            std::vector<cv::Mat> channels;
            cv::split(sample.target, channels);
            for (const auto& c : channels) b.target.insert(b.target.end(), c.begin<float>(), c.end<float>());
        }
        return b;
    };
    const double first = trainer.step(batch(0));
    double last = first;
    for (int i = 1; i < 60; ++i) last = trainer.step(batch(static_cast<uint64_t>(i)));
    EXPECT_LT(last, 0.5 * first);

    TempDir dir;
    trainer.saveCheckpoint((dir / "ckpt").string(), 60);
    DemosaicNet other(net.architecture(), 99);
    models::Trainer resumed(other, 1e-3);
    EXPECT_EQ(resumed.loadCheckpoint((dir / "ckpt").string()), 60);
    const auto input = randomInput(net.architecture(), 4, 4, 3);
    EXPECT_EQ(infer(other, input, 4, 4), infer(net, input, 4, 4));
    EXPECT_EQ(resumed.loadCheckpoint((dir / "none").string()), 0);
}

TEST(TrainingSampler, LayeredScenesHaveConsistentDisparity) {
    std::vector<cv::Mat> images;
    for (uint64_t s = 0; s < 3; ++s) images.push_back(randomTexture(200, 80, s + 10, 1.5));
    const TrainingSampler sampler(images, 64);
    std::mt19937_64 rng(3);
    for (int trial = 0; trial < 5; ++trial) {
        const StereoPatch patch = sampler.layeredScene(rng);
        // Where visible, left(x) = right(x - d) up to interpolation.
        double error = 0;
        int n = 0;
        for (int y = 0; y < 64; ++y)
            for (int x = 0; x < 64; ++x) {
                if (!patch.visible.at<uint8_t>(y, x)) continue;
                const float d = patch.disparity.at<float>(y, x);
                const double xs = x - d;
                const int x0 = static_cast<int>(std::floor(xs));
                if (x0 < 0 || x0 + 1 >= 64) continue;
                const float t = static_cast<float>(xs - x0);
                const cv::Vec3f right = patch.right.at<cv::Vec3f>(y, x0) * (1 - t) + patch.right.at<cv::Vec3f>(y, x0 + 1) * t;
                error += cv::norm(patch.left.at<cv::Vec3f>(y, x) - right);
                ++n;
            }
        // Interpolating the right view back adds a little blur of the smooth texture.
        if (n > 0) {
            EXPECT_LT(error / n, 0.02) << "trial " << trial;
        }
        EXPECT_GT(cv::countNonZero(patch.visible), 64 * 64 / 2);
    }
}

TEST(TrainingSampler, TheCleanShareSetsHowManySinglePatchesAreNoiseFree) {
    std::vector<cv::Mat> images;
    for (uint64_t s = 0; s < 3; ++s) images.push_back(randomTexture(200, 80, s + 30, 1.5));
    TrainingSampler sampler(images, 16);
    auto cleanFraction = [&](double share) {
        sampler.setSingleViewMix({share});
        std::mt19937_64 rng(5);
        int clean = 0;
        const int draws = 400;
        for (int i = 0; i < draws; ++i) {
            const TrainingSample sample = sampler.single(rng, 0.0);
            // The noise plane (plane 4) is zero exactly for a noise-free patch.
            const auto plane = sample.input.data.begin() + 4 * 8 * 8;
            clean += std::all_of(plane, plane + 8 * 8, [](float v) { return v == 0.0f; });
        }
        return static_cast<double>(clean) / draws;
    };
    EXPECT_EQ(cleanFraction(0.0), 0.0);
    EXPECT_NEAR(cleanFraction(0.2), 0.2, 0.06);  // the default, as the shipped networks had it
    EXPECT_NEAR(cleanFraction(0.7), 0.7, 0.07);
    EXPECT_EQ(cleanFraction(1.0), 1.0);
    EXPECT_NE(sampler.describeNoise().find("clean 100 %"), std::string::npos) << sampler.describeNoise();
}

TEST(TrainingSampler, AveragingWeightsGiveTheNoiseOfTheViewsAsked) {
    for (const double views : {1.0, 1.3, 1.7, 2.0, 2.3, 2.67, 3.0}) {
        const ViewWeights w = averagingWeights(views);
        EXPECT_NEAR(w.first + w.second + w.third, 1.0, 1e-12) << views;
        EXPECT_NEAR(w.first * w.first + w.second * w.second + w.third * w.third, 1.0 / views, 1e-12) << views;
        EXPECT_GE(std::min({w.first, w.second, w.third}), 0.0) << views;
    }
    EXPECT_EQ(averagingWeights(1.0).second, 0.0);  // one view: the second draw gets nothing
}

TEST(TrainingSampler, ThePartialViewShareDrawsViewsBetweenOneAndTwo) {
    // Flat images: with Gaussian noise the noise plane is the same everywhere one view lies and
    // sigma / sqrt(views) inside an averaged region, so min / max of the plane reads the views.
    std::vector<cv::Mat> images(3, cv::Mat(80, 200, CV_32FC3, cv::Scalar(0.4, 0.4, 0.4)));
    TrainingSampler sampler(images, 32);
    auto smallestViewsRatio = [&](double partialShare, double& largestRatio) {
        sampler.setSingleViewMix({0.0, partialShare});
        std::mt19937_64 rng(11);
        double smallest = 1.0;
        largestRatio = 0.0;
        int gaussianSamples = 0;
        for (int i = 0; i < 300; ++i) {
            const TrainingSample sample = sampler.single(rng, 1.0);
            const auto begin = sample.input.data.begin() + 4 * 16 * 16, end = begin + 16 * 16;
            const float top = *std::max_element(begin, end), bottom = *std::min_element(begin, end);
            // Photon noise reads its level off each noisy sample; Gaussian noise's plane is flat
            // outside the averaged parts.
            if (top <= 0 || std::count(begin, end, top) < 16 || bottom == top) continue;
            ++gaussianSamples;
            smallest = std::min(smallest, static_cast<double>(bottom / top));
            largestRatio = std::max(largestRatio, static_cast<double>(bottom / top));
        }
        EXPECT_GT(gaussianSamples, 20);
        return smallest;
    };
    double largest = 0;
    // 2 to 2.67 views: sigma falls to between 1 / sqrt(2.67) and 1 / sqrt(2).
    EXPECT_GT(smallestViewsRatio(0.0, largest), 1.0 / std::sqrt(2.67) - 1e-3);
    EXPECT_LT(largest, 1.0 / std::sqrt(2.0) + 1e-3);
    // 1 to 2 views: never below 1 / sqrt(2), and some far from two views.
    EXPECT_GT(smallestViewsRatio(1.0, largest), 1.0 / std::sqrt(2.0) - 1e-3);
    EXPECT_GT(largest, 0.8);
    EXPECT_NE(sampler.describeViews().find("100 % of them 1-2"), std::string::npos) << sampler.describeViews();
}

TEST(TrainingSampler, HardMiningPicksPatchesHarderToDemosaic) {
    // Half the images sharp, half smooth: mined patches come from the sharp ones more often.
    std::vector<cv::Mat> images;
    for (uint64_t s = 0; s < 4; ++s) images.push_back(randomTexture(200, 80, s + 40, s % 2 ? 0.8 : 4.0));
    TrainingSampler sampler(images, 32);
    const BayerFormat rggb(BayerFormat::Order::RGGB, 16);
    auto meanError = [&](double hardShare, double cleanShare = 1.0) {
        sampler.setSingleViewMix({cleanShare, 0.0, hardShare});
        std::mt19937_64 rng(6);
        double sum = 0;
        for (int i = 0; i < 200; ++i) {
            const cv::Mat target = sampler.single(rng, 0.0).target;
            cv::Mat diff = demosaicBilinear(mosaicFromRgb(target, rggb), rggb) - target;
            const cv::Scalar squared = cv::mean(diff.mul(diff));
            sum += squared[0] + squared[1] + squared[2];
        }
        return sum / 200;
    };
    const double random = meanError(0.0), mined = meanError(1.0);
    EXPECT_GT(mined, 1.5 * random) << random << " " << mined;
    // Noisy patches are never mined: all noisy, the same patches whatever the share.
    EXPECT_EQ(meanError(1.0, 0.0), meanError(0.0, 0.0));
    EXPECT_NE(sampler.describeCrops().find("of the clean patches 100 % the hardest of 4"), std::string::npos) << sampler.describeCrops();
}

TEST(TrainingSampler, FusedStereoSamplesCarryTheViewsFusionReports) {
    std::vector<cv::Mat> images;
    for (uint64_t s = 0; s < 3; ++s) images.push_back(randomTexture(200, 80, s + 20, 1.5));
    const TrainingSampler sampler(images, 64);
    std::mt19937_64 rng(4);
    int fusedSomewhere = 0;
    for (int trial = 0; trial < 6; ++trial) {
        const TrainingSample sample = sampler.fusedStereo(rng);
        ASSERT_EQ(sample.input.data.size(), 5u * 32 * 32);
        ASSERT_EQ(sample.target.size(), cv::Size(64, 64));
        // The noise plane (plane 4) is lower where views were averaged than the single-view
        // plane of the same mosaic would be, unless the sample is noise-free.
        const cv::Mat plane(32, 32, CV_32FC1, const_cast<float*>(sample.input.data.data()) + 4 * 32 * 32);
        double minValue, maxValue;
        cv::minMaxLoc(plane, &minValue, &maxValue);
        if (maxValue > 0 && minValue < 0.8 * maxValue) ++fusedSomewhere;
    }
    EXPECT_GT(fusedSomewhere, 0);
}

TEST(LearnedRestorer, OtherCfasAreRephasedToRggb) {
    // The same scene mosaicked as GRBG must restore like the RGGB mosaic of the scene
    // shifted by one column, away from the borders.
    TempDir dir;
    DemosaicNet net(models::parseArchitecture("single:D2xW8:F6"), 8);
    net.save((dir / "s.sispnet").string());
    auto restorer = makeLearnedRestorer(LearnedKind::Single, (dir / "s.sispnet").string(), "cpu", 1);
    const cv::Mat rgb = randomTexture(34, 24, 4, 1.5);
    const BayerFormat grbg(BayerFormat::Order::GRBG, 12), rggb(BayerFormat::Order::RGGB, 12);
    const NoiseParams noise{0.01, 0};
    const cv::Mat a = restorer->restore({mosaicFromRgb(rgb, grbg), nullptr, grbg, noise});
    const cv::Mat shifted = rgb(cv::Rect(1, 0, 32, 24)).clone();
    const cv::Mat b = restorer->restore({mosaicFromRgb(shifted, rggb), nullptr, rggb, noise});
    ASSERT_EQ(a.size(), rgb.size());
    const cv::Rect inner(8, 6, 16, 12);
    EXPECT_LT(cv::norm(a(inner + cv::Point(1, 0)), b(inner), cv::NORM_INF), 1e-4);
}

TEST(LearnedRestorer, RefusesWeightsOfTheWrongKind) {
    TempDir dir;
    DemosaicNet(models::parseArchitecture("single:D2xW8:F6"), 8).save((dir / "s.sispnet").string());
    EXPECT_THROW(makeLearnedRestorer(LearnedKind::Stereo, (dir / "s.sispnet").string(), "cpu", 1), models::ModelError);
    EXPECT_THROW(makeLearnedRestorer(LearnedKind::Single, (dir / "s.sispnet").string(), "gpu", 1), models::ModelError);
}
