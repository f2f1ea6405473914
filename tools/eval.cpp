#include "tools/eval.h"

#include <unistd.h>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <numeric>
#include <optional>
#include <random>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "daemon/config.h"
#include "datasets/stereo_dataset.h"
#include "isp/calibration_file.h"
#include "isp/classic.h"
#include "isp/colour.h"
#include "isp/colour_tuning.h"
#include "isp/demosaic.h"
#include "isp/lens_shading.h"
#include "isp/rectification.h"
#include "isp/self_ensemble.h"
#include "isp/white_balance.h"
#include "learned/learned_restorer.h"
#include "offline/metrics.h"
#include "offline/synthesis.h"

namespace fs = std::filesystem;

namespace stereoisp {
namespace {

// The rows of PROTOCOL section 2 in its order; "paper-*" rows run the paper's Stereo
// DemosaicNet when --stereo weights are given, "learned-*" rows the learned stereo restorer
// (fused-stereonet) when --learned-stereo weights are.
const std::vector<std::string> kRowOrder{"bilinear",  "classic", "single",       "unwarped",    "stereo-gt",
                                         "stereo-est", "same",    "same-visible", "oracle",      "paper-unwarped", "paper-stereo-gt",
                                         "paper-stereo-est", "paper-same", "learned-stereo-gt", "learned-stereo-est"};
const std::vector<std::string> kStereoRows{"unwarped", "stereo-gt", "stereo-est", "same", "same-visible", "paper-unwarped",
                                           "paper-stereo-gt", "paper-stereo-est", "paper-same", "stereo-est-awb",
                                           "learned-stereo-gt", "learned-stereo-est", "learned-stereo-est-awb"};
// PROTOCOL section 6 (linear raw): its rows in order.
const std::vector<std::string> kLinearRows{"bilinear",   "single",         "stereo-gt",         "stereo-est",
                                           "same",       "oracle",         "single-awb",        "stereo-est-awb",
                                           "learned-stereo-gt", "learned-stereo-est", "learned-stereo-est-awb"};

// One image under a linear condition: every row re-draws metadata, then noise, from the
// image's seed, so they all see the same camera.
struct LinearDraw {
    LinearRawMetadata metadata;
    NoisyRawPair raw;  // linear, not white balanced; raw.noise the primary's
    NoiseParams secondaryNoise;
};

// `lensGains` (mosaic gains, optional): both views seen through that lens (shadeThroughLens).
// `secondaryNoise`: the secondary's variance that many times the primary's.
LinearDraw drawLinear(const cv::Mat& left, const cv::Mat& right, const BayerFormat& format, const LinearCondition& condition,
                      uint64_t seed, bool doubled, const cv::Mat& lensGains = {}, double secondaryNoise = 1) {
    std::mt19937_64 rng(seed);
    LinearDraw draw;
    draw.metadata = drawLinearRawMetadata(rng);
    draw.raw.primary = mosaicFromRgb(unprocessToLinear(left, draw.metadata), format);
    draw.raw.secondary = mosaicFromRgb(unprocessToLinear(right, draw.metadata), format);
    NoiseParams noise = linearNoiseFor(condition, draw.raw.primary, rng);
    if (doubled) noise = {noise.a / 2, noise.b / 2};  // twice the photons: the oracle
    draw.raw.noise = noise;
    draw.secondaryNoise = {secondaryNoise * noise.a, secondaryNoise * noise.b};
    shadeThroughLens(draw.raw.primary, draw.raw.secondary, lensGains);
    addNoise(draw.raw.primary, noise, rng);
    addNoise(draw.raw.secondary, draw.secondaryNoise, rng);
    return draw;
}

struct Score {
    double psnr = 0, ssim = 0;
};

struct ImageResult {
    std::string name;
    std::map<std::string, Score> rows;
    // Section 3 on the matcher's measured pixels, and with its filled holes counted too.
    std::optional<StereoScores> raw, rgb, rawFilled, rgbFilled;
};

struct Scene {
    std::string name;
    cv::Mat left, right, disparity;  // disparity empty for photos; native geometry with a rig
    // With a rig: the dataset's rectified pair and disparity, cropped to the rig's canvas.
    cv::Mat rectifiedLeft, rectifiedRight, rectifiedDisparity;
};

cv::Mat centreCrop(const cv::Mat& image, int width, int height, const std::string& name) {
    if (width <= 0) return image;
    if (image.cols < width || image.rows < height)
        throw std::runtime_error(name + ": " + std::to_string(image.cols) + "x" + std::to_string(image.rows) +
                                 " is smaller than --crop " + std::to_string(width) + "x" + std::to_string(height));
    return image(cv::Rect((image.cols - width) / 2, (image.rows - height) / 2, width, height)).clone();
}

std::vector<Scene> loadInputs(const EvalOptions& options, const std::optional<StereoRig>& rig) {
    std::vector<Scene> scenes;
    for (const auto& input : options.inputs) {
        if (options.imagesOnly) {
            std::vector<fs::path> files;
            if (!fs::is_directory(input)) throw std::runtime_error("image folder not found: " + input);
            for (const auto& entry : fs::directory_iterator(input)) {
                const auto ext = entry.path().extension().string();
                if (ext == ".png" || ext == ".tif" || ext == ".bmp" || ext == ".jpg") files.push_back(entry.path());
            }
            if (files.empty()) throw std::runtime_error("no images in " + input);
            std::sort(files.begin(), files.end(), [](const fs::path& a, const fs::path& b) {
                // kodim01..24 and 1..18.tif: numeric order where the names are numbers.
                const std::string sa = a.stem().string(), sb = b.stem().string();
                return sa.size() != sb.size() ? sa.size() < sb.size() : sa < sb;
            });
            std::cerr << "found " << files.size() << " image(s) in " << input << "\n";
            for (const auto& file : files) {
                Scene photo;
                photo.name = file.stem().string();
                photo.left = cropToEven(readRgbImage(file));
                scenes.push_back(std::move(photo));
            }
            continue;
        }
        const auto files = findStereoScenes(input);
        std::cerr << "found " << files.size() << " scene(s) in " << input << "\n";
        // Names say where a scene came from: "middlebury2014q/ArtL", "middlebury2003/cones".
        const fs::path folder = fs::path(input).lexically_normal();
        const fs::path base = folder.filename().empty() ? folder.parent_path() : folder;
        const bool inputIsScene = files.size() == 1 && files[0].name == base.filename().string();
        const std::string prefix = (inputIsScene ? base.parent_path() : base).filename().string();
        for (const auto& file : files) {
            StereoScene scene = loadStereoScene(file);
            const std::string name = prefix + "/" + scene.name;
            auto crop = [&](const cv::Mat& m) {
                return cropToEven(centreCrop(m, options.cropWidth, options.cropHeight, name)).clone();
            };
            if (!rig) {
                scenes.push_back({name, crop(scene.left), crop(scene.right), crop(scene.disparity), {}, {}, {}});
                continue;
            }
            try {
                UnrectifiedPair native = unrectifyPair(scene.left, scene.right, scene.disparity, *rig);
                scenes.push_back({name, native.left, native.right, native.disparity, native.rectifiedLeft,
                                  native.rectifiedRight, native.rectifiedDisparity});
            } catch (const std::invalid_argument& e) {
                throw std::runtime_error(name + ": " + e.what());
            }
        }
    }
    return scenes;
}

float searchRange(const cv::Mat& disparity, float requested) {
    if (requested > 0) return requested;
    double maxValue = 0;
    for (auto it = disparity.begin<float>(); it != disparity.end<float>(); ++it)
        if (std::isfinite(*it)) maxValue = std::max(maxValue, static_cast<double>(*it));
    return static_cast<float>(std::ceil(maxValue * 1.1 / 32.0) * 32.0);
}

cv::Mat sideBySide(const std::vector<cv::Mat>& images, int size) {
    std::vector<cv::Mat> crops;
    for (const auto& image : images) {
        const int w = std::min(size, image.cols), h = std::min(size, image.rows);
        cv::Mat crop = (image.type() == CV_8UC3 ? image : toRgb8(image))(
            cv::Rect((image.cols - w) / 2, (image.rows - h) / 2, w, h));
        cv::Mat bgr;
        cv::cvtColor(crop, bgr, cv::COLOR_RGB2BGR);
        crops.push_back(bgr);
    }
    cv::Mat out;
    cv::hconcat(crops, out);
    return out;
}

std::string jsonNumber(double value) {
    if (!std::isfinite(value)) return "null";
    char text[32];
    std::snprintf(text, sizeof text, "%.4f", value);
    return text;
}

// `text` as the inside of a JSON string.
std::string jsonEscaped(const std::string& text) {
    std::string out;
    for (char c : text) {
        if (c == '"' || c == '\\') out += '\\';
        out += c;
    }
    return out;
}

// The fusion before the network in `weights`: the one asked for, else the network's own.
FusionOptions fusionFor(const EvalOptions& options, const std::string& weights) {
    return options.fusion ? *options.fusion : networkFusionOptions(weights);
}
// A learned restorer as the options ask for it: alone, or in a geometric self-ensemble.
std::unique_ptr<Restorer> learnedRestorer(const EvalOptions& options, LearnedKind kind, const std::string& weights) {
    return makeSelfEnsembleRestorer(
        makeLearnedRestorer(kind, weights, options.device, options.threads, fusionFor(options, weights), options.precision),
        options.selfEnsemble);
}
std::string restorerNote(const EvalOptions& options) {
    std::string note = options.selfEnsemble > 1 ? ", learned restorers self-ensembled x" + std::to_string(options.selfEnsemble) : "";
    const FusionOptions fusion = fusionFor(options, options.singleWeights);
    if (fusionTolerancesText(fusion) != fusionTolerancesText(FusionOptions{}))
        note += ", fusion tolerances " + fusionTolerancesText(fusion) + (options.fusion ? "" : " (the network's own)");
    return note;
}

}  // namespace

// PROTOCOL section 6: linear raw by unprocessing, restored and processed back to sRGB.
// The sRGB-mosaic networks run on the white-balanced mosaic gamma-encoded, where they were
// trained, with the noise carried through the gamma (isp/colour.h); matching runs on the
// linear mosaic, as in the daemon.
int runLinearEvaluation(const EvalOptions& options, const LinearCondition& condition) {
    const auto order = BayerFormat::orderFromString(options.cfa);
    if (!order) throw std::runtime_error("unknown CFA '" + options.cfa + "'");
    const BayerFormat format(*order, 16);
    if (options.imagesOnly || options.stereoOnly || !options.calibration.empty())
        throw std::runtime_error("linear conditions take stereo folders (no --images, --stereo-only, --calibration)");
    const std::vector<Scene> scenes = loadInputs(options, std::nullopt);
    std::vector<std::string> rows = options.rows;
    if (rows.empty())
        for (const auto& row : kLinearRows)
            if (row.rfind("learned-", 0) != 0 || !options.learnedStereoWeights.empty()) rows.push_back(row);
    for (const auto& row : rows) {
        if (std::find(kLinearRows.begin(), kLinearRows.end(), row) == kLinearRows.end())
            throw std::runtime_error("row '" + row + "' is not one of section 6's");
        if (row.rfind("learned-", 0) == 0 && options.learnedStereoWeights.empty())
            throw std::runtime_error("row '" + row + "' needs --learned-stereo WEIGHTS");
    }
    auto wants = [&](const std::string& row) { return std::find(rows.begin(), rows.end(), row) != rows.end(); };
    const bool needsNetwork = std::any_of(rows.begin(), rows.end(), [](const std::string& r) { return r != "bilinear"; });
    if (needsNetwork && options.singleWeights.empty()) throw std::runtime_error("rows need --single WEIGHTS");
    std::unique_ptr<Restorer> single;
    if (needsNetwork) single = learnedRestorer(options, LearnedKind::Single, options.singleWeights);
    // The learned stereo restorer of the linear domain (fused-stereonet), given both views.
    std::unique_ptr<Restorer> learned;
    if (!options.learnedStereoWeights.empty()) {
        learned = learnedRestorer(options, LearnedKind::FusedStereo, options.learnedStereoWeights);
        if (learned->domain() != Restorer::Domain::LinearRaw)
            throw std::runtime_error(options.learnedStereoWeights + " is trained on sRGB mosaics; linear conditions "
                                     "need a linear-raw fused stereo network (stereo:...:fused:linear)");
    }
    const std::string lensNote =
        options.lens.empty() ? ""
                             : ", both views through the lens of " + options.lens +
                                   (options.lensSecondaryMatched ? ", the secondary brought to the primary's shading"
                                                                 : ", the secondary's shading left as it is");
    char noiseNote[160] = "";
    if (options.secondaryNoise != 1)
        std::snprintf(noiseNote, sizeof noiseNote, ", the secondary's noise variance %.3gx the primary's (%s)",
                      options.secondaryNoise, options.secondaryNoiseKnown ? "known to the fusion" : "fused as equals");
    std::printf("protocol v1.1, condition %s, CFA %s, %zu image(s)%s%s%s%s%s\n", condition.name.c_str(), options.cfa.c_str(),
                scenes.size(), options.split.empty() ? "" : ", split: ", options.split.c_str(),
                restorerNote(options).c_str(), lensNote.c_str(), noiseNote);
    std::optional<TunedLensShading> lens;
    if (!options.lens.empty()) lens = lensOfTuning(options.lens);
    // The single network's own fusion, as the daemon takes it (or the one asked for).
    const FusionOptions singleFusion = fusionFor(options, options.singleWeights);
    // The fusion is told the secondary camera's own noise, as the daemon is, unless asked not to.
    const bool tellSecondaryNoise = options.secondaryNoiseKnown && options.secondaryNoise != 1;
    // The automatic white balance only for the rows that use it.
    const bool automaticRows = wants("single-awb") || wants("stereo-est-awb") || wants("learned-stereo-est-awb");
    std::optional<WhiteBalanceModel> awb;
    if (automaticRows)
        awb = WhiteBalanceModel::load(options.whiteBalanceModel.empty() ? whiteBalanceModelPath() : options.whiteBalanceModel);
    std::map<std::string, std::vector<double>> psnr;
    std::vector<double> deltaE, deltaETrue;  // stereo-est-awb, and stereo-est for reference
    std::vector<double> deltaELearned;       // learned-stereo-est-awb (the daemon's default restorer)
    std::vector<double> lightError;          // of the automatic white balance, degrees
    std::vector<std::string> names;
    for (std::size_t i = 0; i < scenes.size(); ++i) {
        const Scene& scene = scenes[i];
        if (isatty(STDERR_FILENO)) std::fprintf(stderr, "\r[%zu/%zu] %-40s", i + 1, scenes.size(), scene.name.c_str());
        names.push_back(scene.name);
        const cv::Mat truth = toRgb8(scene.left);
        // --lens: its gains over this scene's frame, corrected on the primary as the daemon's
        // --lens-shading does, and the fused view brought to the primary's shading unless asked not to.
        cv::Mat lensGains, lensRgbGains;
        if (lens) {
            const LensShading table = lens->at(kUnknownLightKelvin, scene.left.size());
            lensGains = lensShadingMosaicGains(table, format);
            lensRgbGains = lensShadingGainMap(table);
        }
        const LinearDraw draw =
            drawLinear(scene.left, scene.right, format, condition, 1000 + i, false, lensGains, options.secondaryNoise);
        // The warped secondary as the daemon hands it on: its camera's noise (when told), its lens.
        auto throughLens = [&](WarpedView view, const Disparity& disparity) {
            if (tellSecondaryNoise) view.sourceNoise = draw.secondaryNoise;
            if (lensGains.empty() || !options.lensSecondaryMatched) return view;
            view.sourceGains = warpToPrimary(lensGains, disparity, format).mosaic;
            return shadedLikePrimary(view, lensGains, view.sourceNoise.value_or(draw.raw.noise));
        };
        const std::array<double, 3>& gains = draw.metadata.whiteBalance;
        // White balance, the network domain, restore, back to linear, colour, gamma, tone.
        // A second view is fused in the raw linear domain, where the noise model holds (fusing
        // the gamma-encoded views gained nothing, NOTES.md); the fusion is then balanced and encoded.
        auto develop = [&](Restorer& restorer, const cv::Mat& primary, const WarpedView* warped, const NoiseParams& noise,
                           const std::array<double, 3>& wb) {
            return cameraToDisplay(restoreLinearRaw(restorer, primary, warped, format, noise, wb, singleFusion),
                                   draw.metadata.cameraToSrgb, lensRgbGains);
        };
        auto score = [&](const std::string& row, const cv::Mat& rgb) { psnr[row].push_back(psnr8(rgb, truth)); };
        const cv::Mat allValid(draw.raw.primary.size(), CV_8UC1, cv::Scalar(255));
        if (wants("bilinear"))
            score("bilinear", cameraToDisplay(demosaicBilinear(whiteBalanceMosaic(draw.raw.primary, format, gains), format),
                                              draw.metadata.cameraToSrgb, lensRgbGains));
        if (wants("single")) score("single", develop(*single, draw.raw.primary, nullptr, draw.raw.noise, gains));
        if (wants("oracle")) {
            const LinearDraw twice = drawLinear(scene.left, scene.right, format, condition, 1000 + i, true, lensGains);
            score("oracle", develop(*single, twice.raw.primary, nullptr, twice.raw.noise, gains));
        }
        if (wants("same")) {
            const LinearDraw same =
                drawLinear(scene.left, scene.left, format, condition, 1000 + i, false, lensGains, options.secondaryNoise);
            WarpedView view = alignedView(same.raw.secondary, allValid);
            if (tellSecondaryNoise) view.sourceNoise = same.secondaryNoise;
            score("same", develop(*single, same.raw.primary, &view, same.raw.noise, gains));
        }
        if (wants("stereo-gt") || wants("learned-stereo-gt")) {
            const Disparity truthDisparity = disparityFromTruth(scene.disparity);
            const WarpedView gt =
                throughLens(warpToPrimary(draw.raw.secondary, truthDisparity, format), truthDisparity);
            if (wants("stereo-gt")) score("stereo-gt", develop(*single, draw.raw.primary, &gt, draw.raw.noise, gains));
            if (wants("learned-stereo-gt"))
                score("learned-stereo-gt", develop(*learned, draw.raw.primary, &gt, draw.raw.noise, gains));
        }
        // Automatic white balance from the raw picture; the exposure gain (rgb_gain) stays the
        // camera's, which set it.
        std::array<double, 3> estimated = gains;
        if (awb) {
            // As the daemon does, on the mosaic with the lens's shading undone (the corners' tint
            // would otherwise pull the estimate).
            const auto wb = awb->estimate(lensGains.empty() ? draw.raw.primary : cv::Mat(draw.raw.primary.mul(lensGains)), format);
            estimated = {wb[0] * gains[1], gains[1], wb[2] * gains[1]};
            lightError.push_back(lightAngleDegrees(estimated, gains));
        }
        if (wants("single-awb")) score("single-awb", develop(*single, draw.raw.primary, nullptr, draw.raw.noise, estimated));
        if (wants("stereo-est") || wants("stereo-est-awb") || wants("learned-stereo-est") || wants("learned-stereo-est-awb")) {
            SgbmOptions sgbm;
            sgbm.maxDisparity = searchRange(scene.disparity, options.maxDisparity);
            auto matcher = makeStereoMatcher(options.matcher, sgbm);
            const Disparity estimate = matcher->match({draw.raw.primary, draw.raw.secondary, format, draw.raw.noise});
            const WarpedView est = throughLens(warpToPrimary(draw.raw.secondary, estimate, format), estimate);
            cv::Mat truthRgb;
            scene.left.convertTo(truthRgb, CV_32FC3);
            if (wants("stereo-est")) {
                const cv::Mat rgb = develop(*single, draw.raw.primary, &est, draw.raw.noise, gains);
                score("stereo-est", rgb);
                deltaETrue.push_back(meanCiede2000(rgb, truthRgb));
            }
            if (wants("stereo-est-awb")) {
                const cv::Mat rgb = develop(*single, draw.raw.primary, &est, draw.raw.noise, estimated);
                score("stereo-est-awb", rgb);
                deltaE.push_back(meanCiede2000(rgb, truthRgb));
            }
            if (wants("learned-stereo-est"))
                score("learned-stereo-est", develop(*learned, draw.raw.primary, &est, draw.raw.noise, gains));
            if (wants("learned-stereo-est-awb")) {
                const cv::Mat rgb = develop(*learned, draw.raw.primary, &est, draw.raw.noise, estimated);
                score("learned-stereo-est-awb", rgb);
                deltaELearned.push_back(meanCiede2000(rgb, truthRgb));
            }
        }
    }
    if (isatty(STDERR_FILENO)) std::fprintf(stderr, "\n");
    auto mean = [](const std::vector<double>& v) { return v.empty() ? NAN : std::accumulate(v.begin(), v.end(), 0.0) / v.size(); };
    const double single_ = psnr.count("single") ? mean(psnr["single"]) : NAN;
    const double limit = psnr.count("oracle") ? mean(psnr["oracle"]) - single_ : NAN;
    std::printf("\n| row | PSNR dB | gain over single dB | efficiency |\n|---|---|---|---|\n");
    for (const auto& row : rows) {
        const double value = mean(psnr[row]);
        const bool stereo = row == "stereo-gt" || row == "stereo-est" || row == "same" || row == "stereo-est-awb" ||
                            row.rfind("learned-", 0) == 0;
        std::printf("| %s | %.2f |", row.c_str(), value);
        if (std::isfinite(single_) && row != "single") std::printf(" %+.2f |", value - single_);
        else std::printf(" |");
        if (stereo && std::isfinite(limit) && limit > 0) std::printf(" %.2f |\n", (value - single_) / limit);
        else std::printf(" |\n");
    }
    if (!lightError.empty())
        std::printf("\nmean angular error of the automatic white balance's light (camera RGB): %.2f degrees\n",
                    mean(lightError));
    if (!deltaE.empty()) std::printf("%smean CIEDE2000 of stereo-est-awb: %.2f\n", lightError.empty() ? "\n" : "", mean(deltaE));
    if (!deltaETrue.empty())
        std::printf("%smean CIEDE2000 of stereo-est (true white balance, for reference): %.2f\n", deltaE.empty() ? "\n" : "",
                    mean(deltaETrue));
    if (!deltaELearned.empty()) std::printf("mean CIEDE2000 of learned-stereo-est-awb: %.2f\n", mean(deltaELearned));
    std::printf("\nper image PSNR dB:\n| image |");
    for (const auto& row : rows) std::printf(" %s |", row.c_str());
    std::printf("%s%s\n|---|", deltaE.empty() ? "" : " deltaE |", lightError.empty() ? "" : " light error deg |");
    for (std::size_t r = 0; r < rows.size() + (deltaE.empty() ? 0 : 1) + (lightError.empty() ? 0 : 1); ++r)
        std::printf("---|");
    std::printf("\n");
    for (std::size_t i = 0; i < names.size(); ++i) {
        std::printf("| %s |", names[i].c_str());
        for (const auto& row : rows) std::printf(" %.2f |", psnr[row][i]);
        if (!deltaE.empty()) std::printf(" %.2f |", deltaE[i]);
        if (!lightError.empty()) std::printf(" %.2f |", lightError[i]);
        std::printf("\n");
    }
    if (!options.json.empty()) {
        // As section 2's JSON, PSNR only, with section 6's colour measures where they were taken.
        std::ostringstream json;
        // A colour measure's mean, or its value for image i, where it was taken.
        auto measure = [&](const char* key, const std::vector<double>& v, std::optional<std::size_t> i = {}) {
            return v.empty() ? std::string() : std::string(", \"") + key + "\": " + jsonNumber(i ? v[*i] : mean(v));
        };
        json << "{\"protocol\": \"v1.1\", \"condition\": \"" << condition.name << "\", \"split\": \""
             << jsonEscaped(options.split) << "\", \"images\": " << names.size() << ",\n \"rows\": {";
        for (std::size_t r = 0; r < rows.size(); ++r)
            json << (r ? ", " : "") << "\"" << rows[r] << "\": {\"psnr\": " << jsonNumber(mean(psnr[rows[r]])) << "}";
        json << "}" << measure("light_error_degrees", lightError) << measure("ciede2000_awb", deltaE)
             << measure("ciede2000", deltaETrue) << measure("ciede2000_learned_awb", deltaELearned)
             << ",\n \"per_image\": [";
        for (std::size_t i = 0; i < names.size(); ++i) {
            json << (i ? ",\n  " : "\n  ") << "{\"name\": \"" << jsonEscaped(names[i]) << "\", \"rows\": {";
            for (std::size_t r = 0; r < rows.size(); ++r)
                json << (r ? ", " : "") << "\"" << rows[r] << "\": {\"psnr\": " << jsonNumber(psnr[rows[r]][i]) << "}";
            json << "}" << measure("light_error_degrees", lightError, i) << measure("ciede2000_awb", deltaE, i)
                 << measure("ciede2000", deltaETrue, i) << measure("ciede2000_learned_awb", deltaELearned, i) << "}";
        }
        json << "]}\n";
        std::ofstream out(options.json);
        out << json.str();
        if (!out) throw std::runtime_error("cannot write " + options.json);
    }
    return 0;
}

int runEvaluation(const EvalOptions& options) {
    const auto linear = parseLinearCondition(options.condition);
    const auto condition = linear ? NoiseCondition::parse("clean") : NoiseCondition::parse(options.condition);
    if (!condition) throw std::runtime_error("unknown condition '" + options.condition + "' (P10, P100, G10, clean, LP10, LP100, LREAD, Lclean)");
    if (linear) return runLinearEvaluation(options, *linear);
    if (!options.lens.empty() || options.secondaryNoise != 1)
        throw std::runtime_error("--lens and --secondary-noise model a camera: they take linear conditions (LP10, LP100, "
                                 "LREAD, Lclean), not " + options.condition);
    const auto order = BayerFormat::orderFromString(options.cfa);
    if (!order) throw std::runtime_error("unknown CFA '" + options.cfa + "'");
    const BayerFormat format(*order, 16);
    std::optional<StereoRig> rig;
    std::unique_ptr<StereoRectifier> rectifier;
    if (!options.calibration.empty()) {
        if (options.imagesOnly || options.cropWidth) throw std::runtime_error("--calibration takes stereo folders, no --crop");
        rig = readCalibration(options.calibration);
        rectifier = std::make_unique<StereoRectifier>(*rig);
    }
    const std::vector<Scene> scenes = loadInputs(options, rig);

    std::vector<std::string> rows = options.rows;
    if (options.stereoOnly && (!rows.empty() || options.imagesOnly))
        throw std::runtime_error("--stereo-only runs section 3 alone: no --rows, no --images");
    if (rows.empty() && !options.stereoOnly) {
        for (const auto& row : kRowOrder) {
            const bool paper = row.rfind("paper-", 0) == 0;
            if (row.rfind("learned-", 0) == 0 && options.learnedStereoWeights.empty()) continue;
            const bool stereo = std::find(kStereoRows.begin(), kStereoRows.end(), row) != kStereoRows.end();
            if (paper && options.stereoWeights.empty()) continue;
            if (stereo && options.imagesOnly && row != "same" && row != "paper-same") continue;
            rows.push_back(row);
        }
    }
    for (const auto& row : rows)
        if (std::find(kRowOrder.begin(), kRowOrder.end(), row) == kRowOrder.end())
            throw std::runtime_error("unknown row '" + row + "'");
    auto wants = [&](const std::string& row) { return std::find(rows.begin(), rows.end(), row) != rows.end(); };
    const bool needsNetwork = std::any_of(rows.begin(), rows.end(), [](const std::string& r) {
        return r != "bilinear" && r != "classic";
    });
    if (needsNetwork && options.singleWeights.empty()) throw std::runtime_error("rows need --single WEIGHTS");
    std::unique_ptr<Restorer> single, fused, paper, learned;
    if (needsNetwork) {
        single = learnedRestorer(options, LearnedKind::Single, options.singleWeights);
        fused = learnedRestorer(options, LearnedKind::Fused, options.singleWeights);
    }
    if (!options.stereoWeights.empty())
        paper = learnedRestorer(options, LearnedKind::Stereo, options.stereoWeights);
    if (!options.learnedStereoWeights.empty())
        learned = learnedRestorer(options, LearnedKind::FusedStereo, options.learnedStereoWeights);
    for (const auto& row : rows)
        if ((row.rfind("paper-", 0) == 0 && !paper) || (row.rfind("learned-", 0) == 0 && !learned))
            throw std::runtime_error("row '" + row + "' needs " + (paper ? "--learned-stereo" : "--stereo") + " WEIGHTS");
    if (!options.dump.empty()) fs::create_directories(options.dump);

    std::printf("protocol v1, condition %s, CFA %s, %zu image(s)%s%s%s\n", condition->name().c_str(),
                options.cfa.c_str(), scenes.size(), options.split.empty() ? "" : ", split: ",
                options.split.c_str(), restorerNote(options).c_str());
    std::vector<ImageResult> results;
    for (std::size_t i = 0; i < scenes.size(); ++i) {
        const Scene& scene = scenes[i];
        if (isatty(STDERR_FILENO)) std::fprintf(stderr, "\r[%zu/%zu] %-40s", i + 1, scenes.size(), scene.name.c_str());
        std::fflush(stderr);
        ImageResult result;
        result.name = scene.name;
        const cv::Mat truth = toRgb8(scene.left);
        const cv::Mat& rightRgb = options.imagesOnly ? scene.left : scene.right;
        // PROTOCOL 1.5: every row of image i draws from seed 1000 + i, the primary first.
        auto draw = [&](const NoiseCondition& c, const cv::Mat& second) {
            std::mt19937_64 rng(1000 + i);
            return synthesiseRawPair(scene.left, second, format, c, rng);
        };
        const NoisyRawPair raw = draw(*condition, rightRgb);
        std::map<std::string, cv::Mat> outputs;
        auto score = [&](const std::string& row, const cv::Mat& rgb) {
            result.rows[row] = {psnr8(rgb, truth), ssim8(rgb, truth)};
            outputs[row] = rgb;
        };
        const cv::Mat allValid(raw.primary.size(), CV_8UC1, cv::Scalar(255));
        auto restoreWith = [&](Restorer& restorer, const WarpedView* warped, const NoisyRawPair& pair) {
            return restorer.restore({pair.primary, warped, format, pair.noise});
        };

        if (wants("bilinear")) score("bilinear", demosaicBilinear(raw.primary, format));
        if (wants("classic")) score("classic", classicRestore(raw.primary, format, raw.noise));
        if (wants("single")) score("single", restoreWith(*single, nullptr, raw));
        if (wants("oracle")) score("oracle", restoreWith(*single, nullptr, draw(condition->doubledPhotons(), rightRgb)));
        std::optional<NoisyRawPair> same;
        if (wants("same") || wants("paper-same") || wants("same-visible")) same = draw(*condition, scene.left);
        if (wants("same") || wants("paper-same")) {
            const WarpedView view = alignedView(same->secondary, allValid);
            if (wants("same")) score("same", restoreWith(*fused, &view, *same));
            if (wants("paper-same")) score("paper-same", restoreWith(*paper, &view, *same));
        }
        if (!options.imagesOnly) {
            const WarpedView unwarped = alignedView(raw.secondary, allValid);
            if (wants("unwarped")) score("unwarped", restoreWith(*fused, &unwarped, raw));
            if (wants("paper-unwarped")) score("paper-unwarped", restoreWith(*paper, &unwarped, raw));
            // Pixels without ground truth get no warped sample: the restorer falls back to the
            // primary alone there (fusion counts one view, the paper network sees validity 0).
            // With a rig, the secondary comes through the rectified ground truth, as the daemon's
            // estimate would (warpThroughRectification).
            const WarpedView gt =
                rectifier ? warpThroughRectification(raw.secondary,
                                                     disparityFromTruth(rectifier->toRectifierFrame(scene.rectifiedDisparity)),
                                                     *rectifier, format)
                          : warpToPrimary(raw.secondary, disparityFromTruth(scene.disparity), format);
            if (wants("stereo-gt")) score("stereo-gt", restoreWith(*fused, &gt, raw));
            if (wants("paper-stereo-gt")) score("paper-stereo-gt", restoreWith(*paper, &gt, raw));
            if (wants("learned-stereo-gt")) score("learned-stereo-gt", restoreWith(*learned, &gt, raw));
            // The left view twice, the second only where the secondary camera sees the scene
            // (inside its frame, not occluded): the ceiling the rig's geometry leaves a fusion.
            if (wants("same-visible")) {
                const WarpedView visible = alignedView(same->secondary, gt.valid);
                score("same-visible", restoreWith(*fused, &visible, *same));
            }
            if (options.stereoOnly || wants("stereo-est") || wants("paper-stereo-est") || wants("learned-stereo-est")) {
                SgbmOptions sgbm;
                sgbm.maxDisparity = searchRange(scene.disparity, options.maxDisparity);
                auto matcher = makeStereoMatcher(options.matcher, sgbm);
                const Disparity matched = matcher->match({raw.primary, raw.secondary, format, raw.noise, rectifier.get()});
                if (wants("stereo-est") || wants("paper-stereo-est") || wants("learned-stereo-est")) {
                    const WarpedView est = rectifier ? warpThroughRectification(raw.secondary, matched, *rectifier, format)
                                                     : warpToPrimary(raw.secondary, matched, format);
                    if (wants("stereo-est")) score("stereo-est", restoreWith(*fused, &est, raw));
                    if (wants("paper-stereo-est")) score("paper-stereo-est", restoreWith(*paper, &est, raw));
                    if (wants("learned-stereo-est")) score("learned-stereo-est", restoreWith(*learned, &est, raw));
                }
                // Scored in the primary's native geometry, as published; clean RGB matching on
                // the dataset's rectified pair is the reference either way.
                const Disparity estimate = rectifier ? rectifier->toPrimaryNative(matched) : matched;
                const Disparity rgb = rectifier ? matcher->matchRgb(scene.rectifiedLeft, scene.rectifiedRight)
                                                : matcher->matchRgb(scene.left, scene.right);
                const cv::Mat& rgbTruth = rectifier ? scene.rectifiedDisparity : scene.disparity;
                result.raw = scoreDisparity(estimate.values, estimate.measuredMask(), scene.disparity);
                result.rgb = scoreDisparity(rgb.values, rgb.measuredMask(), rgbTruth);
                result.rawFilled = scoreDisparity(estimate.values, estimate.valid, scene.disparity);
                result.rgbFilled = scoreDisparity(rgb.values, rgb.valid, rgbTruth);
            }
        }
        if (!options.dump.empty()) {
            std::vector<cv::Mat> panels{demosaicBilinear(raw.primary, format)};
            for (const char* row : {"single", "stereo-est", "same"})
                if (outputs.count(row)) panels.push_back(outputs[row]);
            panels.push_back(truth);
            std::string file = scene.name;
            std::replace(file.begin(), file.end(), '/', '_');
            cv::imwrite((fs::path(options.dump) / (file + "_" + condition->name() + ".png")).string(), sideBySide(panels, 192));
        }
        results.push_back(std::move(result));
    }
    if (isatty(STDERR_FILENO)) std::fprintf(stderr, "\n");

    // Means over images of per-image scores.
    std::map<std::string, Score> mean;
    for (const auto& row : rows) {
        Score sum;
        for (const auto& result : results) {
            sum.psnr += result.rows.at(row).psnr;
            sum.ssim += result.rows.at(row).ssim;
        }
        mean[row] = {sum.psnr / results.size(), sum.ssim / results.size()};
    }
    const bool haveSingle = mean.count("single") > 0;
    const double gainLimit = haveSingle && mean.count("oracle") ? mean["oracle"].psnr - mean["single"].psnr : NAN;

    if (!rows.empty()) std::printf("\n| row | PSNR dB | SSIM | gain over single dB | efficiency |\n|---|---|---|---|---|\n");
    for (const auto& row : rows) {
        const bool stereoRow = std::find(kStereoRows.begin(), kStereoRows.end(), row) != kStereoRows.end();
        std::printf("| %s | %.2f | %.4f |", row.c_str(), mean[row].psnr, mean[row].ssim);
        if (haveSingle && row != "single") std::printf(" %+.2f |", mean[row].psnr - mean["single"].psnr);
        else std::printf(" |");
        if (stereoRow && std::isfinite(gainLimit) && gainLimit > 0)
            std::printf(" %.2f |\n", (mean[row].psnr - mean["single"].psnr) / gainLimit);
        else std::printf(" |\n");
    }
    std::optional<StereoScores> rawMean, rgbMean;
    auto averageStereo = [&](auto member) {
        StereoScores sum;
        int n = 0;
        for (const auto& result : results) {
            const auto& s = result.*member;
            if (!s) continue;
            sum.epe += s->epe;
            sum.d1 += s->d1;
            sum.bad2 += s->bad2;
            sum.density += s->density;
            ++n;
        }
        if (n == 0) return std::optional<StereoScores>();
        sum.epe /= n;
        sum.d1 /= n;
        sum.bad2 /= n;
        sum.density /= n;
        return std::optional<StereoScores>(sum);
    };
    rawMean = averageStereo(&ImageResult::raw);
    rgbMean = averageStereo(&ImageResult::rgb);
    const auto rawFilledMean = averageStereo(&ImageResult::rawFilled);
    const auto rgbFilledMean = averageStereo(&ImageResult::rgbFilled);
    if (rawMean) {
        std::printf("\nstereo (%s, mean over images) | EPE px | D1 %% | bad2 %% | density %%\n|---|---|---|---|---|\n",
                    options.matcher.c_str());
        auto line = [](const std::string& label, const StereoScores& s) {
            std::printf("| %s | %.2f | %.1f | %.1f | %.1f |\n", label.c_str(), s.epe, s.d1, s.bad2, s.density);
        };
        line("raw " + condition->name() + ", measured", *rawMean);
        line("clean RGB, measured", *rgbMean);
        line("raw " + condition->name() + ", holes filled", *rawFilledMean);
        line("clean RGB, holes filled", *rgbFilledMean);
        if (options.stereoOnly) {
            std::printf("\nper image (measured) | raw EPE | raw density | RGB EPE | RGB density |\n|---|---|---|---|---|\n");
            for (const auto& result : results)
                std::printf("| %s | %.2f | %.1f | %.2f | %.1f |\n", result.name.c_str(), result.raw->epe, result.raw->density,
                            result.rgb->epe, result.rgb->density);
        }
    }
    if (!rows.empty()) {
        std::printf("\nper image PSNR dB:\n| image |");
        for (const auto& row : rows) std::printf(" %s |", row.c_str());
        std::printf("\n|---|");
        for (std::size_t r = 0; r < rows.size(); ++r) std::printf("---|");
        std::printf("\n");
        for (const auto& result : results) {
            std::printf("| %s |", result.name.c_str());
            for (const auto& row : rows) std::printf(" %.2f |", result.rows.at(row).psnr);
            std::printf("\n");
        }
    }

    if (!options.json.empty()) {
        std::ostringstream json;
        auto scoreJson = [](const Score& s) { return "{\"psnr\": " + jsonNumber(s.psnr) + ", \"ssim\": " + jsonNumber(s.ssim) + "}"; };
        auto stereoJson = [](const StereoScores& s) {
            return "{\"epe\": " + jsonNumber(s.epe) + ", \"d1\": " + jsonNumber(s.d1) + ", \"bad2\": " + jsonNumber(s.bad2) +
                   ", \"density\": " + jsonNumber(s.density) + "}";
        };
        json << "{\"protocol\": \"v1\", \"condition\": \"" << condition->name() << "\", \"split\": \""
             << jsonEscaped(options.split) << "\", \"images\": " << results.size() << ",\n \"rows\": {";
        for (std::size_t r = 0; r < rows.size(); ++r)
            json << (r ? ", " : "") << "\"" << rows[r] << "\": " << scoreJson(mean[rows[r]]);
        json << "},\n \"per_image\": [";
        for (std::size_t i = 0; i < results.size(); ++i) {
            json << (i ? ",\n  " : "\n  ") << "{\"name\": \"" << jsonEscaped(results[i].name) << "\", \"rows\": {";
            for (std::size_t r = 0; r < rows.size(); ++r)
                json << (r ? ", " : "") << "\"" << rows[r] << "\": " << scoreJson(results[i].rows.at(rows[r]));
            json << "}}";
        }
        json << "]";
        if (rawMean)
            json << ",\n \"stereo\": {\"raw\": " << stereoJson(*rawMean) << ", \"rgb\": " << stereoJson(*rgbMean)
                 << ",\n   \"raw_filled\": " << stereoJson(*rawFilledMean) << ", \"rgb_filled\": " << stereoJson(*rgbFilledMean)
                 << ", \"matcher\": \"" << options.matcher << "\"}";
        json << "}\n";
        std::ofstream out(options.json);
        out << json.str();
        if (!out) throw std::runtime_error("cannot write " + options.json);
    }
    return 0;
}

}  // namespace stereoisp
