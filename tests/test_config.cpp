#include <gtest/gtest.h>
#include <fstream>

#include "daemon/config.h"
#include "models/demosaicnet.h"
#include "recording_fixture.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;

namespace {

DaemonConfig parse(std::vector<const char*> args, const std::string& file = "") {
    args.insert(args.begin(), "stereoispd");
    CommandLine cli = daemonCommandLine();
    cli.parse(static_cast<int>(args.size()), args.data());
    if (!file.empty()) cli.mergeFile(file);
    return parseDaemonConfig(cli);
}

std::string errorOf(std::vector<const char*> args, const std::string& file = "") {
    try {
        parse(args, file);
    } catch (const UsageError& e) {
        return e.what();
    }
    return "";
}

// What makeRestorer refuses with, "accepted" when it builds.
std::string restorerError(const DaemonConfig& config, const SensorInfo& sensor) {
    try {
        makeRestorer(config, sensor);
    } catch (const UsageError& e) {
        return e.what();
    }
    return "accepted";
}

}  // namespace

TEST(DaemonConfig, ParsesTheDocumentedForms) {
    const DaemonConfig config = parse({"--source", "replay:x.sisp", "--rate", "max", "--loop", "--publish=ipc:///tmp/a"});
    EXPECT_EQ(config.source.spec, "replay:x.sisp");
    EXPECT_EQ(config.source.replay.rate, ReplayOptions::Rate::Max);
    EXPECT_TRUE(config.source.replay.loop);
    EXPECT_EQ(config.publish, "ipc:///tmp/a");
    EXPECT_EQ(parse({"--source", "replay:x", "--rate", "15"}).source.replay.fps, 15.0);
    EXPECT_EQ(parse({"--source", "replay:x"}).restorer, "fused-stereonet");
    EXPECT_EQ(matcherName(parse({"--source", "replay:x"})), "sgbm-raw");
    EXPECT_TRUE(parse({"--source", "replay:x"}).fillHoles);
    const DaemonConfig eightPaths = parse({"--source", "replay:x", "--matcher", "sgbm-raw-8path", "--no-fill"});
    EXPECT_EQ(eightPaths.matcher, "sgbm-raw-8path");
    EXPECT_FALSE(eightPaths.fillHoles);
    EXPECT_EQ(makeMatcher(eightPaths, SensorInfo{}, std::nullopt)->name(), "sgbm-raw-8path");
}

// Our own matcher is the best with every shipped network (NOTES.md, session 28); one named wins.
TEST(DaemonConfig, EveryModelTakesTheDefaultMatcherUnlessOneIsNamed) {
    const DaemonConfig quality = parse({"--source", "replay:x", "--model", "quality"});
    EXPECT_EQ(matcherName(quality), "sgbm-raw");
    EXPECT_EQ(makeMatcher(quality, SensorInfo{}, std::nullopt)->name(), "sgbm-raw");
    EXPECT_EQ(matcherName(parse({"--source", "replay:x", "--model", "quality", "--matcher", "sgbm-raw-nlm"})), "sgbm-raw-nlm");
    EXPECT_EQ(matcherName(parse({"--source", "replay:x", "--model", "realtime"})), "sgbm-raw");
}

// A rig's engineer knows the nearest distance, not the disparity: --min-depth turns one into
// the other through the calibration, and refuses to guess without one.
TEST(DaemonConfig, MinDepthSetsTheSearchRangeThroughTheCalibration) {
    const StereoRig rig = rectifiedRig({640, 480}, 700, 0.12, 320, 240);  // f B = 84 px m
    SensorInfo sensor;
    sensor.maxDisparity = 256;  // the recording's worst case
    const DaemonConfig near = parse({"--source", "replay:x", "--min-depth", "0.5"});
    EXPECT_EQ(searchRangeForMinDepth(rig, 0.5), 168.f) << "84 / 0.5";
    EXPECT_EQ(makeMatcher(near, sensor, rig)->maxDisparity(), 192.f) << "168 up to the raw SGBM's 32-pixel step";
    EXPECT_EQ(makeMatcher(parse({"--source", "replay:x", "--min-depth", "2"}), sensor, rig)->maxDisparity(), 64.f);
    EXPECT_EQ(searchRangeForMinDepth(rig, 100), 16.f) << "never below 16";
    EXPECT_EQ(makeMatcher(parse({"--source", "replay:x", "--min-depth", "0.5", "--max-disparity", "64"}), sensor, rig)
                  ->maxDisparity(), 64.f) << "an explicit range wins";
    EXPECT_EQ(makeMatcher(parse({"--source", "replay:x"}), sensor, rig)->maxDisparity(), 256.f) << "else the hint";
    try {
        makeMatcher(near, sensor, std::nullopt);
        FAIL() << "--min-depth without a rig was accepted";
    } catch (const UsageError& e) {
        EXPECT_NE(std::string(e.what()).find("--min-depth needs a calibrated rig"), std::string::npos);
    }
    EXPECT_NE(errorOf({"--source", "replay:x", "--min-depth", "-1"}).find("min-depth"), std::string::npos);
}

TEST(DaemonConfig, BadValuesAreNamed) {
    EXPECT_NE(errorOf({}).find("--source is required"), std::string::npos);
    EXPECT_NE(errorOf({"--source", "camera:0"}).find("unknown source 'camera:0'"), std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--rate", "fast"}).find("--rate"), std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--threads", "0"}).find("--threads"), std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--format", "RGBW10"}).find("unknown Bayer format"), std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--restorer", "magic"}).find("unknown restorer 'magic'"), std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--matcher", "census"}).find("unknown matcher 'census' (available: sgbm-raw"),
              std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--device", "tpu"}).find("--device"), std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--self-ensemble", "3"}).find("--self-ensemble must be 1, 2, 4 or 8"),
              std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--restorer", "bilinear", "--self-ensemble", "2"})
                  .find("restorer bilinear has no network to ensemble"),
              std::string::npos);
    EXPECT_EQ(parse({"--source", "replay:x", "--model", "quality", "--self-ensemble", "8"}).selfEnsemble, 8);
    EXPECT_NE(errorOf({"--bogus"}).find("unknown option --bogus"), std::string::npos);
    EXPECT_NE(errorOf({"--source"}).find("needs a value"), std::string::npos);
}

TEST(DaemonConfig, ConfigFileUnderCommandLine) {
    TempDir dir;
    writeFile(dir / "d.conf", "# comment\nsource = replay:file.sisp\nrate = 5   # trailing\nloop = true\nthreads = 3\n");
    const DaemonConfig config = parse({"--threads", "1"}, (dir / "d.conf").string());
    EXPECT_EQ(config.source.spec, "replay:file.sisp");
    EXPECT_DOUBLE_EQ(config.source.replay.fps, 5.0);
    EXPECT_TRUE(config.source.replay.loop);
    EXPECT_EQ(config.threads, 1u) << "the command line wins";
}

