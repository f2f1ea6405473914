// The rig's auto exposure in closed loop with a simulated sensor: photons in proportion to the
// scene, the exposure time and the light; shot and read noise; a frame delay before new settings
// reach the frames; 10-bit samples clipped at the white level.
#include <cmath>
#include <deque>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "isp/auto_exposure.h"
#include "isp/mosaic.h"
#include "test_images.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;

namespace {

constexpr unsigned kBlack = 64, kWhite = 1023;
const BayerFormat kFormat(BayerFormat::Order::RGGB, 10);
// A camera with exposure in microseconds (30 us to 33 ms, one frame at 30 fps) and 1x to 16x gain.
const ExposureRange kRange{30, 33000, 1, 16, true};

class SimulatedSensor {
public:
    // `reflectance`: a mosaic in [0, 1]; `light`: electrons per microsecond at reflectance 1.
    SimulatedSensor(cv::Mat reflectance, double light, unsigned delayFrames)
        : reflectance_(std::move(reflectance)), light_(light), delay_(delayFrames) {}

    void setLight(double light) { light_ = light; }
    // Settings reach the frames `delayFrames` frames after they are set.
    void set(const ExposureSettings& settings) { pending_.push_back({frame_ + delay_, settings}); }

    std::vector<uint16_t> capture(const ExposureSettings& initial) {
        if (!haveActive_) active_ = initial, haveActive_ = true;
        while (!pending_.empty() && pending_.front().first <= frame_) {
            active_ = pending_.front().second;
            pending_.pop_front();
        }
        ++frame_;
        std::normal_distribution<double> unit(0, 1);
        // 1000 electrons fill the range at unity gain; read noise 3 electrons.
        const double fullWell = 1000, readNoise = 3;
        std::vector<uint16_t> samples(reflectance_.total());
        for (std::size_t i = 0; i < samples.size(); ++i) {
            const double electrons = reflectance_.ptr<float>()[i] * light_ * active_.exposure;
            const double noisy = electrons + std::sqrt(std::max(electrons, 0.0)) * unit(rng_) + readNoise * unit(rng_);
            const double value = kBlack + noisy * active_.gain / fullWell * (kWhite - kBlack);
            samples[i] = static_cast<uint16_t>(std::clamp(std::lround(value), 0L, static_cast<long>(kWhite)));
        }
        return samples;
    }
    const ExposureSettings& active() const { return active_; }
    int width() const { return reflectance_.cols; }
    int height() const { return reflectance_.rows; }

private:
    cv::Mat reflectance_;
    double light_;
    unsigned delay_;
    uint64_t frame_ = 0;
    std::deque<std::pair<uint64_t, ExposureSettings>> pending_;
    ExposureSettings active_;
    bool haveActive_ = false;
    std::mt19937 rng_{5};
};

cv::Mat sceneMosaic(uint64_t seed) {
    const cv::Mat rgb = randomTexture(160, 120, seed, 4.0);
    return mosaicFromRgb(rgb, kFormat);
}

struct LoopTrace {
    std::vector<ExposureSettings> applied;  // per frame: what the loop asked for then
    std::vector<double> level;              // per frame: metered mean level
    std::vector<bool> converged;
};

LoopTrace runLoop(AutoExposure& ae, SimulatedSensor& sensor, int frames, const AutoExposureOptions& options) {
    LoopTrace run;
    const ExposureSettings initial = ae.settings();
    for (int i = 0; i < frames; ++i) {
        const auto samples = sensor.capture(initial);
        const ExposureMeasurement m = meterExposure(samples.data(), sensor.width(), sensor.height(), kBlack, kWhite,
                                                    options.highlightQuantile, options.meterStep);
        if (auto next = ae.update(m)) sensor.set(*next);
        run.applied.push_back(ae.settings());
        run.level.push_back(m.mean);
        run.converged.push_back(ae.converged());
    }
    return run;
}

int changesAfter(const LoopTrace& run, int frame) {
    int changes = 0;
    for (std::size_t i = frame + 1; i < run.applied.size(); ++i)
        changes += run.applied[i].total() != run.applied[i - 1].total();
    return changes;
}

}  // namespace

