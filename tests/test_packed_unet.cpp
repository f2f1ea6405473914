// The U-Net topology and the linear-raw domain: layout, cost accounting, the bilinear base,
// training in linear light, and the restorer's domain.
#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <random>

#include <gtest/gtest.h>

#include "isp/demosaic.h"
#include "isp/mosaic.h"
#include "isp/network_input.h"
#include "isp/noise.h"
#include "isp/warp.h"
#include "learned/learned_restorer.h"
#include "models/demosaicnet.h"
#include "models/demosaicnet_impl.h"
#include "models/onednn_unet.h"
#include "models/trainer.h"
#include "offline/training_data.h"
#include "recording_fixture.h"
#include "test_images.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;
using models::Architecture;
using models::DemosaicNet;

namespace {

// Both views noised from one stream (the primary first), the secondary as a warped view valid
// on the left half only, so that the validity plane differs across the frame.
WarpedView noisedHalfValidView(cv::Mat& primary, cv::Mat secondary, const NoiseParams& noise, uint64_t seed) {
    std::mt19937_64 rng(seed);
    addNoise(primary, noise, rng);
    addNoise(secondary, noise, rng);
    cv::Mat valid = cv::Mat::zeros(primary.size(), CV_8UC1);
    valid(cv::Rect(0, 0, primary.cols / 2, primary.rows)).setTo(255);
    return alignedView(secondary, valid);
}

std::vector<float> uniformInput(int planes, int h, int w, uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<float> uniform(0.f, 1.f);
    std::vector<float> input(static_cast<std::size_t>(planes) * h * w);
    for (float& v : input) v = uniform(rng);
    return input;
}

}  // namespace

TEST(PackedUNet, ParsesDescribesAndRefuses) {
    const Architecture a = models::parseArchitecture("single:U3xW16:linear");
    EXPECT_EQ(a.topology, Architecture::Topology::UNet);
    EXPECT_EQ(a.scales, 3);
    EXPECT_EQ(a.width, 16);
    EXPECT_EQ(a.domain, Architecture::Domain::LinearRaw);
    EXPECT_EQ(a.describe(), "single:U3xW16:linear");
    EXPECT_EQ(models::parseArchitecture(a.describe()), a);
    EXPECT_FALSE(models::parseArchitecture("single:U3xW16") == a);
    EXPECT_THROW(models::parseArchitecture("single:U1xW16"), models::ModelError);
    EXPECT_THROW(models::parseArchitecture("single:U5xW16"), models::ModelError);
    EXPECT_THROW(models::parseArchitecture("single:U3xW16:F16"), models::ModelError);
    EXPECT_THROW(models::parseArchitecture("single:U3xW16x"), models::ModelError);
}

TEST(PackedUNet, RestoresAnySizeAtFullResolution) {
    // Sizes that are not multiples of the coarsest scale are padded inside and cropped back.
    DemosaicNet net(models::parseArchitecture("single:U3xW8"), 2);
    for (auto [h, w] : {std::pair{5, 7}, std::pair{8, 8}, std::pair{3, 12}}) {
        const auto input = uniformInput(5, h, w, 1);
        std::vector<float> out(3u * 4 * h * w, NAN);
        net.infer(input.data(), h, w, out.data());
        for (float v : out) ASSERT_TRUE(std::isfinite(v)) << h << "x" << w;
    }
}

TEST(PackedUNet, MultiplyAddsMatchTheLayersItHolds) {
    // Independent count from the parameter shapes: a convolution costs its weight count per
    // output position (per input position for the 2x2 transposed ones), at its level's share
    // of the full-resolution pixels (half resolution = 1/4, each scale below a further 1/4).
    DemosaicNet net(models::parseArchitecture("single:U3xW16"), 1);
    auto& module = *net.impl().module;
    double macs = 0;
    for (const auto& item : module.named_parameters()) {
        const std::string& name = item.key();
        if (name.find("weight") == std::string::npos) continue;
        const int level = name[0] == 'h' ? 0 : name[3] - '0';  // enc<l>, up<l>, dec<l>, head
        double share = 0.25;
        if (name.rfind("enc", 0) == 0 || name.rfind("up", 0) == 0) share *= std::pow(0.25, level);
        if (name.rfind("up", 0) == 0) share = 0.25 * std::pow(0.25, name[2] - '0');
        if (name.rfind("dec", 0) == 0) share = 0.25 * std::pow(0.25, level - 1);
        macs += static_cast<double>(item.value().numel()) * share;
    }
    macs += 9.0 * 4 * 12 / 4;  // the fixed bilinear base
    EXPECT_NEAR(net.macsPerPixel(), macs, 0.01 * macs);
}