TEST(DaemonConfig, ConfigFileErrorsNameFileAndLine) {
    TempDir dir;
    writeFile(dir / "bad.conf", "source = replay:x\nthreds = 2\n");
    EXPECT_NE(errorOf({}, (dir / "bad.conf").string()).find("line 2: unknown key 'threds'"), std::string::npos);
    writeFile(dir / "bad2.conf", "source replay:x\n");
    EXPECT_NE(errorOf({}, (dir / "bad2.conf").string()).find("line 1: expected 'key = value'"), std::string::npos);
    writeFile(dir / "bad3.conf", "loop = yes\n");
    EXPECT_NE(errorOf({}, (dir / "bad3.conf").string()).find("true or false"), std::string::npos);
    EXPECT_NE(errorOf({}, (dir / "none.conf").string()).find("cannot read config file"), std::string::npos);
}

TEST(DaemonConfig, DropPolicyFollowsTheSource) {
    TempDir dir;
    writeSmallRecording(dir / "a.sisp", 1);
    DaemonConfig config = parse({"--source", ("replay:" + (dir / "a.sisp").string()).c_str()});
    auto source = makeSource(config);
    EXPECT_EQ(overflowPolicy(config, *source), Overflow::Block) << "a replay loses nothing unless asked";
    config.drop = "oldest";
    EXPECT_EQ(overflowPolicy(config, *source), Overflow::DropOldest);
}

TEST(DaemonConfig, MissingRecordingAndMissingDevicesAreNamed) {
    DaemonConfig config = parse({"--source", "replay:/nonexistent/x.sisp"});
    try {
        makeSource(config);
        FAIL();
    } catch (const std::exception& e) {
        EXPECT_NE(std::string(e.what()).find("recording not found: /nonexistent/x.sisp"), std::string::npos);
    }
    config = parse({"--source", "v4l2:/dev/stereoisp-missing0,/dev/stereoisp-missing1"});
    try {
        makeSource(config);
        FAIL();
    } catch (const std::exception& e) {
        EXPECT_NE(std::string(e.what()).find("/dev/stereoisp-missing0: no such device"), std::string::npos) << e.what();
    }
    config = parse({"--source", "v4l2:/dev/video0"});
    EXPECT_THROW(makeSource(config), UsageError);
}

TEST(DaemonConfig, CameraOptionsAndSourceSchemes) {
    const DaemonConfig cameras = parse({"--source", "libcamera:0,1", "--sync", "sequence", "--fps", "60", "--exposure-us",
                                        "8000", "--analogue-gain", "2.5", "--format", "GBRG12P", "--white-level", "4095",
                                        "--max-skew-ms", "2", "--record", "/tmp/raw.sisp"});
    EXPECT_EQ(cameras.source.spec, "libcamera:0,1");
    EXPECT_EQ(cameras.source.pairing.sync, SyncMode::Sequence);
    EXPECT_EQ(cameras.source.pairing.toleranceNs, 2000000);
    EXPECT_DOUBLE_EQ(cameras.source.camera.fps, 60);
    EXPECT_DOUBLE_EQ(cameras.source.camera.exposureUs, 8000);
    EXPECT_DOUBLE_EQ(cameras.source.camera.analogueGain, 2.5);
    EXPECT_EQ(cameras.source.camera.format.toString(), "GBRG12P");
    EXPECT_EQ(cameras.record, "/tmp/raw.sisp");
    EXPECT_EQ(parse({"--source", "v4l2:/dev/a,/dev/b"}).source.pairing.toleranceNs, 0) << "0: half a frame period";
    EXPECT_NE(errorOf({"--source", "v4l2:/dev/a", "--sync", "trigger"}).find("--sync must be timestamp or sequence"),
              std::string::npos);
    EXPECT_NE(errorOf({"--source", "v4l2:/dev/a", "--width", "641"}).find("must be even"), std::string::npos);
    EXPECT_NE(errorOf({"--source", "v4l2:/dev/a", "--format", "RGGB10", "--white-level", "4095"}).find("fit 10 bits"),
              std::string::npos);
    EXPECT_THROW(makeSource(parse({"--source", "libcamera:0"})), UsageError);
    EXPECT_THROW(makeSource(parse({"--source", "v4l2:/dev/a,/dev/b,/dev/c"})), UsageError);
}

TEST(DaemonConfig, TheShippedConfigFileParses) {
    const DaemonConfig config = parse({}, std::string(STEREOISP_SOURCE_DIR) + "/daemon/stereoispd.conf.in");  // its @PATHS@ are in comments only
    EXPECT_EQ(config.source.spec, "v4l2:/dev/video0,/dev/video1");
    EXPECT_EQ(config.source.pairing.sync, SyncMode::Timestamp);
    EXPECT_GT(config.source.noise.a, 0);
}

// Issue: --config /dev/zero grew memory without bound, a folder read as an empty file, a NUL
// byte cut a value short, and --rate 0x10 was taken for 16.
TEST(DaemonConfig, FilesThatAreNoConfigurationAreRefused) {
    TempDir dir;
    EXPECT_NE(errorOf({}, "/dev/zero").find("/dev/zero is not a regular file"), std::string::npos);
    EXPECT_NE(errorOf({}, dir.path().string()).find("is not a regular file"), std::string::npos);
    writeFile(dir / "nul.conf", std::string("source = replay:a.sisp\nthreads = 2\0 9\n", 38));
    EXPECT_NE(errorOf({}, (dir / "nul.conf").string()).find("line 2: holds a NUL byte"), std::string::npos);
    writeFile(dir / "big.conf", std::string(2 << 20, '#'));
    EXPECT_NE(errorOf({}, (dir / "big.conf").string()).find("larger than 1 MiB"), std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--rate", "0x10"}).find("--rate must be"), std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--rate", "inf"}).find("--rate must be"), std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--threads", "0x2"}).find("--threads"), std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--wait-timeout", "nan"}).find("--wait-timeout"), std::string::npos);
    EXPECT_EQ(parse({"--source", "replay:x", "--rate", "2.5e1"}).source.replay.fps, 25.0);
}

