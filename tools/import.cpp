#include "tools/import.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>

#include "common/cli.h"
#include "isp/mosaic.h"
#include "isp/noise.h"
#include "replay/raw_still.h"
#include "replay/recorder.h"

namespace stereoisp {
namespace {

struct StillPair {
    std::string primary, secondary;
};

std::vector<StillPair> pairsFromList(const std::string& list) {
    std::ifstream in(list);
    if (!in) throw UsageError("--list " + list + " cannot be read");
    std::vector<StillPair> pairs;
    std::string line;
    for (int number = 1; std::getline(in, line); ++number) {
        if (line.empty() || line[0] == '#') continue;
        std::istringstream fields(line);
        StillPair pair;
        std::string extra;
        if (!(fields >> pair.primary >> pair.secondary) || (fields >> extra))
            throw UsageError(list + " line " + std::to_string(number) + ": expected 'PRIMARY SECONDARY'");
        pairs.push_back(pair);
    }
    return pairs;
}

// Both stills of every pair must come from one kind of sensor: one header describes them all.
void checkSameSensor(const RawStill& reference, const std::string& referenceName, const RawStill& other,
                     const std::string& otherName) {
    auto differs = [&](const std::string& what, const std::string& a, const std::string& b) {
        throw std::runtime_error(otherName + " has " + what + " " + b + " but " + referenceName + " has " + a +
                                 "; every still of an import must come from the same kind of sensor and settings");
    };
    if (other.width != reference.width || other.height != reference.height)
        differs("size", std::to_string(reference.width) + "x" + std::to_string(reference.height),
                std::to_string(other.width) + "x" + std::to_string(other.height));
    if (other.format.order() != reference.format.order())
        differs("CFA", BayerFormat::orderName(reference.format.order()), BayerFormat::orderName(other.format.order()));
    // Phones measure the black level on each shot's optical black: a few codes apart between
    // shots is one sensor (rebased by rebaseBlackLevel), more is another setting.
    const unsigned range = reference.whiteLevel - reference.blackLevel;
    const unsigned apart = other.blackLevel > reference.blackLevel ? other.blackLevel - reference.blackLevel
                                                                   : reference.blackLevel - other.blackLevel;
    if (other.whiteLevel != reference.whiteLevel || apart > std::max(4u, range / 50))
        differs("levels", std::to_string(reference.blackLevel) + ".." + std::to_string(reference.whiteLevel),
                std::to_string(other.blackLevel) + ".." + std::to_string(other.whiteLevel));
}

// Brings a still's samples to the recording's black level (one for all its frames).
void rebaseBlackLevel(RawStill& still, unsigned blackLevel, const std::string& name) {
    if (still.blackLevel == blackLevel) return;
    std::printf("%s: black level %u brought to the recording's %u\n", name.c_str(), still.blackLevel, blackLevel);
    const int shift = static_cast<int>(blackLevel) - static_cast<int>(still.blackLevel);
    for (uint16_t& sample : still.samples)
        sample = static_cast<uint16_t>(std::clamp(static_cast<int>(sample) + shift, 0, static_cast<int>(still.whiteLevel)));
    still.blackLevel = blackLevel;
}

// Two noise models that differ by no more than rounding.
bool sameNoise(const NoiseParams& x, const NoiseParams& y) {
    auto close = [](double p, double q) { return std::abs(p - q) <= 1e-9 * std::max(std::abs(p), std::abs(q)); };
    return close(x.a, y.a) && close(x.b, y.b);
}

RawFrame frameOf(RawStill&& still, int64_t timeNs) {
    RawFrame frame;
    frame.samples = std::move(still.samples);
    frame.captured.monotonicNs = timeNs;
    frame.controls.exposureUs = still.exposureUs;
    return frame;
}

}  // namespace

int importCommand(int argc, char** argv) {
    CommandLine cli("usage: stereoisp import PRIMARY SECONDARY [PRIMARY SECONDARY ...] --out FILE\n"
                    "       stereoisp import --list PAIRS.txt --out FILE\n\n"
                    "Imports raw stills of a two-camera rig (DNG from rpicam-still --raw, phones and cameras, or\n"
                    "any raw format LibRaw reads) into a recording that stereoispd replays as linear raw: black and\n"
                    "white levels, CFA order, as-shot white balance, the colour matrix (a DNG's two calibrations\n"
                    "as a tuning that follows the light) and a DNG's lens shading\n"
                    "(GainMap opcodes) come from the files; the noise model from --noise-a/--noise-b, else the files'\n"
                    "NoiseProfile (each camera's, each pair's), else estimated from the first primary. Pairs\n"
                    "are given in order (primary first) or one 'PRIMARY SECONDARY' line each in --list.",
                    {{"out", "FILE", "recording to write (.sisp)"},
                     {"list", "FILE", "pairs, one 'PRIMARY SECONDARY' per line (# comments)"},
                     {"noise-a", "A", "noise model variance = a*x + b of the normalised signal (with --noise-b)"},
                     {"noise-b", "B", "see --noise-a"},
                     {"max-disparity", "PX", "disparity search-range hint for the matcher (default: none)"},
                     {"rate", "FPS", "frame rate the timestamps are spaced at (default 1)"}});
    if (!cli.parseOrShowHelp(argc, argv, 2, std::cout)) return 0;
    const std::string out = cli.get("out");
    if (out.empty()) throw UsageError("import needs --out FILE");
    std::vector<StillPair> pairs;
    if (cli.has("list")) {
        if (!cli.positional().empty()) throw UsageError("give the stills as arguments or in --list, not both");
        pairs = pairsFromList(cli.get("list"));
    } else {
        const auto& files = cli.positional();
        if (files.size() % 2) throw UsageError("stills come in pairs (primary, secondary); " + std::to_string(files.size()) +
                                               " given");
        for (std::size_t i = 0; i < files.size(); i += 2) pairs.push_back({files[i], files[i + 1]});
    }
    if (pairs.empty()) throw UsageError("import needs at least one pair of stills");
    if (cli.has("noise-a") != cli.has("noise-b")) throw UsageError("give --noise-a and --noise-b together");
    const double rate = cli.getNumber("rate", 1, 1e-3, 1e4);

    // Everything is read and checked before the recording is created: a bad still leaves no
    // half-written file behind.
    std::vector<std::pair<RawStill, RawStill>> stills;
    for (const auto& pair : pairs) {
        RawStill primary = readRawStill(pair.primary), secondary = readRawStill(pair.secondary);
        checkSameSensor(primary, pair.primary, secondary, pair.secondary);
        if (!stills.empty()) checkSameSensor(stills.front().first, pairs.front().primary, primary, pair.primary);
        stills.emplace_back(std::move(primary), std::move(secondary));
    }
    for (std::size_t i = 0; i < stills.size(); ++i) {
        rebaseBlackLevel(stills[i].first, stills.front().first.blackLevel, pairs[i].primary);
        rebaseBlackLevel(stills[i].second, stills.front().first.blackLevel, pairs[i].secondary);
    }
    const RawStill& first = stills.front().first;
    SensorInfo sensor;
    sensor.width = first.width;
    sensor.height = first.height;
    sensor.format = first.format;
    sensor.blackLevel = first.blackLevel;
    sensor.whiteLevel = first.whiteLevel;
    sensor.maxDisparity = static_cast<float>(cli.getNumber("max-disparity", 0, 0, 1024));
    sensor.colour = first.colour;
    const RawStill& firstSecondary = stills.front().second;
    // A phone's or camera's NoiseProfile gives the noise of each shot's gain: each pair keeps its
    // own, and a secondary whose profile differs gets its own model (followed in the primary's
    // ratio pair by pair, isp/raw_pair.h).
    const bool profiled = !cli.has("noise-a") && std::all_of(stills.begin(), stills.end(), [](const auto& pair) {
        return pair.first.noiseProfile && pair.second.noiseProfile;
    });
    const std::array<std::pair<const RawStill*, const std::string*>, 2> firstPair{
        std::pair{&first, &pairs.front().primary}, std::pair{&firstSecondary, &pairs.front().secondary}};
    for (const auto& [still, file] : firstPair)
        if (!still->noiseNote.empty()) std::printf("noise: none taken from %s: %s\n", file->c_str(), still->noiseNote.c_str());
    if (cli.has("noise-a")) {
        sensor.noise = {cli.getNumber("noise-a", 0, 0, 1), cli.getNumber("noise-b", 0, 0, 1)};
    } else if (profiled) {
        sensor.noise = *first.noiseProfile;
        const NoiseParams& secondary = *firstSecondary.noiseProfile;
        if (!sameNoise(secondary, sensor.noise)) sensor.secondaryNoise = secondary;
        std::printf("noise from the files' NoiseProfile: a=%.4g b=%.4g%s\n", sensor.noise.a, sensor.noise.b,
                    sensor.secondaryNoise ? " (primary); the secondary's differs" : " (both cameras)");
        if (sensor.secondaryNoise)
            std::printf("noise of the secondary: a=%.4g b=%.4g\n", sensor.secondaryNoise->a, sensor.secondaryNoise->b);
    } else {
        const NoiseFit fit = estimateNoiseFromGreens(
            normaliseSamples(first.samples, first.width, first.height, first.blackLevel, first.whiteLevel), first.format);
        if (fit.bins == 0) throw std::runtime_error(pairs.front().primary + ": too little unclipped signal to estimate the "
                                                    "noise; give --noise-a and --noise-b");
        sensor.noise = fit.params;
        std::printf("noise estimated from %s: a=%.4g b=%.4g (%d brightness levels)\n", pairs.front().primary.c_str(),
                    fit.params.a, fit.params.b, fit.bins);
    }
    // The lenses' shading as the files state it (GainMaps), from the first pair: one rig.
    sensor.lensShading = first.lensShading;
    sensor.secondaryLensShading = firstSecondary.lensShading;
    for (const auto& [still, file] : firstPair) {
        if (still->lensShading)
            std::printf("lens shading: %d GainMap(s) in %s, kept as a %dx%d table (stereoispd applies the primary's)\n",
                        still->gainMaps, file->c_str(), still->lensShading->grid().width, still->lensShading->grid().height);
        else if (!still->lensShadingNote.empty())
            std::printf("lens shading: none kept from %s: %s\n", file->c_str(), still->lensShadingNote.c_str());
    }
    // Two calibrations (a phone's ColorMatrix1 / 2): the matrix follows the light, from the
    // as-shot white balance here and from each frame's (or the estimated) white balance in replay.
    if (first.calibrations.size() >= 2) {
        try {
            sensor.colourTuning = tuningFromCalibrations(first.calibrations, pairs.front().primary);
        } catch (const TuningError& e) {
            throw std::runtime_error(std::string(e.what()) + " (a DNG's ColorMatrix1 / 2, ForwardMatrix1 / 2)");
        }
        const double kelvin = sensor.colourTuning->colourTemperatureOf(first.colour.whiteBalance);
        sensor.colour->cameraToSrgb = sensor.colourTuning->matrixAt(kelvin);
        const bool forward = std::all_of(first.calibrations.begin(), first.calibrations.end(),
                                         [](const IlluminantCalibration& c) { return c.forwardMatrix.has_value(); });
        std::printf("colour: calibrated under %.0f K and %.0f K%s; the as-shot light is %.0f K, the matrix follows the light\n",
                    sensor.colourTuning->matrices.front().kelvin, sensor.colourTuning->matrices.back().kelvin,
                    forward ? " (forward matrices)" : "", kelvin);
    } else if (first.calibrations.size() == 1 && first.calibrations.front().forwardMatrix) {
        // LibRaw renders from ColorMatrix alone; the file's ForwardMatrix is the better fit.
        try {
            sensor.colour->cameraToSrgb = colourOfCalibration(first.calibrations.front(), pairs.front().primary).cameraToSrgb;
        } catch (const TuningError& e) {
            throw std::runtime_error(std::string(e.what()) + " (a DNG's ForwardMatrix1)");
        }
        std::printf("colour: the matrix from the file's forward matrix (calibrated under %.0f K)\n",
                    first.calibrations.front().kelvin);
    } else if (!first.calibrationNote.empty()) {
        std::printf("colour: %s\n", first.calibrationNote.c_str());
    }
    std::printf("%s, %ux%u %s, %u bits, black %u, white %u, white balance %.3f %.3f %.3f%s\n", first.camera.c_str(),
                first.width, first.height, BayerFormat::orderName(first.format.order()).c_str(), first.format.bitDepth(),
                first.blackLevel, first.whiteLevel, first.colour.whiteBalance[0], first.colour.whiteBalance[1],
                first.colour.whiteBalance[2], first.hasColourMatrix ? "" : ", no colour matrix in the file (identity)");

    RecorderOptions options;
    options.path = out;
    options.provenance = "stereoisp import of " + std::to_string(pairs.size()) + " raw still pair(s), " + first.camera +
                         ", first " + pairs.front().primary;
    {
        PairRecorder recorder(sensor, options);  // closes the file when it goes out of scope
        const auto period = static_cast<int64_t>(1e9 / rate);
        for (std::size_t i = 0; i < stills.size(); ++i) {
            RawPair pair;
            pair.sequence = i;
            const int64_t time = static_cast<int64_t>(i) * period;
            if (profiled) {
                // This shot's gain; the secondary's own where the header's ratio does not give it.
                const NoiseParams &primary = *stills[i].first.noiseProfile, &secondary = *stills[i].second.noiseProfile;
                if (!sameNoise(primary, sensor.noise)) pair.noise = primary;
                if (!sameNoise(secondary, secondaryNoiseOf(sensor, pair).value_or(primary))) pair.secondaryNoise = secondary;
            }
            pair.primary = frameOf(std::move(stills[i].first), time);
            pair.secondary = frameOf(std::move(stills[i].second), time);
            pair.scene = pairs[i].primary;
            recorder.append(pair);
        }
    }
    std::printf("wrote %s: %zu pair(s)\n", out.c_str(), pairs.size());
    return 0;
}

}  // namespace stereoisp