TEST(PackedUNet, WithoutCorrectionItIsTheBilinearDemosaic) {
    // The network predicts a correction to bilinear: zero the head and the output must be
    // demosaicBilinear of the same mosaic (away from the border, where padding differs).
    DemosaicNet net(models::parseArchitecture("single:U2xW8"), 3);
    {
        torch::NoGradGuard noGrad;
        for (auto& item : net.impl().module->named_parameters())
            if (item.key().rfind("head", 0) == 0) item.value().zero_();
    }
    const cv::Mat rgb = randomTexture(32, 24, 5, 1.5);
    const BayerFormat rggb(BayerFormat::Order::RGGB, 12);
    const cv::Mat mosaic = mosaicFromRgb(rgb, rggb);
    const NetworkInput input = singleViewInput(mosaic, NoiseParams{0.01, 0});
    std::vector<float> out(3u * mosaic.total());
    net.infer(input.data.data(), input.halfHeight, input.halfWidth, out.data());
    const cv::Mat restored = rgbFromPlanar(out, mosaic.rows, mosaic.cols);
    const cv::Mat bilinear = demosaicBilinear(mosaic, rggb);
    const cv::Rect inner(2, 2, mosaic.cols - 4, mosaic.rows - 4);
    EXPECT_LT(cv::norm(restored(inner), bilinear(inner), cv::NORM_INF), 1e-5);
    EXPECT_GT(cv::norm(restored(inner), rgb(inner), cv::NORM_INF), 1e-3);  // bilinear is not the truth
}

TEST(PackedUNet, BFloat16InferenceStaysCloseToFloat32) {
    // Every layer runs (random weights, so the correction is not small): bfloat16 carries 8
    // significant bits, so the outputs agree to about 1 % of their range.
    DemosaicNet net(models::parseArchitecture("single:U3xW8"), 4);
    const auto input = uniformInput(5, 12, 16, 2);
    std::vector<float> full(3u * 4 * 12 * 16), reduced(full.size());
    net.infer(input.data(), 12, 16, full.data());
    net.setPrecision(models::Precision::BFloat16);
    net.infer(input.data(), 12, 16, reduced.data());
    double worst = 0, range = 0;
    for (std::size_t i = 0; i < full.size(); ++i) {
        worst = std::max(worst, static_cast<double>(std::abs(full[i] - reduced[i])));
        range = std::max(range, static_cast<double>(std::abs(full[i])));
    }
    EXPECT_LT(worst, 0.02 * range);
    EXPECT_GT(worst, 0.0);  // it did run in reduced precision
    EXPECT_THROW(models::parsePrecision("fp16"), models::ModelError);
}