TEST(AutoExposure, MetersLevelsClippingAndTheHighlightQuantile) {
    // Left half at level 0.25, right half at white.
    const unsigned w = 64, h = 32;
    std::vector<uint16_t> samples(w * h);
    for (unsigned y = 0; y < h; ++y)
        for (unsigned x = 0; x < w; ++x)
            samples[y * w + x] = x < w / 2 ? static_cast<uint16_t>(kBlack + 0.25 * (kWhite - kBlack)) : kWhite;
    const ExposureMeasurement m = meterExposure(samples.data(), w, h, kBlack, kWhite, 0.4, 1);
    EXPECT_EQ(m.cells, (w / 2) * (h / 2));
    EXPECT_NEAR(m.mean, (0.25 + 1.0) / 2, 2e-3);
    EXPECT_NEAR(m.clipped, 0.5, 1e-9);
    EXPECT_NEAR(m.highlight, 0.25, 3e-3);  // 40 % of the cells are in the dark half
    EXPECT_THROW(meterExposure(samples.data(), w - 1, h, kBlack, kWhite, 0.98, 1), std::invalid_argument);
    EXPECT_THROW(meterExposure(samples.data(), w, h, kWhite, kBlack, 0.98, 1), std::invalid_argument);
}

// A subject in the middle of a dark room: average metering sees mostly the room, centre-weighted
// more of the subject, a spot the subject alone; the highlights and clipping stay the whole frame's.
TEST(AutoExposure, CentreWeightedAndSpotMeteringFavourTheMiddle) {
    const unsigned w = 160, h = 120;
    const double subject = 0.4, room = 0.05;
    std::vector<uint16_t> samples(w * h);
    for (unsigned y = 0; y < h; ++y)
        for (unsigned x = 0; x < w; ++x) {
            const bool middle = std::abs(static_cast<int>(x) - 80) < 24 && std::abs(static_cast<int>(y) - 60) < 18;
            samples[y * w + x] = static_cast<uint16_t>(kBlack + (middle ? subject : room) * (kWhite - kBlack));
        }
    const ExposureMeasurement average = meterExposure(samples.data(), w, h, kBlack, kWhite, 0.98, 1);
    const ExposureMeasurement centre = meterExposure(samples.data(), w, h, kBlack, kWhite, 0.98, 1, Metering::CentreWeighted);
    const ExposureMeasurement spot = meterExposure(samples.data(), w, h, kBlack, kWhite, 0.98, 1, Metering::Spot);
    EXPECT_LT(average.mean, 0.1);
    EXPECT_GT(centre.mean, 1.25 * average.mean);
    EXPECT_LT(centre.mean, spot.mean) << "weighted, not the centre alone";
    EXPECT_NEAR(spot.mean, subject, 3e-3) << "the spot lies within the subject";
    EXPECT_EQ(centre.highlight, average.highlight);
    EXPECT_EQ(spot.cells, average.cells);
    // A frame too small for the spot to hold a metered cell is metered whole.
    const ExposureMeasurement coarse = meterExposure(samples.data(), w, h, kBlack, kWhite, 0.98, 16, Metering::Spot);
    EXPECT_GT(coarse.mean, 0);
}

TEST(AutoExposure, ConvergesFromTooDarkAndTooBrightThenHoldsStill) {
    const AutoExposureOptions options;
    for (const double startExposure : {300.0, 30000.0}) {  // half the target's level, then clipped
        SimulatedSensor sensor(sceneMosaic(3), 0.5, 2);
        AutoExposure ae(options, kRange, {startExposure, 1});
        const LoopTrace run = runLoop(ae, sensor, 160, options);
        int firstConverged = -1;
        for (std::size_t i = 0; i < run.converged.size() && firstConverged < 0; ++i)
            if (run.converged[i]) firstConverged = static_cast<int>(i);
        ASSERT_GE(firstConverged, 0) << "from exposure " << startExposure;
        EXPECT_LE(firstConverged, 60) << "from exposure " << startExposure;
        EXPECT_NEAR(run.level.back(), options.targetLevel, options.targetLevel * (options.deadBand + 0.03))
            << "from exposure " << startExposure;
        // Noise alone never moves a converged loop: the settings stay exactly as they are.
        EXPECT_EQ(changesAfter(run, firstConverged), 0) << "from exposure " << startExposure;
        EXPECT_EQ(ae.settings().gain, 1.0) << "enough light: time alone, no gain";
    }
}

TEST(AutoExposure, ApproachesWithoutOvershootThroughTheSensorDelay) {
    const AutoExposureOptions options;
    SimulatedSensor sensor(sceneMosaic(4), 0.5, 3);
    AutoExposureOptions slowSensor = options;
    slowSensor.settleFrames = 3;
    AutoExposure ae(slowSensor, kRange, {200, 1});
    const LoopTrace run = runLoop(ae, sensor, 80, slowSensor);
    // From below, every frame's level is at most the target plus the dead band (no overshoot).
    for (double level : run.level) EXPECT_LE(level, options.targetLevel * (1 + options.deadBand + 0.03));
    EXPECT_TRUE(ae.converged());
}

