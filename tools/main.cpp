// stereoisp: the developer's tool. Subcommands:
//   synth  RGB stereo folders -> raw pair recording (PROTOCOL.md section 1)
//   sub    subscribe to a running stereoispd and write what arrives
//   info   print and validate a recording
//   record raw pairs from cameras or a replay into a recording
//   devices list video nodes and libcamera cameras
// Every subcommand has --help; errors print one line and exit non-zero.

#include <algorithm>
#include <cstdio>
#include <iostream>
#include <map>
#include <sstream>
#include <stdexcept>

#include "clients/subscriber.h"
#include "clients/viewer.h"
#include "common/allocator.h"
#include "common/cli.h"
#include "isp/mosaic.h"
#include "isp/lens_shading.h"
#include "isp/colour_tuning.h"
#include "isp/noise.h"
#include "isp/self_ensemble.h"
#include "isp/stereo_matcher.h"
#include "replay/raw_still.h"
#include "replay/recording.h"
#include "tools/calibrate.h"
#include "tools/capture_tools.h"
#include "tools/control_tools.h"
#include "tools/bench.h"
#include "tools/import.h"
#include "tools/eval.h"
#include "tools/fit_awb.h"
#include "tools/synth.h"
#include "tools/train.h"

using namespace stereoisp;

namespace {

constexpr const char* kUsage =
    "stereoisp: tools for the StereoISP daemon\n\n"
    "usage: stereoisp COMMAND [options]   (stereoisp COMMAND --help for details)\n\n"
    "commands:\n"
    "  synth INPUT_DIR --out FILE   synthesise a raw pair recording from RGB stereo data\n"
    "  sub ENDPOINT [--out DIR]     watch stereoispd's stream; write RGB + disparity with --out\n"
    "  view ENDPOINT [--http H:P]   a live web page of the stream (RGB, disparity, plots)\n"
    "  ctl ENDPOINT status|get|set K V|record start F|record stop|snapshot DIR   control a running daemon\n"
    "  keygen FILE                  a CURVE key pair for the daemon or a client\n"
    "  info FILE                    print and validate a recording\n"
    "  record --source S --out FILE record raw pairs from cameras or a replay\n"
    "  import P.dng S.dng ... --out FILE  raw stills (DNG, camera raw) into a recording\n"
    "  devices                      list V4L2 video nodes and libcamera cameras\n"
    "  rig --out FILE               write a realistic unrectified rig's calibration (test data)\n"
    "  calibrate FILE --board CxR --square M --out FILE   stereo calibration from a chessboard recording\n"
    "  noise FILE                   fit the cameras' noise model from a recording of a still scene\n"
    "  shading FILE --out FILE      measure the lenses' shading from a recording of a flat field\n"
    "  train --arch ARCH --out FILE  train a learned restorer (checkpointed, resumable)\n"
    "  fit-awb --out FILE           fit the automatic white balance on the train split\n"
    "  eval INPUT_DIR... --single W  PROTOCOL.md v1 quality table and stereo metrics\n"
    "  bench                        the pipelines side by side: fps, latency, stages, PSNR, GMAC/s\n";

int synthCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp synth INPUT_DIR --out FILE [--condition P10|P100|G10|clean] [--cfa RGGB] [--seed N]\n\n"
                    "Reads every stereo scene under INPUT_DIR (Middlebury 2014/2003, KITTI 2015/2012, FlyingThings3D\n"
                    "layouts), mosaics and adds noise per PROTOCOL.md section 1, and writes one record per scene\n"
                    "with the clean left image and ground-truth disparity alongside.",
                    {{"out", "FILE", "recording to write (.sisp)"},
                     {"condition", "COND", "P10 (default), P100, G10, clean, P<photons> / G<sigma*255>; or linear raw "
                                           "(PROTOCOL section 6): LP10, LP100, LREAD, Lclean"},
                     {"cfa", "ORDER", "RGGB (default), BGGR, GRBG, GBRG"},
                     {"seed", "N", "noise seed; record i uses N + i (default 1000, as PROTOCOL's evaluation)"},
                     {"bit-depth", "BITS", "sample bit depth, 10..16 (default 12)"},
                     {"crop", "WxH", "centre-crop every scene to this size (default: the largest all share)"},
                     {"repeat", "N", "records per scene, each with a new noise draw (default 1)"},
                     {"fps", "F", "frame rate of the recorded timestamps (default 10)"},
                     {"no-truth", "", "do not store the clean image and the ground-truth disparity"},
                     {"calibration", "FILE[,FILE]", "un-rectify every pair as this rig's native cameras see it (OpenCV "
                                                    "file or ROS pair; its sensor size replaces --crop); stored in the header"},
                     {"lens", "TUNING", "linear conditions: both views shaded by this tuning file's (or sensor's: imx219) "
                                        "lens before the noise; its table stored in the header for both cameras"},
                     {"secondary-noise", "R", "linear conditions: the secondary camera's noise variance R times the "
                                              "primary's, its model stored in the header (default 1)"}});
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    if (cli.positional().size() != 1) throw UsageError("synth needs exactly one INPUT_DIR");
    SynthOptions options;
    options.input = cli.positional()[0];
    options.output = cli.get("out");
    if (options.output.empty()) throw UsageError("synth needs --out FILE");
    if (cli.has("condition")) {
        options.linear = parseLinearCondition(cli.get("condition"));
        const auto condition = options.linear ? NoiseCondition::parse("clean") : NoiseCondition::parse(cli.get("condition"));
        if (!condition) throw UsageError("unknown condition '" + cli.get("condition") + "' (P10, P100, G10, clean)");
        options.condition = *condition;
    }
    const auto cfa = BayerFormat::orderFromString(cli.get("cfa", "RGGB"));
    if (!cfa) throw UsageError("unknown CFA '" + cli.get("cfa") + "' (RGGB, BGGR, GRBG, GBRG)");
    options.cfa = *cfa;
    options.seed = static_cast<uint64_t>(cli.getInteger("seed", 1000, 0, INT64_MAX));
    options.bitDepth = static_cast<unsigned>(cli.getInteger("bit-depth", 12, 10, 16));
    options.blackLevel = 1u << (options.bitDepth - 4);
    options.repeat = static_cast<unsigned>(cli.getInteger("repeat", 1, 1, 100000));
    options.fps = cli.getNumber("fps", 10, 0.01, 10000);
    options.truth = !cli.has("no-truth");
    options.calibration = cli.get("calibration");
    options.lens = cli.get("lens");
    options.secondaryNoise = cli.getNumber("secondary-noise", 1, 0.01, 100);
    if (cli.has("crop")) {
        unsigned w = 0, h = 0;
        if (!parseWxH(cli.get("crop"), w, h) || w < 16 || h < 16)
            throw UsageError("--crop must be WxH (at least 16x16), got '" + cli.get("crop") + "'");
        options.cropWidth = w;
        options.cropHeight = h;
    }
    const std::size_t written = synthesiseRecording(options, true);
    std::cout << "wrote " << written << " record(s) to " << options.output << "\n";
    return 0;
}

int subCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp sub ENDPOINT [--out DIR] [--count N] [--timeout S]\n\n"
                    "Subscribes to stereoispd at ENDPOINT, prints fps and latency, and with --out writes rgb_NNNNNN.png, disparity_NNNNNN.png (16-bit,\n"
                    "value = disparity * 256, 0 = invalid) and disparity_NNNNNN_color.png. Ends at the stream's end,\n"
                    "after N frames, or after S seconds without a message.",
                    {{"out", "DIR", "folder for the images (created)"},
                     {"count", "N", "stop after N frames (default: until the stream ends)"},
                     {"timeout", "S", "give up after S seconds without a message (default 10)"},
                     {"curve-server-key", "FILE", "the daemon's public key (.pub) when it runs with CURVE"},
                     {"curve-key", "FILE", "this client's secret key file (`stereoisp keygen`)"}});
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    if (cli.positional().size() != 1) throw UsageError("sub needs exactly one ENDPOINT");
    SubscribeOptions options;
    options.endpoint = cli.positional()[0];
    options.outDir = cli.get("out");
    options.curve = curveClientKeys(cli);
    options.count = cli.getInteger("count", 0, 0, INT32_MAX);
    options.timeoutS = cli.getNumber("timeout", 10, 0.01, 86400);
    return runSubscriber(options, std::cout);
}

int viewCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp view ENDPOINT [--http 127.0.0.1:8080]\n\n"
                    "Subscribes to stereoispd at ENDPOINT and serves a live page: the RGB, the colour-mapped\n"
                    "disparity (measured / filled / none apart), disparity and depth under the cursor (depth with a\n"
                    "calibrated rig), single camera vs stereo when the daemon runs with --publish-single, and plots of\n"
                    "fps, latency p50/p99, pair skew and drops. Survives daemon restarts; says \"no stream\" when\n"
                    "nothing arrives. Open the printed address in a browser; SIGINT stops it.",
                    {{"http", "HOST:PORT", "where to serve the page (default 127.0.0.1:8080; port 0 = any free one)"},
                     {"curve-server-key", "FILE", "the daemon's public key (.pub) when it runs with CURVE"},
                     {"curve-key", "FILE", "this client's secret key file (`stereoisp keygen`)"}});
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    if (cli.positional().size() != 1) throw UsageError("view needs exactly one ENDPOINT");
    ViewerOptions options;
    options.endpoint = cli.positional()[0];
    options.http = cli.get("http", options.http);
    options.curve = curveClientKeys(cli);
    try {
        return runViewer(options, std::cout);
    } catch (const std::invalid_argument& e) {
        throw UsageError(e.what());
    }
}

int infoCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp info FILE\n\n"
                    "Prints a recording's header and record count and checks every record. Exits 1 when the\n"
                    "file is damaged (the intact records are still listed), 2 when it cannot be read at all.",
                    {});
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    if (cli.positional().size() != 1) throw UsageError("info needs exactly one FILE");
    RecordingReader reader(cli.positional()[0]);
    const auto& h = reader.header();
    const SensorInfo& sensor = reader.sensor();
    std::cout << "file:        " << reader.path().string() << " (" << reader.fileSize() << " bytes)\n"
              << "sensor:      " << h.width() << "x" << h.height() << " " << sensor.format.toString() << ", black "
              << h.black_level() << ", white " << h.white_level() << "\n"
              << "noise:       a=" << h.noise().a() << " b=" << h.noise().b()
              << (h.condition().empty() ? "" : " (condition " + h.condition() + ")") << "\n";
    if (sensor.secondaryNoise)
        std::cout << "secondary:   its own noise a=" << sensor.secondaryNoise->a << " b=" << sensor.secondaryNoise->b << "\n";
    if (sensor.colour)
        std::cout << "colour:      linear raw, white balance " << sensor.colour->whiteBalance[0] << ", "
                  << sensor.colour->whiteBalance[1] << ", " << sensor.colour->whiteBalance[2]
                  << ", colour matrix to sRGB given\n";
    if (sensor.colourTuning) {
        const ColourTuning& tuning = *sensor.colourTuning;
        std::cout << "colour tuning: " << tuning.matrices.size() << " matrices, " << tuning.matrices.front().kelvin << "-"
                  << tuning.matrices.back().kelvin << " K, " << tuning.whitePoints.size() << " white points"
                  << (tuning.interpolateInMired ? ", interpolated in mired" : "") << ", from " << tuning.source << "\n";
        if (tuning.lensShading)
            std::cout << "tuning lens shading: " << tuning.lensShading->grid.width << "x" << tuning.lensShading->grid.height
                      << " cells over the whole array, colour tables at " << tuning.lensShading->red.size() << " and "
                      << tuning.lensShading->blue.size() << " lights (used with --lens-shading tuning)\n";
    }
    for (const auto& [camera, shading] : {std::pair{"primary", &sensor.lensShading}, std::pair{"secondary", &sensor.secondaryLensShading}})
        if (*shading) {
            double largest = 0;
            for (const cv::Mat& gains : (*shading)->gains) {
                double high = 0;
                cv::minMaxLoc(gains, nullptr, &high);
                largest = std::max(largest, high);
            }
            std::cout << "lens shading: " << camera << ", " << (*shading)->grid().width << "x" << (*shading)->grid().height
                      << " cells, largest gain " << largest << "\n";
        }
    if (sensor.sensorArea)
        std::cout << "sensor area: " << sensor.sensorArea->toString() << " (the primary's frames on its sensor)\n";
    if (sensor.rig)
        std::cout << "rig:         calibrated, rectified focal " << sensor.rig->focal() << " px, baseline "
                  << sensor.rig->baseline() << " m\n";
    if (h.calibration().max_disparity() > 0)
        std::cout << "disparity:   up to " << h.calibration().max_disparity() << " px\n";
    if (!h.provenance().empty()) std::cout << "provenance:  " << h.provenance() << "\n";
    std::cout << "records:     " << reader.size() << "\n";
    if (reader.size() > 0) {
        const auto first = reader.readRecord(0);
        const double span = static_cast<double>(reader.primaryTimeNs(reader.size() - 1) - reader.primaryTimeNs(0)) / 1e9;
        std::cout << "duration:    " << span << " s";
        if (reader.size() > 1 && span > 0) std::cout << " (" << static_cast<double>(reader.size() - 1) / span << " fps)";
        std::cout << "\nground truth: " << (first.has_truth() ? "clean left image and disparity" : "none") << "\n";
    }
    if (!reader.damage().empty()) {
        std::cout << "damage:\n" << reader.damageSummary();
        std::cerr << "stereoisp info: " << reader.path().string() << " is damaged: " << reader.damage().size()
                  << " damaged span(s), " << reader.size() << " intact record(s)\n";
        return 1;
    }
    std::cout << "status:      ok\n";
    return 0;
}

int noiseCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp noise FILE [FILE ...] [--max-frames N]\n\n"
                    "Fits the noise model variance = a*x + b of each camera from recordings of a still scene\n"
                    "(every record one capture of the same view) and prints the noise lines for stereoispd's\n"
                    "configuration. Records are grouped by the analogue gain their frames report; at two or more\n"
                    "gains it also fits how the noise grows with the gain (shot noise with it, read noise partly\n"
                    "before the gain stage and partly after it) and prints the model at unity gain with\n"
                    "noise-b-post. Gains are as the frames report them: multipliers from libcamera and from V4L2\n"
                    "with a gain law (--v4l2-gain-law), the driver's codes otherwise.",
                    {{"max-frames", "N", "use at most the first N records of each gain (default 64)"},
                     {"tuning", "SENSOR|FILE", "also print the sensor's tuning noise profile (rpi.noise) for the "
                                               "recording's mode, what stereoispd --tuning starts from, to compare"}});
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    if (cli.positional().empty()) throw UsageError("noise needs one or more FILEs");
    const auto maxFrames = static_cast<std::size_t>(cli.getInteger("max-frames", 64, 2, 100000));
    struct Captures {
        std::string file;  // the first recording holding this gain, for the messages
        std::vector<cv::Mat> primary, secondary;
    };
    std::map<double, Captures> byGain;  // 0: the frames report no gain
    std::optional<SensorInfo> first;
    for (const std::string& file : cli.positional()) {
        RecordingReader reader(file);
        const SensorInfo& sensor = reader.sensor();
        if (first && (sensor.width != first->width || sensor.height != first->height ||
                      sensor.blackLevel != first->blackLevel || sensor.whiteLevel != first->whiteLevel))
            throw std::runtime_error(file + " holds another sensor's frames (size or levels) than " + cli.positional()[0]);
        if (!first) first = sensor;
        for (std::size_t i = 0; i < reader.size(); ++i) {
            const RawPair pair = reader.read(i);
            Captures& captures = byGain[pair.primary.controls.analogueGain];
            if (captures.primary.size() >= maxFrames) continue;
            if (captures.file.empty()) captures.file = file;
            auto normalise = [&](const RawFrame& frame) {
                return normaliseSamples(frame.samples, sensor.width, sensor.height, sensor.blackLevel, sensor.whiteLevel);
            };
            captures.primary.push_back(normalise(pair.primary));
            captures.secondary.push_back(normalise(pair.secondary));
        }
    }
    // Per gain, each camera's fit; the daemon takes one model for both unless they differ.
    std::vector<std::pair<double, NoiseParams>> perGain[2];
    bool camerasDiffer = false;
    for (const auto& [gain, captures] : byGain) {
        char at[32] = "";
        if (gain > 0) std::snprintf(at, sizeof at, " at gain %.3g", gain);
        if (captures.primary.size() < 2)
            throw std::runtime_error(captures.file + ": " + std::to_string(captures.primary.size()) + " intact record(s)" +
                                     at + "; a noise fit needs at least 2 captures of a still scene at each gain");
        const NoiseFit fits[] = {fitNoiseModel(captures.primary), fitNoiseModel(captures.secondary)};
        const char* names[] = {"primary", "secondary"};
        for (int v = 0; v < 2; ++v) {
            std::printf("%-10s a=%.4g b=%.4g%s (%zu frames, %d brightness levels, rms residual %.2g)\n", names[v],
                        fits[v].params.a, fits[v].params.b, at, captures.primary.size(), fits[v].bins, fits[v].rms);
            perGain[v].emplace_back(gain, fits[v].params);
        }
        // Two cameras far apart (a noisier unit, another gain, a warmer sensor): the fusion then
        // needs each one's model, to test their agreement and weigh them.
        constexpr double kMidGrey = 0.18, kNoiseMismatch = 1.25;
        const double ratio = fits[1].params.variance(kMidGrey) / fits[0].params.variance(kMidGrey);
        if (ratio > kNoiseMismatch || ratio < 1 / kNoiseMismatch) {
            std::printf("note: the secondary's noise variance at mid grey is %.2fx the primary's%s: stereoispd gets "
                        "each camera's model (noise-secondary-a / -b below); check that both cameras run at the same "
                        "gain and exposure\n",
                        ratio, at);
            camerasDiffer = true;
        }
    }
    std::printf("recorded   a=%.4g b=%.4g (the first recording's header)\n", first->noise.a, first->noise.b);
    if (cli.has("tuning")) {
        const ColourTuning tuning = readRaspberryPiTuning(findTuningFile(cli.get("tuning")));
        if (!tuning.noise) throw std::runtime_error(tuning.source + " has no rpi.noise profile");
        const cv::Size frame(static_cast<int>(first->width), static_cast<int>(first->height));
        const NoiseParams profile = first->sensorArea ? noiseOfMode(*tuning.noise, *first->sensorArea, frame) : *tuning.noise;
        std::printf("tuning     a=%.4g b=%.4g at unity gain (%s's rpi.noise%s)\n", profile.a, profile.b,
                    tuning.source.c_str(), first->sensorArea ? ", for the recording's mode" : ", full resolution");
    }
    // Equal cameras: one model, the two fits' mean, for both.
    std::vector<std::pair<double, NoiseParams>> both = perGain[0];
    for (std::size_t i = 0; i < both.size(); ++i)
        both[i].second = {0.5 * (perGain[0][i].second.a + perGain[1][i].second.a),
                          0.5 * (perGain[0][i].second.b + perGain[1][i].second.b)};
    const auto& primaryFits = camerasDiffer ? perGain[0] : both;
    auto meanOf = [](const std::vector<std::pair<double, NoiseParams>>& fits) {
        NoiseParams mean;
        for (const auto& [gain, params] : fits) mean.a += params.a / fits.size(), mean.b += params.b / fits.size();
        return mean;
    };
    if (primaryFits.size() == 1 || primaryFits.front().first == 0) {
        if (primaryFits.size() > 1) std::printf("(some frames report no gain: one model over all of them)\n");
        const NoiseParams primary = meanOf(primaryFits);
        std::printf("\nnoise-a = %.4g\nnoise-b = %.4g\n", primary.a, primary.b);
        if (camerasDiffer) {
            const NoiseParams secondary = meanOf(perGain[1]);
            std::printf("noise-secondary-a = %.4g\nnoise-secondary-b = %.4g\n", secondary.a, secondary.b);
        }
        return 0;
    }
    const GainNoiseFit fit = fitGainNoiseModel(primaryFits);
    const NoiseParams unity = fit.model.at(1);
    std::printf("across %zu gains: shot noise %.4g x gain, read noise %.4g x gain^2 + %.4g (rms residual %.1f %% / %.1f %%)\n",
                primaryFits.size(), fit.model.shotPerGain, fit.model.readBeforeGain, fit.model.readAfterGain,
                100 * fit.rmsShot, 100 * fit.rmsRead);
    std::printf("\nnoise-gain = 1\nnoise-a = %.4g\nnoise-b = %.4g\nnoise-b-post = %.4g\n", unity.a, unity.b,
                fit.model.readAfterGain);
    if (camerasDiffer) {
        // At the primary's reference gain, with its own split of the read noise across gain.
        const GainNoiseModel secondaryModel = fitGainNoiseModel(perGain[1]).model;
        const NoiseParams secondary = secondaryModel.at(1);
        std::printf("noise-secondary-a = %.4g\nnoise-secondary-b = %.4g\nnoise-secondary-b-post = %.4g\n", secondary.a,
                    secondary.b, secondaryModel.readAfterGain);
    }
    return 0;
}

int shadingCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp shading FILE --out SHADING.yml [--grid 32x24] [--max-gain 4] [--max-frames N]\n\n"
                    "Measures each camera's lens shading (vignetting and colour shading) from a recording of a flat\n"
                    "field: a white card or a diffuser evenly lit in front of both lenses, out of focus, filling the view,\n"
                    "its brightest part well under white (`stereoisp record`, a few records; more average the noise).\n"
                    "Writes the gain tables of both cameras for stereoispd --lens-shading.",
                    {{"out", "FILE", "the lens shading file to write (OpenCV YAML)"},
                     {"grid", "COLSxROWS", "cells of the gain table (default 32x24)"},
                     {"max-gain", "G", "largest gain a corner may get, 1-16 (default 4)"},
                     {"max-frames", "N", "use at most the first N records (default 64)"}});
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    if (cli.positional().size() != 1) throw UsageError("shading needs exactly one FILE");
    if (!cli.has("out")) throw UsageError("shading needs --out FILE");
    unsigned cols = 32, rows = 24;
    if (cli.has("grid") && (!parseWxH(cli.get("grid"), cols, rows) || cols < 2 || rows < 2 || cols > 256 || rows > 256))
        throw UsageError("--grid must be COLSxROWS, 2x2 to 256x256, got '" + cli.get("grid") + "'");
    const double maxGain = cli.getNumber("max-gain", 4, 1.01, kMaxLensShadingGain);
    const auto maxFrames = static_cast<std::size_t>(cli.getInteger("max-frames", 64, 1, 100000));
    RecordingReader reader(cli.positional()[0]);
    const SensorInfo& sensor = reader.sensor();
    if (!sensor.colour)
        throw std::runtime_error(reader.path().string() + " holds the paper's sRGB mosaics, not a sensor's linear raw: "
                                 "lens shading is measured on a camera's flat-field recording");
    // Summed as they are read: a 12-megapixel sensor's 64 frames would not fit in memory.
    cv::Mat sums[2];
    std::size_t frames = 0;
    for (; frames < std::min(reader.size(), maxFrames); ++frames) {
        const RawPair pair = reader.read(frames);
        const RawFrame* both[2] = {&pair.primary, &pair.secondary};
        for (int v = 0; v < 2; ++v) {
            const cv::Mat frame = normaliseSamples(both[v]->samples, sensor.width, sensor.height, sensor.blackLevel, sensor.whiteLevel);
            if (sums[v].empty()) sums[v] = cv::Mat::zeros(frame.size(), CV_64FC1);
            cv::add(sums[v], frame, sums[v], cv::noArray(), CV_64F);
        }
    }
    if (frames == 0) throw std::runtime_error(reader.path().string() + " holds no intact record");
    std::vector<cv::Mat> views[2];
    for (int v = 0; v < 2; ++v) {
        cv::Mat mean;
        sums[v].convertTo(mean, CV_32F, 1.0 / static_cast<double>(frames));
        views[v].push_back(mean);
    }
    const cv::Size grid(static_cast<int>(cols), static_cast<int>(rows));
    const char* names[] = {"primary", "secondary"};
    LensShadingFit fits[2];
    for (int v = 0; v < 2; ++v) {
        try {
            fits[v] = measureLensShading(views[v], sensor.format, grid, maxGain);
        } catch (const std::runtime_error& e) {
            throw std::runtime_error(reader.path().string() + ", " + names[v] + " camera: " + e.what());
        }
        std::printf("%-10s %zu frames, level %.3f of white at the brightest cell, largest gain %.2f, %d cell gain(s) "
                    "clamped to %.2f, roughness %.2f %%\n",
                    names[v], frames, fits[v].referenceLevel, fits[v].largestGain, fits[v].clampedCells, maxGain,
                    100 * fits[v].roughness);
        if (fits[v].roughness > 0.02)
            std::printf("warning: the %s table is rough (%.1f %% from cell to cell): a flat field gives a smooth one; "
                        "check that the card fills the view, evenly lit and out of focus\n",
                        names[v], 100 * fits[v].roughness);
    }
    const std::string comment = "lens shading of " + reader.path().filename().string() + " (" + std::to_string(frames) +
                                " frames), stereoisp shading --grid " + std::to_string(cols) + "x" + std::to_string(rows) +
                                " --max-gain " + cli.get("max-gain", "4");
    writeLensShading(cli.get("out"), fits[0].shading, fits[1].shading, comment);
    std::printf("wrote %s (stereoispd --lens-shading %s)\n", cli.get("out").c_str(), cli.get("out").c_str());
    return 0;
}

int trainCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp train --arch ARCH --out FILE [--steps N] [--minutes M]\n\n"
                    "Trains DemosaicNet (ARCH single:DnxWm:Fk), a U-Net on the packed planes (single:UnxWm, n scales)\n"
                    "or Stereo DemosaicNet (stereo:DnxWm:Fk[:validity]) on "
                    "patches synthesised from PROTOCOL.md's train split. Checkpoints go to FILE.ckpt/ every\n"
                    "--validate-every steps; running the same command again resumes there. Writes FILE and a\n"
                    "model card FILE with .md when all steps are done.",
                    {{"arch", "ARCH", "architecture (default single:D5xW32:F16)"},
                     {"out", "FILE", "weights to write"},
                     {"data", "DIR", "the shared data folder (default ../shared/data)"},
                     {"steps", "N", "training steps (default 20000)"},
                     {"minutes", "M", "stop (resumably) after M minutes of wall time"},
                     {"batch", "N", "patches per step (default 16)"},
                     {"patch", "P", "patch size in pixels, even (default 64)"},
                     {"lr", "RATE", "Adam learning rate (default 1e-4, the paper's)"},
                     {"schedule", "S", "learning rate: constant (default) or cosine (to 2 % at the last step)"},
                     {"stage1-steps", "N", "stereo: steps of stage 1, the primary twice (default 0)"},
                     {"seed", "N", "seed of weights and data (default 1)"},
                     {"threads", "N", "LibTorch threads (default 2)"},
                     {"validate-every", "N", "steps between validation + checkpoint (default 500)"},
                     {"device", "DEVICE", "cpu (default) or cuda"},
                     {"fused-share", "F", "single: share of fused stereo samples, 0..1 (default 0)"},
                     {"clean-share", "C", "sRGB mosaics: share of clean patches, 0..1 (default 0.2)"},
                     {"partial-views", "S", "single: share of averaged-view parts with 1-2 views, 0..1 (default 0)"},
                     {"hard-share", "H", "single (sRGB): share of clean patches mined as the hardest of 4 crops to demosaic, 0..1 (default 0)"},
                     {"init", "WEIGHTS", "start from these weights (fine-tuning)"},
                     {"init-steps", "N", "steps the --init weights were trained, for the model card"}});
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    TrainOptions options;
    options.fusedShare = cli.getNumber("fused-share", 0, 0, 1);
    options.cleanShare = cli.getNumber("clean-share", options.cleanShare, 0, 1);
    options.partialViewShare = cli.getNumber("partial-views", 0, 0, 1);
    options.hardShare = cli.getNumber("hard-share", 0, 0, 1);
    options.init = cli.get("init");
    options.initSteps = cli.getInteger("init-steps", 0, 0, 100000000);
    options.architecture = cli.get("arch", options.architecture);
    options.output = cli.get("out");
    if (options.output.empty()) throw UsageError("train needs --out FILE");
    options.dataDir = cli.get("data", "../shared/data");
    options.steps = cli.getInteger("steps", options.steps, 1, 100000000);
    options.minutes = cli.getNumber("minutes", 0, 0, 100000);
    options.batch = static_cast<int>(cli.getInteger("batch", options.batch, 1, 4096));
    options.patch = static_cast<int>(cli.getInteger("patch", options.patch, 16, 1024));
    if (options.patch % 2) throw UsageError("--patch must be even");
    options.learningRate = cli.getNumber("lr", options.learningRate, 1e-7, 1);
    options.schedule = cli.get("schedule", "constant");
    if (options.schedule != "constant" && options.schedule != "cosine")
        throw UsageError("--schedule must be constant or cosine, not '" + options.schedule + "'");
    options.stage1Steps = cli.getInteger("stage1-steps", 0, 0, 100000000);
    options.seed = static_cast<uint64_t>(cli.getInteger("seed", 1, 0, INT32_MAX));
    options.threads = static_cast<int>(cli.getInteger("threads", 2, 1, 256));
    options.validateEvery = cli.getInteger("validate-every", options.validateEvery, 1, 100000000);
    options.device = cli.get("device", "cpu");
    return runTraining(options);
}

int fitAwbCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp fit-awb --out FILE [--data DIR] [--draws N] [--seed N] [--ridge L]\n\n"
                    "Fits the automatic white balance (--white-balance auto) on PROTOCOL.md's train split: every photo is\n"
                    "unprocessed into linear raw with random cameras, lights, brightness and noise (section 6's draws),\n"
                    "and a linear model learns the light's gains from the cues of isp/white_balance.h. Prints the\n"
                    "angular error of the light on held-out photos for the model, its prior alone and each cue.",
                    {{"out", "FILE", "the model file to write"},
                     {"data", "DIR", "the shared data folder (default ../shared/data)"},
                     {"draws", "N", "draws per photo (default 6)"},
                     {"seed", "N", "seed of the draws (default 1)"},
                     {"ridge", "L", "ridge penalty on the cue weights (default 1e-3)"},
                     {"filter-size", "N", "taps per axis of the log-chroma histogram filter (default 40; 0: cues only)"},
                     {"tuning", "SENSOR|FILE", "fit for this sensor (a libcamera Raspberry Pi tuning, e.g. imx219): its colour "
                                               "matrices and lights along its white-point curve instead of section 6's cameras"},
                     {"compare", "FILE", "also score this model (e.g. the shipped awb_linear.awb) on the same held-out examples"},
                     {"histogram-step", "S", "log chroma per histogram bin (default 0.04)"},
                     {"smoothness", "W", "penalty on the filter's roughness (default 1e-3)"},
                     {"iterations", "N", "gradient steps of the filter fit (default 400)"}});
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    FitAwbOptions options;
    options.output = cli.get("out");
    if (options.output.empty()) throw UsageError("fit-awb needs --out FILE");
    options.dataDir = cli.get("data", "../shared/data");
    options.draws = static_cast<int>(cli.getInteger("draws", 6, 1, 1000));
    options.seed = static_cast<uint64_t>(cli.getInteger("seed", 1, 0, INT32_MAX));
    options.ridge = cli.getNumber("ridge", 1e-3, 0, 1e6);
    options.filterSize = static_cast<int>(cli.getInteger("filter-size", options.filterSize, 0, 256));
    options.histogramStep = cli.getNumber("histogram-step", options.histogramStep, 1e-3, 1);
    options.smoothness = cli.getNumber("smoothness", options.smoothness, 0, 1e6);
    options.iterations = static_cast<int>(cli.getInteger("iterations", options.iterations, 0, 100000));
    options.tuning = cli.get("tuning");
    options.compare = cli.get("compare");
    return runFitAwb(options);
}

int calibrateCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp calibrate RECORDING (--board COLSxROWS | --charuco COLSxROWS --marker M) --square M\n"
                    "                           --out FILE [--ros LEFT,RIGHT]\n\n"
                    "Stereo calibration from a recording of a chessboard (made with `stereoisp record`, the board held\n"
                    "still at 15-30 poses that cover the image, both cameras seeing all of it). Finds the board's inner\n"
                    "corners in the demosaicked views, calibrates each camera and then the pair (OpenCV, k3 fixed),\n"
                    "drops views whose error is far above the rest, and writes an OpenCV stereo calibration file\n"
                    "(and the ROS camera_info pair). Prints the RMS reprojection error, each view's error and how\n"
                    "much of the image the corners covered.",
                    {{"board", "COLSxROWS", "inner corners of the chessboard, e.g. 9x6"},
                     {"charuco", "COLSxROWS", "or a ChArUco board: its squares, e.g. 10x7 (corners seen in part count)"},
                     {"marker", "METRES", "ChArUco: side of one marker"},
                     {"dictionary", "NAME", "ChArUco: marker dictionary (default DICT_5X5_100)"},
                     {"square", "METRES", "side of one square"},
                     {"out", "FILE", "OpenCV stereo calibration to write (.yaml or .xml)"},
                     {"ros", "LEFT,RIGHT", "also write the ROS camera_info pair"},
                     {"min-views", "N", "boards needed in both views (default 8)"},
                     {"dump", "DIR", "write every view with the corners found drawn, to see what was detected"}});
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    if (cli.positional().size() != 1) throw UsageError("calibrate needs exactly one RECORDING");
    CalibrateOptions options;
    options.recording = cli.positional()[0];
    auto boardSize = [&](const char* option, unsigned minimum) {
        unsigned cols = 0, rows = 0;
        if (!parseWxH(cli.get(option), cols, rows) || cols < minimum || rows < minimum)
            throw UsageError(std::string("--") + option + " must be COLSxROWS (at least " + std::to_string(minimum) + "x" +
                             std::to_string(minimum) + "), got '" + cli.get(option) + "'");
        return cv::Size(static_cast<int>(cols), static_cast<int>(rows));
    };
    if (cli.has("board") == cli.has("charuco")) throw UsageError("calibrate needs --board COLSxROWS or --charuco COLSxROWS");
    if (cli.has("board")) options.board = boardSize("board", 3);
    if (cli.has("charuco")) {
        options.charuco = boardSize("charuco", 3);
        options.markerM = cli.getNumber("marker", 0, 1e-4, 10);
        if (options.markerM <= 0) throw UsageError("--charuco needs --marker METRES");
        options.dictionary = cli.get("dictionary", options.dictionary);
        if (arucoDictionary(options.dictionary) < 0)
            throw UsageError("unknown --dictionary '" + options.dictionary + "' (e.g. DICT_5X5_100, DICT_6X6_250, DICT_4X4_50)");
    }
    options.squareM = cli.getNumber("square", 0, 1e-4, 10);
    if (options.squareM <= 0) throw UsageError("calibrate needs --square METRES");
    options.out = cli.get("out");
    if (options.out.empty()) throw UsageError("calibrate needs --out FILE");
    options.dump = cli.get("dump");
    options.ros = cli.get("ros");
    if (!options.ros.empty() && options.ros.find(',') == std::string::npos) throw UsageError("--ros needs LEFT,RIGHT");
    options.minViews = static_cast<int>(cli.getInteger("min-views", options.minViews, 3, 10000));
    const CalibrationReport report = calibrateRig(options);
    const StereoRig& rig = report.rig;
    std::printf("board found in %d of %d record(s); %zu used, %zu dropped as outliers", report.found, report.searched,
                report.views.size(), report.dropped.size());
    for (int d : report.dropped) std::printf(" %d", d);
    std::printf("\nRMS reprojection error %.3f px\nper view (record: px):", report.rms);
    for (std::size_t v = 0; v < report.views.size(); ++v) std::printf(" %d: %.3f", report.views[v], report.viewErrors[v]);
    std::printf("\nboard coverage of the image (6x4 cells): primary %.0f %%, secondary %.0f %%\n", 100 * report.coverage[0],
                100 * report.coverage[1]);
    std::printf("primary   fx %.2f fy %.2f cx %.2f cy %.2f  k1 %.4f k2 %.4f\n", rig.primary.K(0, 0), rig.primary.K(1, 1),
                rig.primary.K(0, 2), rig.primary.K(1, 2), rig.primary.distortion[0], rig.primary.distortion[1]);
    std::printf("secondary fx %.2f fy %.2f cx %.2f cy %.2f  k1 %.4f k2 %.4f\n", rig.secondary.K(0, 0),
                rig.secondary.K(1, 1), rig.secondary.K(0, 2), rig.secondary.K(1, 2), rig.secondary.distortion[0],
                rig.secondary.distortion[1]);
    std::printf("baseline %.5f m, rectified focal %.2f px\nwrote %s%s%s\n", cv::norm(*rig.T), rig.focal(),
                options.out.c_str(), options.ros.empty() ? "" : " and ", options.ros.c_str());
    if (report.coverage[0] < 0.5 || report.coverage[1] < 0.5)
        std::cerr << "stereoisp calibrate: the corners covered less than half of the image; distortion at the edges is "
                     "extrapolated (show the board near the corners too)\n";
    return 0;
}