TEST(PackedUNet, TheFusedCpuEngineRestoresAsLibTorchDoes) {
    // The oneDNN engine (every ReLU, skip addition and noise share fused into a convolution)
    // against LibTorch's modules: the same function, every topology the project ships (three
    // and four scales, single and fused-stereo inputs), sizes that need padding. Random weights,
    // so no layer's output is negligible.
#ifdef STEREOISP_EXPECT_ONEDNN
    ASSERT_TRUE(models::OneDnnUNet::available()) << "CMake found oneDNN, the engine must be built";
#endif
    if (!models::OneDnnUNet::available()) GTEST_SKIP() << "built without oneDNN";
    for (const char* text : {"single:U3xW8", "single:U4xW8", "stereo:U3xW8:validity:fused"}) {
        DemosaicNet net(models::parseArchitecture(text), 7);
        {
            torch::NoGradGuard noGrad;  // trained biases are not zero: neither are these
            for (auto& item : net.impl().module->named_parameters())
                if (item.key().find("bias") != std::string::npos) item.value().uniform_(-0.2, 0.2);
        }
        for (auto [h, w] : {std::pair{12, 16}, std::pair{9, 14}}) {
            const auto input = uniformInput(net.architecture().inputPlanes(), h, w, 3);
            for (auto precision : {models::Precision::Float32, models::Precision::BFloat16}) {
                net.setPrecision(precision);
                std::vector<float> reference(3u * 4 * h * w), fused(reference.size());
                net.setInferenceEngine(models::InferenceEngine::LibTorch);
                ASSERT_EQ(net.inferenceEngineName(), "libtorch");
                net.infer(input.data(), h, w, reference.data());
                net.setInferenceEngine(models::InferenceEngine::Auto);
                ASSERT_EQ(net.inferenceEngineName(), "onednn");
                net.infer(input.data(), h, w, fused.data());
                double worst = 0, range = 0;
                for (std::size_t i = 0; i < fused.size(); ++i) {
                    worst = std::max(worst, static_cast<double>(std::abs(fused[i] - reference[i])));
                    range = std::max(range, static_cast<double>(std::abs(reference[i])));
                }
                // float: rounding only; bfloat16: both round every layer, in different places
                const double bound = precision == models::Precision::Float32 ? 1e-5 : 0.02;
                EXPECT_LT(worst, bound * range) << text << " " << h << "x" << w;
            }
        }
    }
    // The flat stack has no fused engine: LibTorch runs it.
    DemosaicNet flat(models::parseArchitecture("single:D2xW8:F8"), 1);
    EXPECT_EQ(flat.inferenceEngineName(), "libtorch");
}

TEST(LinearRawTraining, SamplesAreUnprocessedAndTheLossFalls) {
    std::vector<cv::Mat> images;
    for (uint64_t s = 0; s < 4; ++s) images.push_back(randomTexture(160, 96, s + 30, 2.0));
    const TrainingSampler sampler(images, 32);
    std::mt19937_64 rng(5);
    // Unprocessed targets are darker than the photos (inverse tone and gamma) and in [0, 1].
    double photoMean = 0, linearMean = 0;
    for (const auto& image : images) photoMean += cv::mean(image)[0] / images.size();
    for (int i = 0; i < 8; ++i) {
        const TrainingSample sample = sampler.linearRaw(rng);
        double lo, hi;
        cv::minMaxLoc(sample.target.reshape(1), &lo, &hi);
        ASSERT_GE(lo, 0.0);
        ASSERT_LE(hi, 1.0);
        linearMean += cv::mean(sample.target)[0] / 8;
    }
    EXPECT_LT(linearMean, 0.7 * photoMean);

    DemosaicNet net(models::parseArchitecture("single:U2xW8:linear"), 7);
    models::Trainer trainer(net, 1e-3);
    auto batch = [&](uint64_t seed) {
        std::mt19937_64 r(seed);
        models::TrainingBatch b{8, 16, 16, {}, {}};
        for (int i = 0; i < 8; ++i) {
            const TrainingSample sample = sampler.linearRaw(r);
            b.input.insert(b.input.end(), sample.input.data.begin(), sample.input.data.end());
            std::vector<cv::Mat> channels;
            cv::split(sample.target, channels);
            for (const auto& c : channels) b.target.insert(b.target.end(), c.begin<float>(), c.end<float>());
        }
        return b;
    };
    // The same batch repeatedly: the loss (after gamma) must fall well below where it started.
    const models::TrainingBatch fixed = batch(1);
    const double first = trainer.step(fixed);
    double last = first;
    for (int i = 0; i < 40; ++i) last = trainer.step(fixed);
    EXPECT_LT(last, 0.6 * first);
}

TEST(LearnedRestorer, ReportsTheDomainItsNetworkWasTrainedOn) {
    TempDir dir;
    DemosaicNet(models::parseArchitecture("single:U2xW4:linear"), 8).save((dir / "l.sispnet").string());
    DemosaicNet(models::parseArchitecture("single:U2xW4"), 8).save((dir / "s.sispnet").string());
    EXPECT_EQ(makeLearnedRestorer(LearnedKind::Single, (dir / "l.sispnet").string(), "cpu", 1)->domain(),
              Restorer::Domain::LinearRaw);
    EXPECT_EQ(makeLearnedRestorer(LearnedKind::Fused, (dir / "s.sispnet").string(), "cpu", 1)->domain(),
              Restorer::Domain::SrgbMosaic);
    EXPECT_EQ(DemosaicNet::load((dir / "l.sispnet").string()).architecture().describe(), "single:U2xW4:linear");
}