TEST(AutoExposure, UsesGainOnlyOnceTheExposureTimeIsAtItsLongest) {
    AutoExposureOptions options;
    options.maxExposureUs = 10000;  // e.g. a motion-blur limit
    SimulatedSensor sensor(sceneMosaic(5), 0.004, 2);  // dim: needs ~10x more than 10 ms give
    AutoExposure ae(options, kRange, {1000, 1});
    const LoopTrace run = runLoop(ae, sensor, 120, options);
    EXPECT_TRUE(ae.converged());
    EXPECT_DOUBLE_EQ(ae.settings().exposure, 10000);
    EXPECT_GT(ae.settings().gain, 2);
    EXPECT_NEAR(run.level.back(), options.targetLevel, options.targetLevel * (options.deadBand + 0.05));
    for (const ExposureSettings& s : run.applied) {
        if (s.gain > 1) {
            EXPECT_DOUBLE_EQ(s.exposure, 10000) << "gain before the time was at its limit";
        }
    }
}

// Under lamps on 50 Hz mains (flicker every 10 ms) every exposure of 10 ms or more is a whole
// number of periods, the gain making up the rest; shorter ones cannot avoid it and stay.
TEST(AutoExposure, AvoidsTheLampsFlickerWithWholePeriods) {
    AutoExposureOptions options;
    options.flickerPeriodUs = 10000;
    const AutoExposure ae(options, kRange, {1000, 1});
    EXPECT_DOUBLE_EQ(ae.split(23000).exposure, 20000);
    EXPECT_DOUBLE_EQ(ae.split(23000).gain, 1.15);
    EXPECT_DOUBLE_EQ(ae.split(6000).exposure, 6000) << "under one period";
    EXPECT_DOUBLE_EQ(ae.split(10000).exposure, 10000);
    const AutoExposure noGain(options, {30, 33000, 1, 1, true}, {1000, 1});
    EXPECT_DOUBLE_EQ(noGain.split(23000).exposure, 23000) << "no gain to make up the rest: the light wins";
    const AutoExposure lines(options, {1, 2000, 1, 16, false}, {100, 1});
    EXPECT_DOUBLE_EQ(lines.split(1500).exposure, 1500) << "in sensor lines the period is unknown";

    SimulatedSensor sensor(sceneMosaic(5), 0.016, 2);  // wants about 25 ms at unity gain
    AutoExposure loop(options, kRange, {1000, 1});
    const LoopTrace run = runLoop(loop, sensor, 120, options);
    EXPECT_TRUE(loop.converged());
    EXPECT_NEAR(run.level.back(), options.targetLevel, options.targetLevel * (options.deadBand + 0.05));
    for (const ExposureSettings& s : run.applied) {
        if (s.exposure >= 10000) {
            EXPECT_NEAR(std::fmod(s.exposure, 10000.0), 0.0, 1e-6) << s.exposure;
        }
    }
    const double total = loop.settings().total();
    ASSERT_GT(total, 10500) << "the scene must need more than a period";
    EXPECT_DOUBLE_EQ(loop.settings().exposure, std::floor(total / 10000) * 10000);
    EXPECT_GT(loop.settings().gain, 1.04) << "the rest in gain";
    AutoExposureOptions bad;
    bad.flickerPeriodUs = -1;
    EXPECT_NE(validate(bad).find("flicker period"), std::string::npos);
}

TEST(AutoExposure, ARigIsMeteredOnThePrimarysMeanAndTheBrighterViewsHighlights) {
    const ExposureMeasurement primary{0.15, 0.6, 0.0, 100}, secondary{0.05, 0.95, 0.02, 100};
    const ExposureMeasurement rig = combineRigViews(primary, secondary);
    EXPECT_DOUBLE_EQ(rig.mean, 0.15) << "a covered secondary must not brighten the published view";
    EXPECT_DOUBLE_EQ(rig.highlight, 0.95);
    EXPECT_DOUBLE_EQ(rig.clipped, 0.02);
    EXPECT_DOUBLE_EQ(combineRigViews(secondary, primary).highlight, 0.95);
}