std::vector<std::string> splitList(const std::string& text) {
    std::vector<std::string> items;
    std::stringstream in(text);
    std::string item;
    while (std::getline(in, item, ',')) if (!item.empty()) items.push_back(item);
    return items;
}

int evalCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp eval INPUT_DIR... --single WEIGHTS [--condition P10] [--json FILE] [--dump DIR] [--rows ...]\n"
                    "       stereoisp eval --images IMAGE_DIR... --single WEIGHTS [--condition clean]\n"
                    "       stereoisp eval --stereo-only INPUT_DIR... [--condition P10] [--matcher NAME]\n\n"
                    "Scores every row of PROTOCOL.md v1 section 2 (bilinear, classic, single, unwarped, stereo-gt,\n"
                    "stereo-est, same, oracle) on stereo folders in the public layouts, with gains over `single`,\n"
                    "efficiencies and the section 3 stereo metrics; --images runs section 4 on photo folders.",
                    {{"single", "WEIGHTS", "single-view DemosaicNet weights (for single, oracle and the fused stereo rows)"},
                     {"awb", "FILE", "linear conditions: the automatic white balance of the -awb rows (default: the shipped one)"},
                     {"stereo", "WEIGHTS", "Stereo DemosaicNet weights: adds the paper-* rows"},
                     {"learned-stereo", "WEIGHTS", "learned stereo restorer weights (stereo:...:fused): adds the learned-* rows"},
                     {"condition", "COND", "P10 (default), P100, G10, clean"},
                     {"cfa", "ORDER", "RGGB (default), BGGR, GRBG, GBRG"},
                     {"rows", "LIST", "comma-separated rows to run (default: all that apply)"},
                     {"json", "FILE", "write the machine-readable results (PROTOCOL format)"},
                     {"dump", "DIR", "write side-by-side crops: noisy bilinear, single, stereo-est, same, truth"},
                     {"split", "TEXT", "free text naming the split, copied into the JSON"},
                     {"images", "", "inputs are folders of photos (section 4 single-view benchmark)"},
                     {"max-disparity", "PX", "matcher range (default: 1.1 x largest GT disparity, multiple of 32)"},
                     {"matcher", "NAME", std::string("stereo matcher: ") + stereoMatcherNames() + " (default sgbm-raw)"},
                     {"stereo-only", "", "section 3 alone (stereo metrics, no network): e.g. on ETH3D"},
                     {"threads", "N", "threads (default 2)"},
                     {"device", "DEVICE", "cpu (default) or cuda"},
                     {"precision", "P", "learned restorers: fp32 (default), bf16 or auto"},
                     {"self-ensemble", "N", "learned restorers averaged over N transposed / flipped copies: 1 (default), 2, 4, 8"},
                     {"calibration", "FILE[,FILE]", "un-rectify every scene through this rig (see `stereoisp rig`) and score "
                                                    "the whole path in the primary's native geometry"},
                     {"crop", "WxH", "centre-crop every scene first (the rectified comparison for --calibration)"},
                     {"lens", "TUNING", "linear conditions: both views darkened and tinted by this tuning file's (or sensor's: imx219) lens "
                                        "shading (rpi.alsc) before the noise, the primary corrected as --lens-shading does"},
                     {"lens-secondary", "MODE", "with --lens: matched (default; the fused view brought to the primary's "
                                                "shading) or ignored (the comparison)"},
                     {"secondary-noise", "R", "linear conditions: the secondary camera's noise variance R times the "
                                              "primary's (shot and read alike; default 1)"},
                     {"secondary-noise-model", "MODE", "with --secondary-noise: known (default; the fusion weighs the "
                                                       "views by their noise) or ignored (fused as equals, the comparison)"},
                     {"fusion-tolerance", "T,F,L[,PT,PF,PL]", "the fusion's agreement tests in standard deviations: "
                                                              "measured, filled and low-pass (default: the network's own, as "
                                                              "stereoispd takes it: 3,1.5,2.5, the quality networks 2,1,2), "
                                                              "then optionally those of the four CFA planes pooled (4,2,2.5)"}});
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    EvalOptions options;
    if (cli.has("fusion-tolerance")) {
        const std::optional<FusionOptions> fusion = parseFusionTolerances(cli.get("fusion-tolerance"));
        if (!fusion)
            throw UsageError("--fusion-tolerance is three numbers above zero (measured, filled, low-pass), or six, got '" +
                             cli.get("fusion-tolerance") + "'");
        options.fusion = fusion;
    }
    options.calibration = cli.get("calibration");
    options.lens = cli.get("lens");
    const std::string lensSecondary = cli.get("lens-secondary", "matched");
    if (lensSecondary != "matched" && lensSecondary != "ignored")
        throw UsageError("--lens-secondary is matched or ignored, got '" + lensSecondary + "'");
    options.lensSecondaryMatched = lensSecondary == "matched";
    options.secondaryNoise = cli.getNumber("secondary-noise", 1, 0.01, 100);
    const std::string noiseModel = cli.get("secondary-noise-model", "known");
    if (noiseModel != "known" && noiseModel != "ignored")
        throw UsageError("--secondary-noise-model is known or ignored, got '" + noiseModel + "'");
    options.secondaryNoiseKnown = noiseModel == "known";
    if (cli.has("crop")) {
        unsigned w = 0, h = 0;
        if (!parseWxH(cli.get("crop"), w, h) || w < 16 || h < 16)
            throw UsageError("--crop must be WxH (at least 16x16), got '" + cli.get("crop") + "'");
        options.cropWidth = static_cast<int>(w);
        options.cropHeight = static_cast<int>(h);
    }
    options.matcher = cli.get("matcher", "sgbm-raw");
    try {
        makeStereoMatcher(options.matcher, {});
    } catch (const std::invalid_argument& e) {
        throw UsageError(e.what());
    }
    options.stereoOnly = cli.has("stereo-only");
    options.inputs = cli.positional();
    if (options.inputs.empty()) throw UsageError("eval needs at least one INPUT_DIR");
    options.imagesOnly = cli.has("images");
    options.singleWeights = cli.get("single");
    options.whiteBalanceModel = cli.get("awb");
    options.stereoWeights = cli.get("stereo");
    options.learnedStereoWeights = cli.get("learned-stereo");
    options.condition = cli.get("condition", "P10");
    options.cfa = cli.get("cfa", "RGGB");
    options.rows = splitList(cli.get("rows"));
    options.json = cli.get("json");
    options.dump = cli.get("dump");
    options.split = cli.get("split");
    options.maxDisparity = static_cast<float>(cli.getNumber("max-disparity", 0, 0, 4096));
    options.threads = static_cast<int>(cli.getInteger("threads", 2, 1, 256));
    options.device = cli.get("device", "cpu");
    options.precision = cli.get("precision", "fp32");
    options.selfEnsemble = static_cast<int>(cli.getInteger("self-ensemble", 1, 1, 8));
    if (!isSelfEnsembleSize(options.selfEnsemble))
        throw UsageError("--self-ensemble must be 1, 2, 4 or 8, not " + std::to_string(options.selfEnsemble));
    return runEvaluation(options);
}

int benchCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp bench [--sizes WxH,...] [--pipelines LIST] [--frames N] [--json FILE] [--plot FILE]\n\n"
                    "Runs the daemon's pipeline in this process, one run per pipeline and size on the same recording\n"
                    "(a scene synthesised at P10, a new noise draw per frame): fps as fast as it goes, capture-to-publish\n"
                    "latency p50/p99, per-stage p50, PSNR against the clean view; for the first size also paced like a\n"
                    "camera (--paced-fps, dropping the oldest); for the networks their multiply-adds and the GMAC/s\n"
                    "they reach against the machine's measured convolution peak. The first frames (warm-up) are not\n"
                    "counted. A pipeline is a restorer name, with @bf16 for reduced precision.",
                    {{"scene", "DIR", "stereo scene (default ../shared/data/stereo/flyingthings3d/frames_cleanpass/TEST/A/0000)"},
                     {"sizes", "LIST", "frame sizes (default 640x480,1242x374,1280x720; a smaller scene is scaled up)"},
                     {"pipelines", "LIST", "default fused-stereonet@fp32,fused-stereonet@bf16,fused-demosaicnet@bf16,fused-bilinear,demosaicnet,classic "
                                          "(fused-stereonet: the daemon's default)"},
                     {"frames", "N", "pairs per run (default 40)"},
                     {"paced-fps", "FPS", "input rate of the paced run, 0 = none (default 30)"},
                     {"json", "FILE", "write the figures as JSON"},
                     {"plot", "FILE", "write fps per pipeline and size as a PNG"}});
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    if (!cli.positional().empty()) throw UsageError("unexpected argument '" + cli.positional().front() + "'");
    BenchOptions options;
    options.scene = cli.get("scene", "../shared/data/stereo/flyingthings3d/frames_cleanpass/TEST/A/0000");
    options.sizes = splitList(cli.get("sizes", "640x480,1242x374,1280x720"));
    options.pipelines =
        splitList(cli.get("pipelines", "fused-stereonet@fp32,fused-stereonet@bf16,fused-demosaicnet@bf16,fused-bilinear,demosaicnet,classic"));
    options.frames = static_cast<int>(cli.getInteger("frames", 40, kBenchMinimumFrames, 100000));
    options.pacedFps = cli.getNumber("paced-fps", 30, 0, 1000);
    options.json = cli.get("json");
    options.plot = cli.get("plot");
    if (options.sizes.empty() || options.pipelines.empty()) throw UsageError("--sizes and --pipelines must not be empty");
    return runBench(options);
}

}  // namespace

int main(int argc, char** argv) {
    keepFreedFrameBuffers();
    if (argc >= 2 && std::string(argv[1]) == "--version") {
        std::cout << "stereoisp 0.2.0 (protocol v1, schema stereoisp.v1)\n";
        return 0;
    }
    if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h" || std::string(argv[1]) == "help") {
        std::cout << kUsage;
        return argc < 2 ? 2 : 0;
    }
    const std::map<std::string, int (*)(int, char**)> commands{
        {"synth", synthCommand}, {"sub", subCommand}, {"info", infoCommand}, {"noise", noiseCommand},
        {"shading", shadingCommand},
        {"train", trainCommand}, {"fit-awb", fitAwbCommand}, {"eval", evalCommand}, {"record", recordCommand}, {"import", importCommand}, {"bench", benchCommand},
        {"devices", devicesCommand}, {"ctl", ctlCommand}, {"view", viewCommand}, {"keygen", keygenCommand},
        {"rig", rigCommand}, {"calibrate", calibrateCommand}};
    const auto command = commands.find(argv[1]);
    if (command == commands.end()) {
        std::cerr << "stereoisp: unknown command '" << argv[1] << "' (synth, sub, view, ctl, keygen, info, noise, shading, record, import, devices, rig, calibrate, train, fit-awb, eval, bench; see --help)\n";
        return 2;
    }
    try {
        return command->second(argc, argv);
    } catch (const UsageError& e) {
        std::cerr << "stereoisp " << argv[1] << ": " << e.what() << " (see stereoisp " << argv[1] << " --help)\n";
        return 2;
    } catch (const DamagedRecording& e) {
        std::cerr << "stereoisp " << argv[1] << ": " << e.what() << "\n";
        return 1;
    } catch (const DamagedRawStill& e) {
        std::cerr << "stereoisp " << argv[1] << ": " << e.what() << "\n";
        return 1;
    } catch (const std::exception& e) {
        std::cerr << "stereoisp " << argv[1] << ": " << e.what() << "\n";
        return 2;
    }
}