// A long sRGB training can start a linear-raw one: the weights carry over as they are (the
// network computes what it computed), only the domain it is labelled with changes.
TEST(PackedUNet, TransfersItsWeightsToTheOtherDomain) {
    DemosaicNet srgb(models::parseArchitecture("single:U2xW8"), 21);
    DemosaicNet linear = DemosaicNet::transferredToDomain(srgb, Architecture::Domain::LinearRaw);
    EXPECT_EQ(linear.architecture().describe(), "single:U2xW8:linear");
    const auto input = uniformInput(5, 12, 16, 6);
    std::vector<float> expected(3u * 4 * 12 * 16), got(expected.size()), fresh(expected.size());
    srgb.infer(input.data(), 12, 16, expected.data());
    linear.infer(input.data(), 12, 16, got.data());
    auto worstDifference = [&](const std::vector<float>& a) {
        double worst = 0;
        for (std::size_t i = 0; i < a.size(); ++i) worst = std::max(worst, std::abs(double(a[i]) - expected[i]));
        return worst;
    };
    EXPECT_LT(worstDifference(got), 1e-6);
    DemosaicNet(models::parseArchitecture("single:U2xW8:linear"), 22).infer(input.data(), 12, 16, fresh.data());
    EXPECT_GT(worstDifference(fresh), 1e-3);  // a network of its own computes something else
}

// The learned stereo restorer starts from a trained single-view U-Net as exactly the fused
// restorer it replaces (the warped view's and validity's weights zero), and is refused by the
// restorers that need another network.
TEST(LearnedStereoRestorer, StartsAsTheFusedRestorerFromASingleViewUNet) {
    TempDir dir;
    DemosaicNet single(models::parseArchitecture("single:U2xW8"), 11);
    DemosaicNet stereo = DemosaicNet::stereoFromSingle(single, true, true);
    EXPECT_EQ(stereo.architecture().describe(), "stereo:U2xW8:validity:fused");
    EXPECT_EQ(models::parseArchitecture("stereo:U2xW8:validity:fused"), stereo.architecture());
    EXPECT_THROW(models::parseArchitecture("single:U2xW8:fused"), models::ModelError);
    single.save((dir / "single.sispnet").string());
    stereo.save((dir / "stereo.sispnet").string());

    const BayerFormat rggb(BayerFormat::Order::RGGB, 16);
    const cv::Mat left = randomTexture(64, 48, 3, 2.0);
    const cv::Mat right = randomTexture(64, 48, 4, 2.0);  // another picture: the fusion refuses most of it
    cv::Mat primary = mosaicFromRgb(left, rggb);
    const NoiseParams noise = NoiseCondition::photons(30).paramsFor(0.4);
    const WarpedView warped = noisedHalfValidView(primary, mosaicFromRgb(right, rggb), noise, 5);

    auto fused = makeLearnedRestorer(LearnedKind::Fused, (dir / "single.sispnet").string(), "cpu", 1);
    auto learned = makeLearnedRestorer(LearnedKind::FusedStereo, (dir / "stereo.sispnet").string(), "cpu", 1);
    EXPECT_TRUE(learned->usesSecondary());
    EXPECT_NE(learned->name().find("fused-stereonet"), std::string::npos);
    const cv::Mat expected = fused->restore({primary, &warped, rggb, noise});
    const cv::Mat got = learned->restore({primary, &warped, rggb, noise});
    EXPECT_LT(cv::norm(got, expected, cv::NORM_INF), 1e-5);
    // Without a second view: the single network on the primary.
    auto alone = makeLearnedRestorer(LearnedKind::Single, (dir / "single.sispnet").string(), "cpu", 1);
    EXPECT_LT(cv::norm(learned->restore({primary, nullptr, rggb, noise}), alone->restore({primary, nullptr, rggb, noise}),
                       cv::NORM_INF),
              1e-5);
    // Another CFA goes through the padded path and still matches the fused restorer.
    const BayerFormat grbg(BayerFormat::Order::GRBG, 16);
    EXPECT_LT(cv::norm(learned->restore({primary, &warped, grbg, noise}), fused->restore({primary, &warped, grbg, noise}),
                       cv::NORM_INF),
              1e-5);

    EXPECT_THROW(makeLearnedRestorer(LearnedKind::Stereo, (dir / "stereo.sispnet").string(), "cpu", 1), models::ModelError);
    EXPECT_THROW(makeLearnedRestorer(LearnedKind::FusedStereo, (dir / "single.sispnet").string(), "cpu", 1),
                 models::ModelError);
    EXPECT_THROW(makeLearnedRestorer(LearnedKind::Fused, (dir / "stereo.sispnet").string(), "cpu", 1), models::ModelError);
}