TEST(DaemonConfig, LinearRawRestorersAndWhiteBalance) {
    EXPECT_EQ(parse({"--source", "replay:x", "--white-balance", "auto"}).whiteBalance, "auto");
    EXPECT_EQ(parse({"--source", "replay:x", "--white-balance", "2.1,1,1.7"}).whiteBalance, "2.1,1,1.7");
    EXPECT_NE(errorOf({"--source", "replay:x", "--white-balance", "warm"}).find("--white-balance must be auto, three gains"),
              std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--white-balance", "2,0,1"}).find("--white-balance"), std::string::npos);
    SensorInfo linear;
    linear.colour = ColourMetadata{};
    DaemonConfig config = parse({"--source", "replay:x", "--restorer", "fused-bilinear"});
    const auto restorer = makeRestorer(config, linear);
    EXPECT_EQ(restorer->name(), "linear-fused(bilinear)");
    EXPECT_TRUE(restorer->usesSecondary());
    config.restorer = "stereo-demosaicnet";
    EXPECT_THROW(makeRestorer(config, linear), UsageError);
    // fused-stereonet on linear raw: its own linear-domain weights, given both views.
    config.restorer = "fused-stereonet";
    EXPECT_NE(defaultModel("fused-stereonet", true).find("fused_stereo_u3w16_linear.sispnet"), std::string::npos);
    TempDir dir;
    const std::string linearStereo = (dir / "linear_stereo.sispnet").string();
    models::DemosaicNet(models::parseArchitecture("stereo:U2xW4:validity:fused:linear"), 1).save(linearStereo);
    config.model = linearStereo;
    const auto stereo = makeRestorer(config, linear);
    EXPECT_EQ(stereo->name().rfind("linear-fused(fused-stereonet(", 0), 0u) << stereo->name();
    EXPECT_TRUE(stereo->usesSecondary());
    // The sRGB-mosaic one is refused there, naming the linear weights to use.
    const std::string srgbStereo = (dir / "srgb_stereo.sispnet").string();
    models::DemosaicNet(models::parseArchitecture("stereo:U2xW4:validity:fused"), 1).save(srgbStereo);
    config.model = srgbStereo;
    {
        const std::string refused = restorerError(config, linear);
        EXPECT_NE(refused.find("fused_stereo_u3w16_linear.sispnet"), std::string::npos) << refused;
    }
}

// The learned stereo restorer is a restorer like the others: named in the help and in the
// error for an unknown name, a learned one (--model, CUDA), its own shipped weights.
TEST(DaemonConfig, TheLearnedStereoRestorerIsOneOfTheTable) {
    EXPECT_EQ(parse({"--source", "replay:x", "--restorer", "fused-stereonet"}).restorer, "fused-stereonet");
    EXPECT_NE(errorOf({"--source", "replay:x", "--restorer", "magic"}).find("fused-stereonet"), std::string::npos);
    EXPECT_TRUE(isLearnedRestorer("fused-stereonet"));
    EXPECT_TRUE(isLearnedRestorer("fused-demosaicnet"));
    EXPECT_FALSE(isLearnedRestorer("fused-bilinear"));
    EXPECT_NE(defaultModel("fused-stereonet", false).find("fused_stereo_u3w16.sispnet"), std::string::npos);
    EXPECT_NE(defaultModel("fused-demosaicnet", false).find("realtime_u3w16.sispnet"), std::string::npos);
    // The quality size has a learned stereo network for each domain, and no paper one.
    const DaemonConfig qualityStereo = parse({"--source", "replay:x", "--restorer", "fused-stereonet", "--model", "quality"});
    EXPECT_NE(modelPath(qualityStereo, false).find("fused_stereo_u4w32.sispnet"), std::string::npos);
    EXPECT_NE(modelPath(qualityStereo, true).find("fused_stereo_u4w32_linear.sispnet"), std::string::npos);
    try {
        modelPath(parse({"--source", "replay:x", "--restorer", "stereo-demosaicnet", "--model", "quality"}), false);
        ADD_FAILURE() << "a quality paper network was named";
    } catch (const UsageError& e) {
        EXPECT_NE(std::string(e.what()).find("no quality network for stereo-demosaicnet"), std::string::npos) << e.what();
    }
    // A single-view network named for it is refused with the architecture it needs.
    TempDir dir;
    const std::string single = (dir / "single.sispnet").string();
    models::DemosaicNet(models::parseArchitecture("single:U2xW4"), 1).save(single);
    try {
        makeRestorer(parse({"--source", "replay:x", "--restorer", "fused-stereonet", "--model", single.c_str()}), SensorInfo{});
        ADD_FAILURE() << "a single-view network was accepted";
    } catch (const models::ModelError& e) {
        EXPECT_NE(std::string(e.what()).find("needs a fused stereo"), std::string::npos) << e.what();
    }
}

// Without --restorer the model decides: the shipped realtime networks come with the learned
// stereo restorer, a single-view network is fused first, a paper network's file is the paper's
// restorer; --restorer named wins, and an unreadable file is left to the loading to name.
TEST(DaemonConfig, TheRestorerIsTheOneTheModelIsForUnlessOneIsNamed) {
    TempDir dir;
    const std::string single = (dir / "single.sispnet").string(), paper = (dir / "paper.sispnet").string(),
                      stereo = (dir / "stereo.sispnet").string(), broken = (dir / "broken.sispnet").string();
    models::DemosaicNet(models::parseArchitecture("single:U2xW4"), 1).save(single);
    models::DemosaicNet(models::parseArchitecture("stereo:D2xW4:F4:validity"), 1).save(paper);
    models::DemosaicNet(models::parseArchitecture("stereo:U2xW4:validity:fused"), 1).save(stereo);
    std::ofstream(broken) << "not a network";
    auto restorerOf = [](std::vector<const char*> args) {
        args.insert(args.begin(), {"--source", "replay:x"});
        return parse(args).restorer;
    };
    EXPECT_EQ(restorerOf({}), "fused-stereonet");
    EXPECT_EQ(restorerOf({"--model", "realtime"}), "fused-stereonet");
    EXPECT_EQ(restorerOf({"--model", "quality"}), "fused-stereonet");
    EXPECT_EQ(restorerOf({"--model", single.c_str()}), "fused-demosaicnet");
    EXPECT_EQ(restorerOf({"--model", paper.c_str()}), "stereo-demosaicnet");
    EXPECT_EQ(restorerOf({"--model", stereo.c_str()}), "fused-stereonet");
    EXPECT_EQ(restorerOf({"--model", broken.c_str()}), "fused-demosaicnet");
    EXPECT_EQ(restorerOf({"--restorer", "fused-demosaicnet"}), "fused-demosaicnet");
    EXPECT_EQ(restorerOf({"--restorer", "demosaicnet", "--model", stereo.c_str()}), "demosaicnet");
    // Each builds: the default with its shipped weights, the others with theirs.
    EXPECT_EQ(makeRestorer(parse({"--source", "replay:x"}), SensorInfo{})->name().rfind("fused-stereonet(", 0), 0u);
    EXPECT_EQ(makeRestorer(parse({"--source", "replay:x", "--model", single.c_str()}), SensorInfo{})->name().rfind(
                  "fused-demosaicnet(", 0),
              0u);
    EXPECT_EQ(makeRestorer(parse({"--source", "replay:x", "--model", paper.c_str()}), SensorInfo{})->name().rfind(
                  "stereo-demosaicnet(", 0),
              0u);
    try {
        makeRestorer(parse({"--source", "replay:x", "--model", broken.c_str()}), SensorInfo{});
        ADD_FAILURE() << "a broken weights file was accepted";
    } catch (const models::ModelError& e) {
        EXPECT_NE(std::string(e.what()).find("broken.sispnet"), std::string::npos) << e.what();
    }
}

// The learned stereo restorer does not see the secondary's noise; a noisier secondary camera
// takes the fusion that weighs it, unless a restorer is named.
TEST(DaemonConfig, ANoisierSecondaryCameraTakesTheFusionThatWeighsIt) {
    SensorInfo equal, noisier, quieter, slightlyNoisier;
    equal.noise = noisier.noise = quieter.noise = slightlyNoisier.noise = NoiseParams{0.01, 1e-4};
    equal.secondaryNoise = NoiseParams{0.01, 1e-4};
    noisier.secondaryNoise = NoiseParams{0.02, 2e-4};
    quieter.secondaryNoise = NoiseParams{0.005, 5e-5};
    slightlyNoisier.secondaryNoise = NoiseParams{0.012, 1.2e-4};
    const DaemonConfig byDefault = parse({"--source", "replay:x"});
    EXPECT_EQ(restorerForSource(byDefault, SensorInfo{}), "fused-stereonet");
    EXPECT_EQ(restorerForSource(byDefault, equal), "fused-stereonet");
    EXPECT_EQ(restorerForSource(byDefault, quieter), "fused-stereonet");
    EXPECT_EQ(restorerForSource(byDefault, slightlyNoisier), "fused-stereonet");
    EXPECT_EQ(restorerForSource(byDefault, noisier), "fused-demosaicnet");
    EXPECT_EQ(restorerForSource(parse({"--source", "replay:x", "--restorer", "fused-stereonet"}), noisier),
              "fused-stereonet");
    EXPECT_EQ(restorerForSource(parse({"--source", "replay:x", "--restorer", "bilinear"}), noisier), "bilinear");
}

TEST(DaemonConfig, ANetworkIsRefusedOnTheDomainItWasNotTrainedOn) {
    TempDir dir;
    const std::string linearModel = (dir / "linear.sispnet").string(), srgbModel = (dir / "srgb.sispnet").string();
    models::DemosaicNet(models::parseArchitecture("single:U2xW4:linear"), 1).save(linearModel);
    models::DemosaicNet(models::parseArchitecture("single:U2xW4"), 1).save(srgbModel);
    SensorInfo srgb, linear;
    linear.colour = ColourMetadata{};
    auto errorOf = [&](const std::string& model, const SensorInfo& sensor) {
        try {
            makeRestorer(parse({"--source", "replay:x", "--restorer", "fused-demosaicnet", "--model", model.c_str()}), sensor);
        } catch (const UsageError& e) {
            return std::string(e.what());
        }
        return std::string();
    };
    EXPECT_NE(errorOf(linearModel, srgb).find("trained on linear raw, but this source delivers sRGB mosaics"),
              std::string::npos);
    EXPECT_NE(errorOf(srgbModel, linear).find("trained on the paper's sRGB mosaics, but this source delivers linear raw"),
              std::string::npos);
    EXPECT_NE(errorOf(srgbModel, linear).find("--model quality"), std::string::npos) << "the larger network is named too";
    EXPECT_EQ(errorOf(linearModel, linear), "");
    EXPECT_EQ(errorOf(srgbModel, srgb), "");
}

// The shipped files themselves: `--model quality` loads a network of the source's domain for both.
TEST(DaemonConfig, TheShippedQualityNetworksServeTheirDomains) {
    SensorInfo srgb, linear;
    linear.colour = ColourMetadata{};
    const DaemonConfig quality = parse({"--source", "replay:x", "--model", "quality"});
    std::unique_ptr<Restorer> restorer;
    // Linear raw: the quality size's linear learned stereo network.
    EXPECT_EQ(restorerForSource(quality, linear), "fused-stereonet");
    ASSERT_NO_THROW(restorer = makeRestorer(quality, linear));
    EXPECT_NE(restorer->name().find("fused-stereonet(stereo:U4xW32:validity:fused:linear"), std::string::npos)
        << restorer->name();
    ASSERT_NO_THROW(restorer = makeRestorer(parse({"--source", "replay:x", "--model", "quality", "--restorer",
                                                   "fused-demosaicnet"}), linear));
    EXPECT_EQ(restorer->name().rfind("linear-fused(demosaicnet(single:U4xW32:linear", 0), 0u) << restorer->name();
    // sRGB mosaics: the quality size's learned stereo network.
    EXPECT_EQ(restorerForSource(quality, srgb), "fused-stereonet");
    ASSERT_NO_THROW(restorer = makeRestorer(quality, srgb));
    EXPECT_EQ(restorer->name().rfind("fused-stereonet(stereo:U4xW32:validity:fused", 0), 0u) << restorer->name();
    ASSERT_NO_THROW(restorer = makeRestorer(parse({"--source", "replay:x", "--model", "quality", "--restorer",
                                                   "fused-demosaicnet"}), srgb));
    EXPECT_EQ(restorer->name().rfind("fused-demosaicnet(single:U4xW32", 0), 0u) << restorer->name();
}

// --lens-shading: a table of the sensor's size corrects linear raw; anything else is refused
// at start with the file and the problem.
TEST(DaemonConfig, LensShadingServesLinearRawOfItsOwnSize) {
    TempDir dir;
    LensShading shading;
    shading.imageSize = {64, 48};
    for (auto& gains : shading.gains) gains = cv::Mat(3, 4, CV_32FC1, cv::Scalar(1.5f));
    const std::string file = (dir / "shading.yml").string();
    writeLensShading(file, shading, shading, "test");
    const DaemonConfig config = parse({"--source", "replay:x", "--restorer", "bilinear", "--lens-shading", file.c_str()});
    EXPECT_EQ(config.lensShading, file);
    SensorInfo linear, wrongSize, srgb;
    linear.width = 64, linear.height = 48;
    linear.colour = ColourMetadata{};
    wrongSize = linear;
    wrongSize.width = 640, wrongSize.height = 480;
    std::unique_ptr<Restorer> restorer;
    ASSERT_NO_THROW(restorer = makeRestorer(config, linear));
    const cv::Mat frame(48, 64, CV_32FC1, cv::Scalar(0.2f));
    const NoiseParams noise{0, 0};
    restorer->restore({frame, nullptr, linear.format, noise});
    ASSERT_TRUE(restorer->colourUsed());
    EXPECT_TRUE(restorer->colourUsed()->lensShading);
    auto failure = [&](const DaemonConfig& c, const SensorInfo& sensor) {
        try {
            makeRestorer(c, sensor);
        } catch (const std::exception& e) {
            return std::string(e.what());
        }
        return std::string();
    };
    const std::string sized = failure(config, wrongSize);
    EXPECT_NE(sized.find(file), std::string::npos) << sized;
    EXPECT_NE(sized.find("describes 64x48 frames, the sensor delivers 640x480"), std::string::npos) << sized;
    EXPECT_NE(failure(config, srgb).find("--lens-shading corrects a sensor's linear raw"), std::string::npos);
    // A recording's own table (a DNG's GainMap) by default; `none` turns it off.
    SensorInfo carried = linear;
    carried.lensShading = shading;
    auto appliesShading = [&](const DaemonConfig& c, const SensorInfo& sensor) {
        auto r = makeRestorer(c, sensor);
        r->restore({frame, nullptr, sensor.format, noise});
        return r->colourUsed()->lensShading;
    };
    const DaemonConfig plain = parse({"--source", "replay:x", "--restorer", "bilinear"});
    const DaemonConfig none = parse({"--source", "replay:x", "--restorer", "bilinear", "--lens-shading", "none"});
    EXPECT_TRUE(appliesShading(plain, carried));
    EXPECT_FALSE(appliesShading(none, carried));
    EXPECT_FALSE(appliesShading(plain, linear));
    EXPECT_NO_THROW(makeRestorer(none, srgb));
    const std::string missing = (dir / "none.yml").string();
    EXPECT_NE(failure(parse({"--source", "replay:x", "--restorer", "bilinear", "--lens-shading", missing.c_str()}), linear)
                  .find("cannot read"),
              std::string::npos);
}

// The secondary lens's table comes with the primary's for restorers that fuse: the shading
// file's `secondary` camera (none in a file that has the primary only), the tuning's table for
// both modules, a recording's own; `none` and one-view restorers have none.
TEST(DaemonConfig, TheSecondaryLensShadingComesWithThePrimarysForFusingRestorers) {
    TempDir dir;
    auto table = [](float gain) {
        LensShading shading;
        shading.imageSize = {64, 48};
        for (auto& gains : shading.gains) gains = cv::Mat(3, 4, CV_32FC1, cv::Scalar(gain));
        return shading;
    };
    const std::string both = (dir / "both.yml").string(), primaryOnly = (dir / "primary.yml").string();
    writeLensShading(both, table(1.5f), table(1.25f), "test");
    {
        cv::FileStorage file(primaryOnly, cv::FileStorage::WRITE);
        file << "primary" << "{" << "image_width" << 64 << "image_height" << 48 << "red" << table(1.5f).gains[0]
             << "green" << table(1.5f).gains[1] << "blue" << table(1.5f).gains[2] << "}";
    }
    SensorInfo linear;
    linear.width = 64, linear.height = 48;
    linear.colour = ColourMetadata{};
    auto secondaryGain = [&](std::vector<const char*> args, const SensorInfo& sensor) -> std::optional<float> {
        std::vector<const char*> all{"--source", "replay:x"};
        all.insert(all.end(), args.begin(), args.end());
        const std::optional<LensShading> secondary = makeRestorer(parse(all), sensor)->secondaryLensShading();
        if (!secondary) return std::nullopt;
        return secondary->gains[1].at<float>(0, 0);
    };
    EXPECT_EQ(secondaryGain({"--restorer", "fused-bilinear", "--lens-shading", both.c_str()}, linear), 1.25f);
    EXPECT_EQ(secondaryGain({"--restorer", "fused-bilinear", "--lens-shading", primaryOnly.c_str()}, linear), std::nullopt);
    EXPECT_EQ(secondaryGain({"--restorer", "bilinear", "--lens-shading", both.c_str()}, linear), std::nullopt);
    const std::optional<float> tuned =
        secondaryGain({"--restorer", "fused-bilinear", "--tuning", "imx219", "--lens-shading", "tuning"}, linear);
    ASSERT_TRUE(tuned.has_value());
    EXPECT_GT(*tuned, 1.0f) << "the tuning's table, corners brightened";
    SensorInfo recorded = linear;
    recorded.lensShading = table(1.5f);
    recorded.secondaryLensShading = table(1.125f);
    EXPECT_EQ(secondaryGain({"--restorer", "fused-bilinear"}, recorded), 1.125f);
    EXPECT_EQ(secondaryGain({"--restorer", "fused-bilinear", "--lens-shading", "none"}, recorded), std::nullopt);
}

TEST(DaemonConfig, DefectCorrectionIsForSensorsUnlessSaidOtherwise) {
    SensorInfo linear, srgb;
    linear.colour = ColourMetadata{};
    const DaemonConfig automatic = parse({"--source", "replay:x"});
    EXPECT_TRUE(correctsDefects(automatic, linear));
    EXPECT_FALSE(correctsDefects(automatic, srgb)) << "the paper's synthesised mosaics have no defects";
    EXPECT_TRUE(correctsDefects(parse({"--source", "replay:x", "--defect-correction", "on"}), srgb));
    EXPECT_FALSE(correctsDefects(parse({"--source", "replay:x", "--defect-correction", "off"}), linear));
    EXPECT_NE(errorOf({"--source", "replay:x", "--defect-correction", "maybe"}).find("--defect-correction must be auto, on or off"),
              std::string::npos);
}

TEST(DaemonConfig, CamerasDeliveringLinearRawTakeAColourMatrix) {
    const DaemonConfig config =
        parse({"--source", "v4l2:/dev/a,/dev/b", "--colour-matrix", "1.8,-0.6,-0.2,-0.3,1.5,-0.2,0.0,-0.5,1.5"});
    ASSERT_TRUE(config.source.colourMatrix);
    EXPECT_DOUBLE_EQ((*config.source.colourMatrix)(0, 0), 1.8);
    EXPECT_DOUBLE_EQ((*config.source.colourMatrix)(2, 1), -0.5);
    EXPECT_NE(errorOf({"--source", "v4l2:/dev/a,/dev/b", "--colour-matrix", "1,0,0,0,1,0"}).find("--colour-matrix must be 9"),
              std::string::npos);
    EXPECT_NE(errorOf({"--source", "v4l2:/dev/a,/dev/b", "--colour-matrix", "1,1,1,1,1,1,1,1,1"}).find("invertible"),
              std::string::npos);
}

// One table (daemonCommandLine) gives the help, the config keys and the validation; the README's
// option table must not fall behind it.
TEST(DaemonConfig, EveryOptionIsInTheReadmeTable) {
    std::ifstream in(std::string(STEREOISP_SOURCE_DIR) + "/README.md");
    const std::string readme((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    ASSERT_FALSE(readme.empty());
    const CommandLine cli = daemonCommandLine();
    for (const OptionSpec& option : cli.options()) {
        if (option.name == "help" || option.name == "version") continue;
        EXPECT_NE(readme.find("`--" + option.name + "`"), std::string::npos)
            << "--" << option.name << " is not in README.md's option table";
    }
}

TEST(DaemonConfig, ModelNamesPickTheShippedNetworks) {
    // The default: the realtime networks' learned stereo restorer.
    const DaemonConfig byDefault = parse({"--source", "replay:x"});
    EXPECT_NE(modelPath(byDefault, false).find("fused_stereo_u3w16.sispnet"), std::string::npos);
    EXPECT_NE(modelPath(byDefault, true).find("fused_stereo_u3w16_linear.sispnet"), std::string::npos);
    const DaemonConfig realtime = parse({"--source", "replay:x", "--restorer", "fused-demosaicnet"});
    EXPECT_NE(modelPath(realtime, false).find("realtime_u3w16.sispnet"), std::string::npos);
    EXPECT_NE(modelPath(realtime, true).find("realtime_u3w16_linear.sispnet"), std::string::npos);
    const DaemonConfig quality = parse({"--source", "replay:x", "--model", "quality"});
    EXPECT_NE(modelPath(quality, false).find("fused_stereo_u4w32.sispnet"), std::string::npos);
    EXPECT_NE(modelPath(quality, true).find("fused_stereo_u4w32_linear.sispnet"), std::string::npos);
    const DaemonConfig qualitySingle = parse({"--source", "replay:x", "--model", "quality", "--restorer", "fused-demosaicnet"});
    EXPECT_NE(modelPath(qualitySingle, false).find("quality_u4w32.sispnet"), std::string::npos);
    EXPECT_NE(modelPath(qualitySingle, true).find("quality_u4w32_linear.sispnet"), std::string::npos);
    EXPECT_THROW(modelPath(parse({"--source", "replay:x", "--model", "quality", "--restorer", "stereo-demosaicnet"}), true),
                 UsageError);
    EXPECT_EQ(modelPath(parse({"--source", "replay:x", "--model", "/tmp/mine.sispnet"}), false), "/tmp/mine.sispnet");
}

// A source's own tuning (a recording of a tuned rig, an import of a DNG with two calibrations)
// reaches the colour stages; --tuning overrides it.
TEST(DaemonConfig, ASourcesOwnTuningReachesTheColourStagesAndTuningOverridesIt) {
    ColourTuning own = readRaspberryPiTuning(findTuningFile("ov5647"));
    SensorInfo linear;
    linear.width = 64, linear.height = 48;
    linear.colour = ColourMetadata{{1.2, 1, 2.3}, cv::Matx33d::eye(), false};
    linear.colourTuning = own;
    auto kelvinUsed = [&](const DaemonConfig& config) {
        std::unique_ptr<Restorer> restorer = makeRestorer(config, linear);
        restorer->restore({cv::Mat(48, 64, CV_32FC1, cv::Scalar(0.2f)), nullptr, linear.format, NoiseParams{}});
        EXPECT_TRUE(restorer->colourUsed());
        return restorer->colourUsed() ? restorer->colourUsed()->colourTemperature : 0.0;
    };
    EXPECT_NEAR(kelvinUsed(parse({"--source", "replay:x", "--restorer", "bilinear"})), own.colourTemperatureOf({1.2, 1, 2.3}),
                1e-9);
    const DaemonConfig overridden = parse({"--source", "replay:x", "--restorer", "bilinear", "--tuning", "imx219"});
    EXPECT_NEAR(kelvinUsed(overridden), overridden.source.tuning->colourTemperatureOf({1.2, 1, 2.3}), 1e-9);
    ASSERT_NE(own.colourTemperatureOf({1.2, 1, 2.3}), overridden.source.tuning->colourTemperatureOf({1.2, 1, 2.3}))
        << "the two sensors must tell apart";
}

// --rgb-transfer linear: the colour stages end at the matrix (linear sRGB), the frames say so;
// for the paper's sRGB mosaics it is refused.
TEST(DaemonConfig, LinearOutputEndsTheColourStagesAtTheMatrix) {
    SensorInfo linear, srgb;
    linear.width = srgb.width = 64, linear.height = srgb.height = 48;
    linear.colour = ColourMetadata{{1.6, 1, 1.8}, cv::Matx33d(1.8, -0.6, -0.2, -0.3, 1.5, -0.2, 0.0, -0.5, 1.5), false};
    const cv::Mat mosaic(48, 64, CV_32FC1, cv::Scalar(0.1f));
    const DaemonConfig config = parse({"--source", "replay:x", "--restorer", "bilinear", "--rgb-transfer", "linear"});
    std::unique_ptr<Restorer> restorer = makeRestorer(config, linear);
    const cv::Mat out = restorer->restore({mosaic, nullptr, linear.format, NoiseParams{}});
    ASSERT_TRUE(restorer->colourUsed());
    EXPECT_TRUE(restorer->colourUsed()->linearOutput);
    // A flat mosaic: camera RGB is the gains times 0.1, then the matrix.
    const cv::Vec3d expected = linear.colour->cameraToSrgb * cv::Vec3d(0.16, 0.1, 0.18);
    const cv::Vec3f centre = out.at<cv::Vec3f>(24, 32);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(centre[c], std::clamp(expected[c], 0.0, 1.0), 1e-5) << c;
    const cv::Mat display = makeRestorer(parse({"--source", "replay:x", "--restorer", "bilinear"}), linear)
                                ->restore({mosaic, nullptr, linear.format, NoiseParams{}});
    EXPECT_GT(display.at<cv::Vec3f>(24, 32)[1], 1.5 * centre[1]) << "display sRGB is gamma-encoded";
    {
        const std::string refused = restorerError(config, srgb);
        EXPECT_NE(refused.find("--rgb-transfer linear needs linear raw"), std::string::npos) << refused;
    }
    EXPECT_NE(errorOf({"--source", "replay:x", "--rgb-transfer", "log"}).find("must be srgb or linear"), std::string::npos);
}

// --white-balance 3000K: the gains of the sensor's grey under that light, from its tuning's
// white-point curve; the colour matrix follows the same light. Without a tuning it is refused.
TEST(DaemonConfig, AColourTemperatureWhiteBalanceTakesTheTuningsWhitePoint) {
    SensorInfo linear;
    linear.width = 64, linear.height = 48;
    linear.colour = ColourMetadata{{1.0, 1.25, 1.0}, cv::Matx33d::eye(), false};  // the source's brightness gain 1.25
    const DaemonConfig config = parse({"--source", "replay:x", "--restorer", "bilinear", "--tuning", "imx219",
                                       "--white-balance", "3000K"});
    std::unique_ptr<Restorer> restorer = makeRestorer(config, linear);
    restorer->restore({cv::Mat(48, 64, CV_32FC1, cv::Scalar(0.2f)), nullptr, linear.format, NoiseParams{}});
    ASSERT_TRUE(restorer->colourUsed());
    const std::array<double, 3> expected = config.source.tuning->whiteBalanceAt(3000);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(restorer->colourUsed()->whiteBalance[c], 1.25 * expected[c], 1e-12) << c;
    EXPECT_NEAR(restorer->colourUsed()->colourTemperature, 3000, 30) << "the matrix for that light";
    EXPECT_GT(expected[2], 1.5 * expected[0]) << "tungsten: blue far weaker than red";
    {
        const std::string refused =
            restorerError(parse({"--source", "replay:x", "--restorer", "bilinear", "--white-balance", "3000K"}), linear);
        EXPECT_NE(refused.find("white-point curve: add --tuning SENSOR"), std::string::npos) << refused;
    }
    EXPECT_NE(errorOf({"--source", "replay:x", "--white-balance", "900K"}).find("within 1500K..15000K"), std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--white-balance", "warm"}).find("a colour temperature such as 5600K"),
              std::string::npos);
}

// --lens-shading tuning: the tuning file's tables for the module's own lens correct the frames.
TEST(DaemonConfig, TheTuningsLensShadingIsUsedWhenAskedFor) {
    SensorInfo linear;
    linear.width = 64, linear.height = 48;
    linear.colour = ColourMetadata{{1.6, 1, 1.8}, cv::Matx33d::eye(), false};
    linear.format = BayerFormat(BayerFormat::Order::RGGB, 10);
    const DaemonConfig config =
        parse({"--source", "replay:x", "--restorer", "bilinear", "--tuning", "imx219", "--lens-shading", "tuning"});
    // A flat grey under the light the gains balance (RGGB samples divided by the gains).
    cv::Mat grey(48, 64, CV_32FC1);
    for (int y = 0; y < 48; ++y)
        for (int x = 0; x < 64; ++x)
            grey.at<float>(y, x) = static_cast<float>(0.1 / (y % 2 == 0 && x % 2 == 0 ? 1.6 : y % 2 && x % 2 ? 1.8 : 1.0));
    auto brightness = [](const cv::Mat& rgb, int y, int x) {
        const cv::Vec3f v = rgb.at<cv::Vec3f>(y, x);
        return (v[0] + v[1] + v[2]) / 3;
    };
    std::unique_ptr<Restorer> restorer = makeRestorer(config, linear);
    const cv::Mat out = restorer->restore({grey, nullptr, linear.format, NoiseParams{}});
    ASSERT_TRUE(restorer->colourUsed());
    EXPECT_TRUE(restorer->colourUsed()->lensShading);
    // After the correction the corners are brighter than the centre (the module's vignetting,
    // undone); without it the grey stays flat.
    EXPECT_GT(brightness(out, 2, 2), brightness(out, 24, 32) * 1.2f);
    const cv::Mat plain = makeRestorer(parse({"--source", "replay:x", "--restorer", "bilinear", "--tuning", "imx219"}), linear)
                              ->restore({grey, nullptr, linear.format, NoiseParams{}});
    EXPECT_NEAR(brightness(plain, 2, 2), brightness(plain, 24, 32), 0.01);
    const DaemonConfig withoutTuning = parse({"--source", "replay:x", "--restorer", "bilinear", "--lens-shading", "tuning"});
    {
        const std::string refused = restorerError(withoutTuning, linear);
        EXPECT_NE(refused.find("add --tuning SENSOR"), std::string::npos) << refused;
    }
    // A tuned rig's recording carries the tuning with its tables: the replay corrects as the rig did.
    SensorInfo recorded = linear;
    recorded.colourTuning = config.source.tuning;
    const cv::Mat replayed = makeRestorer(withoutTuning, recorded)->restore({grey, nullptr, linear.format, NoiseParams{}});
    EXPECT_EQ(cv::norm(replayed, out, cv::NORM_INF), 0.0);
    recorded.colourTuning->lensShading.reset();
    {
        const std::string refused = restorerError(withoutTuning, recorded);
        EXPECT_NE(refused.find("has no rpi.alsc tables (the recording's tuning; add --tuning SENSOR)"), std::string::npos)
            << refused;
    }
}

// --tuning: the colour stages follow the sensor's tuning; an sRGB-mosaic source is refused; the
// white balance estimator can be chosen, and only where it is used.
TEST(DaemonConfig, ASensorTuningReachesTheColourStages) {
    const DaemonConfig config = parse({"--source", "replay:x", "--restorer", "bilinear", "--tuning", "imx219"});
    ASSERT_TRUE(config.source.tuning);
    SensorInfo linear, srgb;
    linear.width = 64, linear.height = 48;
    linear.colour = ColourMetadata{{1.2, 1, 2.3}, cv::Matx33d::eye(), false};  // a warm light's gains for an imx219
    std::unique_ptr<Restorer> restorer;
    ASSERT_NO_THROW(restorer = makeRestorer(config, linear));
    restorer->restore({cv::Mat(48, 64, CV_32FC1, cv::Scalar(0.2f)), nullptr, linear.format, NoiseParams{}});
    ASSERT_TRUE(restorer->colourUsed());
    const double kelvin = restorer->colourUsed()->colourTemperature;
    EXPECT_NEAR(kelvin, config.source.tuning->colourTemperatureOf({1.2, 1, 2.3}), 1e-9);
    EXPECT_LT(kelvin, 3200) << "tungsten";
    EXPECT_EQ(restorer->colourUsed()->cameraToSrgb, config.source.tuning->matrixAt(kelvin));
    {
        const std::string refused = restorerError(config, srgb);
        EXPECT_NE(refused.find("--tuning gives a sensor's colour"), std::string::npos) << refused;
    }
    EXPECT_NE(errorOf({"--source", "replay:x", "--awb-model", "x.awb"}).find("add --white-balance auto"), std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--awb-period", "5"}).find("add --white-balance auto"), std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--white-balance", "auto", "--awb-period", "0"}).find("awb-period"),
              std::string::npos);
    EXPECT_EQ(parse({"--source", "replay:x", "--white-balance", "auto", "--awb-period", "1"}).awbPeriod, 1);
    EXPECT_EQ(parse({"--source", "replay:x"}).awbPeriod, kDefaultWhiteBalancePeriod);
    EXPECT_EQ(sensorWhiteBalanceModelPath("/usr/share/libcamera/ipa/raspberrypi/imx999.json"), "");
    // The shipped IMX219 fit is the default estimator for --tuning imx219 --white-balance auto, and loads.
    const std::string imx219 = sensorWhiteBalanceModelPath(config.source.tuning->source);
    EXPECT_EQ(imx219, modelDirectory() + "/awb_imx219.awb");
    EXPECT_NO_THROW(WhiteBalanceModel::load(imx219));
    EXPECT_NO_THROW(WhiteBalanceModel::load(sensorWhiteBalanceModelPath(findTuningFile("ov5647"))));
    const DaemonConfig automatic =
        parse({"--source", "replay:x", "--restorer", "bilinear", "--tuning", "imx219", "--white-balance", "auto"});
    restorer = makeRestorer(automatic, linear);
    restorer->restore({cv::Mat(48, 64, CV_32FC1, cv::Scalar(0.2f)), nullptr, linear.format, NoiseParams{}});
    EXPECT_TRUE(restorer->colourUsed()->estimated);
    EXPECT_GT(restorer->colourUsed()->colourTemperature, 0);
}

// --fusion-tolerance reaches every restorer that fuses, sRGB or linear; without it the quality
// networks test more strictly than the realtime ones; values that are not three (or six) positive
// numbers, or a restorer that does not fuse, are refused by name.
TEST(DaemonConfig, TheFusionToleranceReachesEveryFusingRestorer) {
    EXPECT_NE(errorOf({"--source", "replay:x", "--fusion-tolerance", "2,1"}).find("--fusion-tolerance is three numbers"),
              std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--fusion-tolerance", "0,1,1"}).find("--fusion-tolerance"), std::string::npos);
    EXPECT_NE(errorOf({"--source", "replay:x", "--restorer", "demosaicnet", "--fusion-tolerance", "2,1,1.5"})
                  .find("demosaicnet does not fuse the views"),
              std::string::npos);
    EXPECT_DOUBLE_EQ(fusionOptions(parse({"--source", "replay:x"})).tolerance, FusionOptions{}.tolerance);
    // The quality single-view networks' own tests; the learned stereo one learned on the defaults.
    const DaemonConfig quality = parse({"--source", "replay:x", "--model", "quality", "--restorer", "fused-demosaicnet"});
    EXPECT_DOUBLE_EQ(fusionOptions(quality).tolerance, 2);
    EXPECT_DOUBLE_EQ(fusionOptions(quality).lowpassTolerance, 2);
    EXPECT_DOUBLE_EQ(fusionOptions(parse({"--source", "replay:x", "--model", "quality"})).tolerance, FusionOptions{}.tolerance);
    EXPECT_DOUBLE_EQ(fusionOptions(parse({"--source", "replay:x", "--model", "quality", "--fusion-tolerance", "2.5,1,1.5"}))
                         .tolerance, 2.5);
    // Six numbers set the pooled tests as well; five are refused.
    EXPECT_DOUBLE_EQ(fusionOptions(parse({"--source", "replay:x", "--fusion-tolerance", "3,1.5,2,5,2.5,3"})).pooledTolerance, 5);
    EXPECT_NE(errorOf({"--source", "replay:x", "--fusion-tolerance", "3,1.5,2,5,2.5"}).find("or six"), std::string::npos);
    // Known by the network's file, wherever it lies (stereoisp eval takes them so too).
    EXPECT_DOUBLE_EQ(fusionOptions(parse({"--source", "replay:x", "--model", "/opt/quality_u4w32_linear.sispnet"})).tolerance, 2);
    EXPECT_DOUBLE_EQ(networkFusionOptions(defaultModel("fused-demosaicnet", true)).tolerance, FusionOptions{}.tolerance);
    EXPECT_DOUBLE_EQ(fusionOptions(parse({"--source", "replay:x", "--model", "quality", "--restorer", "demosaicnet"})).tolerance, 2);

    SensorInfo srgb;
    const std::optional<FusionOptions> learned = makeRestorer(quality, srgb)->fusesFirst();
    ASSERT_TRUE(learned.has_value());
    EXPECT_DOUBLE_EQ(learned->tolerance, 2);
    const DaemonConfig strictBilinear =
        parse({"--source", "replay:x", "--restorer", "fused-bilinear", "--fusion-tolerance", "0.5,0.5,0.5,0.5,0.5,0.5"});
    EXPECT_DOUBLE_EQ(makeRestorer(strictBilinear, srgb)->fusesFirst()->tolerance, 0.5);

    // Linear raw fuses in the colour stages: a second view whose samples differ by a little
    // more than noise (0.85 sigma) is mostly averaged in by the default tests and mostly refused
    // by strict ones, which leave the primary nearly alone (as bilinear).
    SensorInfo linear;
    linear.colour = ColourMetadata{};
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const NoiseParams noise{0.002, 0.0001};
    cv::Mat primary(64, 64, CV_32FC1), secondary(64, 64, CV_32FC1);
    cv::RNG rng(7);
    rng.fill(primary, cv::RNG::NORMAL, 0.3, std::sqrt(noise.a * 0.3 + noise.b));
    rng.fill(secondary, cv::RNG::NORMAL, 0.3, std::sqrt(1 + 0.85 * 0.85) * std::sqrt(noise.a * 0.3 + noise.b));
    const WarpedView warped = alignedView(secondary, cv::Mat(64, 64, CV_8UC1, cv::Scalar(255)));
    auto restored = [&](const DaemonConfig& config, const WarpedView* view) {
        return makeRestorer(config, linear)->restore({primary, view, format, noise});
    };
    const cv::Mat alone = restored(parse({"--source", "replay:x", "--restorer", "bilinear"}), nullptr);
    const cv::Mat fused = restored(parse({"--source", "replay:x", "--restorer", "fused-bilinear"}), &warped);
    const cv::Mat refused = restored(strictBilinear, &warped);
    const double fusedChange = cv::norm(fused, alone, cv::NORM_L2), strictChange = cv::norm(refused, alone, cv::NORM_L2);
    std::printf("  change from the primary alone: default %.4f, strict %.4f\n", fusedChange, strictChange);
    EXPECT_LT(strictChange, 0.5 * fusedChange);
}