TEST(AutoExposure, ProtectsHighlightsButNotAtAnyCostToTheRest) {
    const AutoExposureOptions options;
    // A scene at reflectance 0.05 with a 4 % patch at 0.9: the mean target would clip the patch.
    cv::Mat scene(120, 160, CV_32FC1, cv::Scalar(0.05));
    scene(cv::Rect(0, 0, 40, 19)).setTo(0.9);
    SimulatedSensor sensor(scene, 0.5, 2);
    AutoExposure ae(options, kRange, {1000, 1});
    const LoopTrace run = runLoop(ae, sensor, 120, options);
    EXPECT_TRUE(ae.converged());
    const auto samples = sensor.capture(ae.settings());
    const ExposureMeasurement m = meterExposure(samples.data(), 160, 120, kBlack, kWhite, 0.98, 1);
    EXPECT_LE(m.highlight, options.highlightLevel * (1 + options.deadBand + 0.03));
    EXPECT_LT(m.clipped, 0.005);
    EXPECT_LT(m.mean, options.targetLevel * 0.9) << "the patch lowered the exposure";

    // A lamp: 2.7 % of the frame 100 times brighter than the rest. Protecting it would leave the
    // rest nearly black: the constraint gives up at kMaxHighlightStops below the mean target.
    cv::Mat lamp(120, 160, CV_32FC1, cv::Scalar(0.01));
    lamp(cv::Rect(0, 0, 32, 16)).setTo(1.0);  // whole metered cells: 2.7 % of them too
    SimulatedSensor lit(lamp, 5, 2);
    AutoExposure lampAe(options, kRange, {100, 1});
    runLoop(lampAe, lit, 160, options);
    EXPECT_TRUE(lampAe.converged());
    const auto litSamples = lit.capture(lampAe.settings());
    const ExposureMeasurement lm = meterExposure(litSamples.data(), 160, 120, kBlack, kWhite, 0.98, options.meterStep);
    const double floor = options.targetLevel * std::exp2(-kMaxHighlightStops);
    EXPECT_GT(lm.clipped, 0.02) << "the lamp clips";
    EXPECT_GT(lm.mean, floor * (1 - options.deadBand - 0.03));
    EXPECT_LT(lm.mean, floor * (1 + options.deadBand + 0.03));
}

TEST(AutoExposure, FollowsALightChangeAndStopsAtTheEndOfTheRange) {
    const AutoExposureOptions options;
    SimulatedSensor sensor(sceneMosaic(6), 0.5, 2);
    AutoExposure ae(options, kRange, {1000, 1});
    runLoop(ae, sensor, 60, options);
    ASSERT_TRUE(ae.converged());
    const double before = ae.settings().total();
    sensor.setLight(0.125);  // two stops darker
    const LoopTrace run = runLoop(ae, sensor, 60, options);
    EXPECT_TRUE(ae.converged());
    EXPECT_NEAR(ae.settings().total() / before, 4.0, 4.0 * 0.2);
    EXPECT_NEAR(run.level.back(), options.targetLevel, options.targetLevel * (options.deadBand + 0.03));

    sensor.setLight(0);  // lens cap: opens fully, then holds
    runLoop(ae, sensor, 60, options);
    EXPECT_DOUBLE_EQ(ae.settings().exposure, kRange.maxExposure);
    EXPECT_DOUBLE_EQ(ae.settings().gain, kRange.maxGain);
    EXPECT_TRUE(ae.converged());
}

TEST(AutoExposure, AdoptsWhatTheDriverRoundedTo) {
    const AutoExposureOptions options;
    AutoExposure ae(options, kRange, {1000, 1});
    ExposureMeasurement dark;
    dark.mean = options.targetLevel / 4;
    dark.highlight = 0.2;
    dark.cells = 100;
    const auto next = ae.update(dark);
    ASSERT_TRUE(next);
    EXPECT_FALSE(ae.settled());
    ae.adopt({next->exposure - 37, 1});  // a driver with 100 us steps
    EXPECT_DOUBLE_EQ(ae.settings().exposure, next->exposure - 37);
    for (unsigned i = 0; i < options.settleFrames; ++i) EXPECT_FALSE(ae.update(dark)) << "before the sensor delay passed";
    EXPECT_TRUE(ae.settled());
    EXPECT_TRUE(ae.update(dark));
}

TEST(AutoExposure, RefusesBadOptionsAndRangesByName) {
    AutoExposureOptions options;
    options.targetLevel = 0;
    EXPECT_NE(validate(options).find("target level"), std::string::npos);
    options = {};
    options.speed = 2;
    EXPECT_NE(validate(options).find("speed"), std::string::npos);
    options = {};
    options.highlightLevel = 0.1;
    EXPECT_NE(validate(options).find("highlight level"), std::string::npos);
    EXPECT_TRUE(validate(AutoExposureOptions{}).empty());
    EXPECT_THROW(AutoExposure(AutoExposureOptions{}, ExposureRange{0, 0, 1, 1, true}, {}), std::invalid_argument);
    EXPECT_THROW(AutoExposure(AutoExposureOptions{}, ExposureRange{1, 10, 2, 1, true}, {}), std::invalid_argument);
}