// The paper's Stereo DemosaicNet on a U-Net (both views and validity into the first convolution,
// no fusion): started from a single-view U-Net it restores exactly as that network, whatever the
// second view, so its training starts where the single network stands.
TEST(PackedUNet, APaperStereoUNetStartsAsItsSingleViewNetwork) {
    TempDir dir;
    DemosaicNet single(models::parseArchitecture("single:U2xW8"), 13);
    DemosaicNet stereo = DemosaicNet::stereoFromSingle(single, true);
    EXPECT_EQ(stereo.architecture().describe(), "stereo:U2xW8:validity");
    single.save((dir / "single.sispnet").string());
    stereo.save((dir / "stereo.sispnet").string());
    const BayerFormat rggb(BayerFormat::Order::RGGB, 16);
    cv::Mat primary = mosaicFromRgb(randomTexture(64, 48, 5, 2.0), rggb);
    const NoiseParams noise = NoiseCondition::photons(30).paramsFor(0.4);
    const WarpedView warped = noisedHalfValidView(primary, mosaicFromRgb(randomTexture(64, 48, 6, 2.0), rggb), noise, 6);
    auto paper = makeLearnedRestorer(LearnedKind::Stereo, (dir / "stereo.sispnet").string(), "cpu", 1);
    auto alone = makeLearnedRestorer(LearnedKind::Single, (dir / "single.sispnet").string(), "cpu", 1);
    EXPECT_TRUE(paper->usesSecondary());
    EXPECT_LT(cv::norm(paper->restore({primary, &warped, rggb, noise}), alone->restore({primary, nullptr, rggb, noise}),
                       cv::NORM_INF),
              1e-5);
}

// In linear raw the learned stereo restorer is given both views by the colour path (it fuses
// them itself) and, started from a linear single-view U-Net, develops exactly what the fused
// path with that single network does.
TEST(LearnedStereoRestorer, RestoresLinearRawAsTheFusedPathDoesFromALinearUNet) {
    TempDir dir;
    DemosaicNet single(models::parseArchitecture("single:U2xW8:linear"), 12);
    DemosaicNet stereo = DemosaicNet::stereoFromSingle(single, true, true);
    EXPECT_EQ(stereo.architecture().describe(), "stereo:U2xW8:validity:fused:linear");
    single.save((dir / "single.sispnet").string());
    stereo.save((dir / "stereo.sispnet").string());
    const BayerFormat rggb(BayerFormat::Order::RGGB, 16);
    cv::Mat primary = mosaicFromRgb(randomTexture(64, 48, 3, 2.0) * 0.3, rggb);
    const NoiseParams noise{2e-3, 1e-5};
    // The same scene: the fusion takes it where valid.
    const WarpedView warped = noisedHalfValidView(primary, primary.clone(), noise, 6);
    auto alone = makeLearnedRestorer(LearnedKind::Single, (dir / "single.sispnet").string(), "cpu", 1);
    auto learned = makeLearnedRestorer(LearnedKind::FusedStereo, (dir / "stereo.sispnet").string(), "cpu", 1);
    ASSERT_EQ(learned->domain(), Restorer::Domain::LinearRaw);
    const std::array<double, 3> wb{2.0, 1.0, 1.6};
    const cv::Mat expected = restoreLinearRaw(*alone, primary, &warped, rggb, noise, wb);
    const cv::Mat got = restoreLinearRaw(*learned, primary, &warped, rggb, noise, wb);
    EXPECT_LT(cv::norm(got, expected, cv::NORM_INF), 1e-5);
    // The single network alone differs: the second view was used.
    EXPECT_GT(cv::norm(restoreLinearRaw(*alone, primary, nullptr, rggb, noise, wb), expected, cv::NORM_INF), 1e-3);
}

