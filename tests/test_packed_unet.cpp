// The U-Net topology and the linear-raw domain: layout, cost accounting, the bilinear base,
// training in linear light, and the restorer's domain.
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "isp/demosaic.h"
#include "isp/mosaic.h"
#include "isp/network_input.h"
#include "isp/training_data.h"
#include "learned/learned_restorer.h"
#include "models/demosaicnet.h"
#include "models/demosaicnet_impl.h"
#include "models/trainer.h"
#include "recording_fixture.h"
#include "test_images.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;
using models::Architecture;
using models::DemosaicNet;

namespace {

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
