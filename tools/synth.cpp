#include "tools/synth.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <random>

#include "datasets/stereo_dataset.h"
#include "isp/calibration_file.h"
#include "isp/colour_tuning.h"
#include "isp/lens_shading.h"
#include "isp/mosaic.h"
#include "offline/metrics.h"
#include "offline/synthesis.h"
#include "proto/image_message.h"
#include "replay/recording.h"

namespace stereoisp {

std::size_t synthesiseRecording(const SynthOptions& options, bool progress) {
    const std::vector<StereoSceneFiles> files = findStereoScenes(options.input);
    if (progress) std::cerr << "found " << files.size() << " scene(s) in " << options.input << "\n";
    std::vector<StereoScene> scenes;
    int width = INT32_MAX, height = INT32_MAX;
    float maxDisparity = 0;
    for (const auto& file : files) {
        scenes.push_back(loadStereoScene(file));
        width = std::min(width, scenes.back().left.cols);
        height = std::min(height, scenes.back().left.rows);
        for (auto it = scenes.back().disparity.begin<float>(); it != scenes.back().disparity.end<float>(); ++it)
            if (std::isfinite(*it)) maxDisparity = std::max(maxDisparity, *it);
    }
    if (options.cropWidth) {
        if (static_cast<int>(options.cropWidth) > width || static_cast<int>(options.cropHeight) > height)
            throw std::runtime_error("--crop " + std::to_string(options.cropWidth) + "x" +
                                     std::to_string(options.cropHeight) + " is larger than the smallest scene (" +
                                     std::to_string(width) + "x" + std::to_string(height) + ")");
        width = static_cast<int>(options.cropWidth);
        height = static_cast<int>(options.cropHeight);
    }
    width &= ~1;
    height &= ~1;
    std::optional<StereoRig> rig;
    if (!options.calibration.empty()) {
        rig = readCalibration(options.calibration);
        width = rig->imageSize.width;
        height = rig->imageSize.height;
        if (width % 2 || height % 2) throw std::runtime_error(options.calibration + ": the sensor size must be even");
    }

    const BayerFormat format(options.cfa, options.bitDepth);
    const unsigned white = (1u << options.bitDepth) - 1;
    v1::RecordingHeader header;
    header.set_width(static_cast<uint32_t>(width));
    header.set_height(static_cast<uint32_t>(height));
    header.set_cfa(BayerFormat::orderName(options.cfa));
    header.set_bit_depth(options.bitDepth);
    header.set_packing("none");
    header.set_black_level(options.blackLevel);
    header.set_white_level(white);
    header.mutable_calibration()->set_max_disparity(std::ceil(maxDisparity * 1.1f));
    if (rig) *header.mutable_calibration()->mutable_rig() = rigToMessage(*rig);
    const std::string conditionName = options.linear ? options.linear->name : options.condition.name();
    header.set_condition(conditionName);
    std::optional<LinearRawMetadata> metadata;
    if (options.linear) {
        std::mt19937_64 cameraRng(options.seed);
        metadata = drawLinearRawMetadata(cameraRng);
        *header.mutable_colour() = colourToMessage({metadata->whiteBalance, metadata->cameraToSrgb, false});
    }
    // Both cameras through one module's lens (its table at the light libcamera starts from),
    // which the header carries for the replay to correct, as a rig's shading file would be.
    cv::Mat lensGains;
    if (!options.lens.empty()) {
        if (!options.linear) throw std::runtime_error("--lens shades a sensor's linear raw: give a linear --condition (LP10, LP100, ...)");
        const LensShading table = lensOfTuning(options.lens).at(kUnknownLightKelvin, cv::Size(width, height));
        lensGains = lensShadingMosaicGains(table, format);
        *header.mutable_primary_lens_shading() = lensShadingToMessage(table);
        *header.mutable_secondary_lens_shading() = lensShadingToMessage(table);
    }
    if (options.secondaryNoise != 1 && !options.linear)
        throw std::runtime_error("--secondary-noise models a sensor's linear raw: give a linear --condition (LP10, LP100, ...)");
    char secondaryNote[96] = "";
    if (options.secondaryNoise != 1)
        std::snprintf(secondaryNote, sizeof secondaryNote, ", the secondary at %.3gx the primary's noise variance",
                      options.secondaryNoise);
    header.set_seed(options.seed);
    header.set_provenance("stereoisp synth from " + options.input + " (" + std::to_string(files.size()) +
                          " scenes, " + (rig ? "un-rectified through " + options.calibration + " to "
                                            : std::string("centre-cropped to ")) +
                          std::to_string(width) + "x" + std::to_string(height) +
                          (options.linear ? ", PROTOCOL v1.1 section 6, condition " : ", PROTOCOL v1 section 1, condition ") +
                          conditionName + (options.lens.empty() ? "" : ", through the lens of " + options.lens) +
                          secondaryNote +
                          ")");
    header.set_created_by("stereoisp synth 0.1.0");
    const auto now = std::chrono::system_clock::now().time_since_epoch();
    const int64_t wallStart = std::chrono::duration_cast<std::chrono::nanoseconds>(now).count();
    header.set_created_wall_ns(wallStart);

    std::unique_ptr<RecordingWriter> writer;
    const int64_t periodNs = static_cast<int64_t>(1e9 / options.fps);
    std::size_t index = 0;
    for (std::size_t s = 0; s < scenes.size(); ++s) {
        const StereoScene& scene = scenes[s];
        // A centred crop keeps disparities valid: both views lose the same columns.
        const cv::Rect crop((scene.left.cols - width) / 2, (scene.left.rows - height) / 2, width, height);
        cv::Mat left, right, disparity;
        if (rig) {
            // As the rig's native cameras would have seen the scene.
            UnrectifiedPair native;
            try {
                native = unrectifyPair(scene.left, scene.right, scene.disparity, *rig);
            } catch (const std::invalid_argument& e) {
                throw std::runtime_error(scene.name + ": " + e.what());
            }
            if (native.outsideShare > 0 && progress)
                std::cerr << scene.name << ": " << 100 * native.outsideShare
                          << " % of the primary's pixels see beyond the data (black, no truth)\n";
            left = native.left, right = native.right, disparity = native.disparity;
        } else {
            left = scene.left(crop), right = scene.right(crop), disparity = scene.disparity(crop).clone();
        }
        for (unsigned r = 0; r < options.repeat; ++r, ++index) {
            std::mt19937_64 rng(options.seed + index);
            NoisyRawPair raw;
            if (metadata) {
                raw.primary = mosaicFromRgb(unprocessToLinear(cropToEven(left), *metadata), format);
                raw.secondary = mosaicFromRgb(unprocessToLinear(cropToEven(right), *metadata), format);
                raw.noise = linearNoiseFor(*options.linear, raw.primary, rng);
                shadeThroughLens(raw.primary, raw.secondary, lensGains);
                addNoise(raw.primary, raw.noise, rng);
                addNoise(raw.secondary, {options.secondaryNoise * raw.noise.a, options.secondaryNoise * raw.noise.b}, rng);
            } else {
                raw = synthesiseRawPair(left, right, format, options.condition, rng);
            }
            if (!writer) {
                header.mutable_noise()->set_a(raw.noise.a);
                header.mutable_noise()->set_b(raw.noise.b);
                // The pairs' own noise is the primary's; the secondary's follows it in this ratio.
                if (options.secondaryNoise != 1) {
                    header.mutable_secondary_noise()->set_a(options.secondaryNoise * raw.noise.a);
                    header.mutable_secondary_noise()->set_b(options.secondaryNoise * raw.noise.b);
                }
                writer = std::make_unique<RecordingWriter>(options.output, header);
            }
            v1::RawPairRecord record;
            record.set_index(index);
            record.set_scene(scene.name);
            const int64_t t = static_cast<int64_t>(index) * periodNs;
            for (auto* time : {record.mutable_primary_time(), record.mutable_secondary_time()}) {
                time->set_monotonic_ns(t);
                time->set_wall_ns(wallStart + t);
            }
            record.mutable_noise()->set_a(raw.noise.a);
            record.mutable_noise()->set_b(raw.noise.b);
            auto toBytes = [&](const cv::Mat& mosaic) {
                const auto bytes = packSamples(quantiseMosaic(mosaic, options.blackLevel, white, options.bitDepth),
                                               static_cast<unsigned>(mosaic.cols), static_cast<unsigned>(mosaic.rows), format);
                return std::string(bytes.begin(), bytes.end());
            };
            record.set_primary(toBytes(raw.primary));
            record.set_secondary(toBytes(raw.secondary));
            if (options.truth) {
                encodeImage(toRgb8(cv::Mat(left.clone())), *record.mutable_truth()->mutable_primary_rgb());
                encodeImage(disparity, *record.mutable_truth()->mutable_disparity());
            }
            writer->append(record);
            if (progress) std::cerr << "\r" << index + 1 << "/" << scenes.size() * options.repeat << " " << scene.name << std::flush;
        }
    }
    if (progress) std::cerr << "\n";
    return index;
}

}  // namespace stereoisp