// Its training samples: the 10 input planes of a patch, the disparity estimated on the noisy
// views (so the warped view is wrong somewhere), target the clean left view.
TEST(LearnedStereoRestorer, TrainingSamplesCarryTheFusionTheWarpedViewAndItsValidity) {
    std::vector<cv::Mat> images;
    for (uint64_t s = 0; s < 3; ++s) images.push_back(randomTexture(160, 96, s, 2.0));
    const TrainingSampler sampler(images, 48);
    std::mt19937_64 rng(9);
    const TrainingSample sample = sampler.learnedFusion(rng);
    EXPECT_EQ(sample.input.halfHeight, 24);
    EXPECT_EQ(sample.input.halfWidth, 24);
    ASSERT_EQ(sample.input.data.size(), 10u * 24 * 24);
    EXPECT_EQ(sample.target.size(), cv::Size(48, 48));
    const float* validity = sample.input.data.data() + 9 * 24 * 24;
    const auto [lo, hi] = std::minmax_element(validity, validity + 24 * 24);
    EXPECT_GE(*lo, 0.f);
    EXPECT_LE(*hi, 1.f);
    EXPECT_GT(*hi, 0.5f);  // the warp found the right view somewhere
    for (float v : sample.input.data) ASSERT_TRUE(std::isfinite(v));

    // A real pair (here a texture and its copy 6 pixels over): half of the samples are crops of
    // it, their target a crop of its left view, the warped view valid almost everywhere.
    TrainingSampler withPairs(images, 48);
    const cv::Mat wide = randomTexture(200, 80, 7, 2.0);
    // right(x) = wide(x + 6) = left(x + 6): the left pixel x matches right pixel x - 6, a disparity
    // of +6 (with the crops the other way round it is -6, which no matcher searches: OpenCV's
    // StereoSGBM still answered there with wrong matches, session 27's engine refuses them).
    const cv::Mat left = wide(cv::Rect(0, 0, 190, 80)).clone(), right = wide(cv::Rect(6, 0, 190, 80)).clone();
    withPairs.setStereoPairs({{left, right, cv::Mat(left.size(), CV_32FC1, cv::Scalar(6.f))}});
    int fromPair = 0;
    for (uint64_t seed = 0; seed < 12; ++seed) {
        std::mt19937_64 draw(seed);
        const TrainingSample s = withPairs.learnedFusion(draw);
        ASSERT_EQ(s.input.data.size(), 10u * 24 * 24);
        cv::Mat found;
        cv::matchTemplate(left, s.target, found, cv::TM_SQDIFF);
        double best = 0;
        cv::minMaxLoc(found, &best);
        if (best > 1e-3) continue;  // a synthetic scene (another crop differs by far more)
        ++fromPair;
        const float* valid = s.input.data.data() + 9 * 24 * 24;
        EXPECT_GT(std::accumulate(valid, valid + 24 * 24, 0.0) / (24 * 24), 0.5);
    }
    EXPECT_GT(fromPair, 2);
    EXPECT_LT(fromPair, 11);

    // In linear raw: both views unprocessed into one camera's raw, the target its linear RGB
    // (darker than the sRGB photo: the inverse gamma and the gains), the input as finite.
    double linearMean = 0, srgbMean = 0;
    for (uint64_t seed = 0; seed < 8; ++seed) {
        std::mt19937_64 a(seed), b(seed);
        const TrainingSample linear = withPairs.learnedFusion(a, true);
        const TrainingSample srgb = withPairs.learnedFusion(b, false);
        ASSERT_EQ(linear.input.data.size(), 10u * 24 * 24);
        ASSERT_EQ(linear.target.size(), cv::Size(48, 48));
        for (float v : linear.input.data) ASSERT_TRUE(std::isfinite(v));
        linearMean += cv::mean(linear.target)[0] / 8;
        srgbMean += cv::mean(srgb.target)[0] / 8;
    }
    EXPECT_LT(linearMean, 0.8 * srgbMean);
    EXPECT_GT(linearMean, 0.0);
}
