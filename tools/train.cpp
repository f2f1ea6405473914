#include "tools/train.h"
#include "tools/training_set.h"

#include <unistd.h>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/machine.h"
#include "datasets/stereo_dataset.h"
#include "isp/colour.h"
#include "isp/fusion.h"
#include "models/trainer.h"
#include "offline/metrics.h"
#include "offline/synthesis.h"
#include "offline/training_data.h"

namespace fs = std::filesystem;

namespace stereoisp {

namespace {

// Synthesising a sample (a layered scene, matching, warp and fusion for the stereo networks)
// can cost more than the network's step, so `workers` threads share the batch; each sample
// draws from its own seed, so the batch is the same whatever the number of threads.
models::TrainingBatch makeBatch(const TrainingSampler& sampler, const models::Architecture& arch, int n, int stage,
                                double fusedShare, uint64_t seed, int workers) {
    std::vector<TrainingSample> samples(static_cast<std::size_t>(n));
    auto draw = [&](int first) {
        for (int i = first; i < n; i += workers) {
            std::mt19937_64 rng(seed * 7919ULL + static_cast<uint64_t>(i));
            const bool fused = std::uniform_real_distribution<double>(0, 1)(rng) < fusedShare;
            const bool linear = arch.domain == models::Architecture::Domain::LinearRaw;
            samples[static_cast<std::size_t>(i)] =
                arch.fused                                        ? sampler.learnedFusion(rng, linear)
                : arch.kind == models::Architecture::Kind::Stereo ? sampler.stereo(rng, stage, arch.validity)
                : linear                                          ? sampler.linearRaw(rng)
                : fused                                           ? sampler.fusedStereo(rng)
                                                                  : sampler.single(rng);
        }
    };
    // A sample that throws (an OpenCV error) must reach the caller as it did on one thread, not
    // end the process from a worker.
    std::vector<std::exception_ptr> errors(static_cast<std::size_t>(workers));
    auto guarded = [&](int first) {
        try {
            draw(first);
        } catch (...) {
            errors[static_cast<std::size_t>(first)] = std::current_exception();
        }
    };
    std::vector<std::thread> threads;
    for (int w = 1; w < workers; ++w) threads.emplace_back(guarded, w);
    guarded(0);
    for (auto& thread : threads) thread.join();
    for (const auto& error : errors)
        if (error) std::rethrow_exception(error);
    models::TrainingBatch batch;
    batch.n = n;
    batch.halfHeight = batch.halfWidth = sampler.patch() / 2;
    for (const TrainingSample& sample : samples) {
        batch.input.insert(batch.input.end(), sample.input.data.begin(), sample.input.data.end());
        std::vector<cv::Mat> channels;
        cv::split(sample.target, channels);
        for (const auto& channel : channels) batch.target.insert(batch.target.end(), channel.begin<float>(), channel.end<float>());
    }
    return batch;
}

// A fused stereo network's validation input: the second view a second noisy copy of the
// photo, valid everywhere, fused as the daemon fuses.
NetworkInput fusedCopyInput(const cv::Mat& primary, const cv::Mat& secondary, const NoiseParams& noise,
                            const BayerFormat& format) {
    const cv::Mat allValid(primary.size(), CV_8UC1, cv::Scalar(255));
    const FusedPlanes fused = fuseViewPlanes(primary, alignedView(secondary, allValid), format, noise);
    return fusedStereoInput(fused.mosaic, fused.views, secondary, allValid, noise);
}

// Validation: fixed patches of the held-out photos at P10 (seeded), PSNR of the network; with
// `clean`, the same patches without noise (sRGB single-view networks: good-light demosaicking).
double validate(models::DemosaicNet& net, const std::vector<cv::Mat>& holdout, bool clean = false) {
    const int size = 128;
    double sum = 0;
    int count = 0;
    const BayerFormat rggb(BayerFormat::Order::RGGB, 16);
    for (std::size_t i = 0; i < holdout.size(); ++i) {
        const cv::Mat rgb = holdout[i](cv::Rect((holdout[i].cols - size) / 2, (holdout[i].rows - size) / 2, size, size));
        std::mt19937_64 rng(1000 + i);
        if (net.architecture().domain == models::Architecture::Domain::LinearRaw) {
            // LP10 on the image unprocessed with a seeded camera; PSNR after the camera
            // pipeline with the true metadata, against the original.
            const LinearRawMetadata metadata = drawLinearRawMetadata(rng);
            const cv::Mat mosaic = mosaicFromRgb(unprocessToLinear(rgb.clone(), metadata), rggb);
            cv::Mat noisy = mosaic.clone();
            const NoiseParams noise = NoiseCondition::photons(10).paramsFor(cv::mean(mosaic)[0]);
            addNoise(noisy, noise, rng);
            NetworkInput input;
            if (net.architecture().fused) {
                cv::Mat secondary = mosaic.clone();
                addNoise(secondary, noise, rng);
                input = fusedCopyInput(noisy, secondary, noise, rggb);
            } else {
                input = singleViewInput(noisy, noise);
            }
            std::vector<float> out(3 * size * size);
            net.infer(input.data.data(), input.halfHeight, input.halfWidth, out.data());
            cv::Mat camera = rgbFromPlanar(out, size, size);
            const auto& wb = metadata.whiteBalance;
            cv::multiply(camera, cv::Scalar(wb[0], wb[1], wb[2]), camera);
            sum += psnr8(cameraToDisplay(camera, metadata.cameraToSrgb), toRgb8(cv::Mat(rgb.clone())));
            ++count;
            continue;
        }
        const NoiseParams noise = clean ? NoiseParams{}
                                        : NoiseCondition::photons(10).paramsFor(cv::mean(mosaicFromRgb(rgb, rggb))[0]);
        cv::Mat primary = mosaicFromRgb(rgb, rggb), secondary = primary.clone();
        addNoise(primary, noise, rng);
        addNoise(secondary, noise, rng);
        NetworkInput input;
        if (net.architecture().fused) {
            input = fusedCopyInput(primary, secondary, noise, rggb);
        } else {
            const cv::Mat allValid(primary.size(), CV_8UC1, cv::Scalar(255));
            input = net.architecture().kind == models::Architecture::Kind::Single
                        ? singleViewInput(primary, noise)
                        : stereoViewInput(primary, secondary, allValid, noise, net.architecture().validity);
        }
        std::vector<float> out(3 * size * size);
        net.infer(input.data.data(), input.halfHeight, input.halfWidth, out.data());
        sum += psnr8(rgbFromPlanar(out, size, size), toRgb8(cv::Mat(rgb.clone())));
        ++count;
    }
    return sum / count;
}

// Constant, or cosine from the base rate down to 2 % of it at the last step; a function of
// the step alone, so a resumed run follows the same schedule.
double learningRateAt(const TrainOptions& options, int64_t step) {
    if (options.schedule != "cosine") return options.learningRate;
    const double progress = std::min(1.0, static_cast<double>(step) / static_cast<double>(options.steps));
    return options.learningRate * (0.02 + 0.98 * 0.5 * (1.0 + std::cos(M_PI * progress)));
}

// The validation curve as a PNG for the model card: PSNR against step, axes labelled.
void writeValidationPlot(const std::vector<std::pair<int64_t, double>>& points, const std::string& title,
                         const fs::path& file) {
    if (points.empty()) return;
    const int width = 640, height = 360, left = 60, right = 20, top = 30, bottom = 40;
    cv::Mat plot(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
    double lo = points.front().second, hi = lo;
    for (const auto& [s, v] : points) lo = std::min(lo, v), hi = std::max(hi, v);
    lo = std::floor(lo * 2) / 2;
    hi = std::max(lo + 0.5, std::ceil(hi * 2) / 2);
    const double lastStep = static_cast<double>(points.back().first);
    auto at = [&](int64_t s, double v) {
        return cv::Point(left + static_cast<int>((width - left - right) * static_cast<double>(s) / lastStep),
                         top + static_cast<int>((height - top - bottom) * (hi - v) / (hi - lo)));
    };
    const cv::Scalar ink(40, 40, 40), grid(220, 220, 220), curve(180, 90, 20);
    for (double v = lo; v <= hi + 1e-9; v += 0.5) {
        cv::line(plot, at(0, v), at(points.back().first, v), grid);
        char label[16];
        std::snprintf(label, sizeof label, "%.1f", v);
        cv::putText(plot, label, at(0, v) + cv::Point(-50, 4), cv::FONT_HERSHEY_SIMPLEX, 0.4, ink);
    }
    for (int i = 0; i <= 4; ++i) {
        const int64_t s = static_cast<int64_t>(lastStep * i / 4);
        cv::putText(plot, std::to_string(s), at(s, lo) + cv::Point(-15, 18), cv::FONT_HERSHEY_SIMPLEX, 0.4, ink);
    }
    for (std::size_t i = 1; i < points.size(); ++i)
        cv::line(plot, at(points[i - 1].first, points[i - 1].second), at(points[i].first, points[i].second), curve, 2,
                 cv::LINE_AA);
    cv::rectangle(plot, at(0, hi), at(points.back().first, lo), ink);
    cv::putText(plot, title, {left, 20}, cv::FONT_HERSHEY_SIMPLEX, 0.5, ink);
    cv::putText(plot, "step", {width / 2, height - 6}, cv::FONT_HERSHEY_SIMPLEX, 0.4, ink);
    cv::imwrite(file.string(), plot);
}

std::string formatDuration(double seconds) {
    char text[32];
    std::snprintf(text, sizeof text, "%d:%02d:%02d", static_cast<int>(seconds / 3600),
                  static_cast<int>(seconds / 60) % 60, static_cast<int>(seconds) % 60);
    return text;
}

}  // namespace

int runTraining(const TrainOptions& options) {
    const models::Architecture arch = models::parseArchitecture(options.architecture);
    models::setTorchThreads(options.threads);
    const TrainingSet set = loadTrainingSet(options.dataDir);
    std::cerr << "training " << arch.describe() << " on " << set.train.size() << " images, validating on "
              << set.holdout.size() << "\n";
    TrainingSampler sampler(set.train, options.patch);
    if (arch.fused) sampler.setStereoPairs(set.stereoPairs);
    sampler.setSingleViewMix({options.cleanShare, options.partialViewShare, options.hardShare});

    models::DemosaicNet net = options.init.empty() ? models::DemosaicNet(arch, options.seed)
                                                   : models::DemosaicNet::load(options.init);
    // A stereo network may start from a single-view one (the paper's stage 1; its steps count).
    const bool fromSingle = !options.init.empty() && arch.kind == models::Architecture::Kind::Stereo &&
                            net.architecture().kind == models::Architecture::Kind::Single;
    if (fromSingle) net = models::DemosaicNet::stereoFromSingle(net, arch.validity, arch.fused);
    // A network of the other domain lends its weights (a long sRGB training as the start of a
    // linear-raw one); the card says so.
    const bool fromOtherDomain = !options.init.empty() && !fromSingle && net.architecture().domain != arch.domain;
    if (fromOtherDomain) net = models::DemosaicNet::transferredToDomain(net, arch.domain);
    if (!(net.architecture() == arch))
        throw models::ModelError(options.init + " is " + net.architecture().describe() + ", not " + arch.describe());
    net.to(options.device);
    // Its batch norms stay frozen: batch statistics would start it from another function.
    models::Trainer trainer(net, options.learningRate, fromSingle);
    const std::string checkpoint = options.checkpoint.empty() ? options.output + ".ckpt" : options.checkpoint;
    int64_t step = trainer.loadCheckpoint(checkpoint);
    double previousSeconds = 0;
    if (std::ifstream timeFile(checkpoint + "/seconds.txt"); timeFile) timeFile >> previousSeconds;
    if (step > 0) std::cerr << "resuming " << checkpoint << " at step " << step << "\n";

    const int64_t firstStep = step;
    const auto start = std::chrono::steady_clock::now();
    auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(); };
    double lossAverage = 0, lastValidation = 0, lastCleanValidation = NAN;
    // The clean figure for the sRGB single-view networks, whose clean demosaicking is a target.
    const bool validatesClean = arch.kind == models::Architecture::Kind::Single &&
                                arch.domain != models::Architecture::Domain::LinearRaw;
    // Validation history survives resumes: one "step psnr [clean psnr]" line per validation
    // (histories from before the clean figure have two columns).
    std::vector<std::pair<int64_t, double>> validations;
    std::vector<double> cleanValidations;
    if (std::ifstream history(checkpoint + "/validation.txt"); history) {
        for (std::string line; std::getline(history, line);) {
            std::istringstream fields(line);
            int64_t s = 0;
            double v = 0, c = NAN;
            if (!(fields >> s >> v) || s > step) continue;
            if (!(fields >> c)) c = NAN;
            validations.emplace_back(s, v);
            cleanValidations.push_back(c);
        }
    }
    auto saveState = [&] {
        trainer.saveCheckpoint(checkpoint, step);
        std::ofstream(checkpoint + "/seconds.txt") << previousSeconds + elapsed() << "\n";
        std::ofstream history(checkpoint + "/validation.txt");
        for (std::size_t i = 0; i < validations.size(); ++i) {
            history << validations[i].first << " " << validations[i].second;
            if (!std::isnan(cleanValidations[i])) history << " " << cleanValidations[i];
            history << "\n";
        }
    };
    while (step < options.steps) {
        if (options.minutes > 0 && elapsed() > options.minutes * 60) break;
        // Each step draws from its own seed, so a resumed run sees the data a straight one would.
        const uint64_t seed = options.seed * 1000003ULL + static_cast<uint64_t>(step);
        const int stage = step < options.stage1Steps ? 1 : 2;
        trainer.setLearningRate(learningRateAt(options, step));
        const double loss =
            trainer.step(makeBatch(sampler, arch, options.batch, stage, options.fusedShare, seed, std::max(1, options.threads)));
        lossAverage = step == 0 ? loss : 0.98 * lossAverage + 0.02 * loss;
        ++step;
        if (step % options.validateEvery == 0 || step == options.steps) {
            lastValidation = validate(net, set.holdout);
            if (validatesClean) lastCleanValidation = validate(net, set.holdout, true);
            validations.emplace_back(step, lastValidation);
            cleanValidations.push_back(lastCleanValidation);
            saveState();
        }
        // A terminal gets a progress bar every 20 steps; a log file one line per validation.
        const bool terminal = isatty(STDERR_FILENO);
        if (terminal ? step % 20 == 0 : step % options.validateEvery == 0 || step == options.steps) {
            const int width = 30;
            const int filled = static_cast<int>(width * static_cast<double>(step) / options.steps);
            const double perStep = elapsed() / static_cast<double>(step - firstStep);
            const std::string clean =
                std::isnan(lastCleanValidation) ? "" : " clean " + std::to_string(lastCleanValidation).substr(0, 5);
            std::fprintf(stderr, "%sstep %ld/%ld [%s%s] loss %.5f val P10 %.2f dB%s elapsed %s ETA %s%s",
                         terminal ? "\r" : "", static_cast<long>(step), options.steps, std::string(filled, '=').c_str(),
                         std::string(width - filled, ' ').c_str(), lossAverage, lastValidation, clean.c_str(),
                         formatDuration(previousSeconds + elapsed()).c_str(),
                         formatDuration(perStep * static_cast<double>(options.steps - step)).c_str(), terminal ? "" : "\n");
            std::fflush(stderr);
        }
    }
    if (isatty(STDERR_FILENO)) std::fprintf(stderr, "\n");
    saveState();
    if (step < options.steps) {
        std::cerr << "stopped at step " << step << " of " << options.steps << " (time limit); run again to resume\n";
        return 0;
    }
    lastValidation = validate(net, set.holdout);
    net.save(options.output);

    const double seconds = previousSeconds + elapsed();
    std::ofstream card(fs::path(options.output).replace_extension(".md"));
    card << "# Model card: " << fs::path(options.output).filename().string() << "\n\n"
         << "- Architecture: `" << arch.describe() << "` (" << net.parameterCount() << " parameters, "
         << static_cast<long>(net.macsPerPixel()) << " multiply-adds per output pixel)\n"
         << "- Task: joint demosaic + denoise, RGGB (other CFAs are re-phased by padding), noise level plane input\n"
         << "- Domain: "
         << (arch.domain == models::Architecture::Domain::LinearRaw
                 ? "linear raw in the camera's colour space, not white balanced, black level removed, in [0, 1]; "
                   "output linear camera RGB (white balance, colour matrix and tone follow); loss after gamma 1/2.2"
                 : "the paper's gamma-encoded sRGB mosaic; output sRGB")
         << "\n"
         << "- Training data (PROTOCOL.md train split only):\n";
    for (const auto& source : set.sources) card << "  - " << source << "\n";
    if (arch.fused)
        card << "  - both views and the ground truth of those " << set.stereoPairs.size()
             << " stereo scenes, for the real-pair samples\n";
    card << "- Samples: " << options.patch << "x" << options.patch << " patches synthesised on the fly "
         << "(" << (arch.kind == models::Architecture::Kind::Single && arch.domain != models::Architecture::Domain::LinearRaw
                        ? sampler.describeCrops()
                        : "random crop and flip") << "; "
         << (arch.domain == models::Architecture::Domain::LinearRaw ? TrainingSampler::describeLinearNoise()
                                                                     : sampler.describeNoise());
    if (arch.kind == models::Architecture::Kind::Single)
        card << "; half of the noisy patches with parts carrying the noise of " << sampler.describeViews()
             << " and a matching noise plane";
    if (arch.fused)
        card << "; " << TrainingSampler::describeLearnedFusion();
    else if (options.fusedShare > 0)
        card << "; " << static_cast<int>(options.fusedShare * 100 + 0.5)
             << " % of the samples fused stereo: layered synthetic scenes, right view warped by ground-truth disparity "
                "and fused into the left as the fused-demosaicnet restorer does";
    else if (arch.kind == models::Architecture::Kind::Stereo)
        card << "; stage 1 (" << options.stage1Steps << " steps): the primary twice; stage 2: layered synthetic stereo "
             << "warped by ground-truth disparity";
    card << ")\n"
         << "- Optimiser: Adam, learning rate " << options.learningRate
         << (options.schedule == "cosine" ? " with cosine decay to 2 % at the last step" : " constant")
         << ", L2 loss, batch " << options.batch
         << ", seed " << options.seed << "\n"
         << "- Steps: " << step << "; wall time " << formatDuration(seconds) << " on " << machineDescription() << " ("
         << options.threads << " threads, device " << options.device << ")\n";
    if (!options.init.empty())
        card << "- Started from " << options.init << " (" << options.initSteps << " steps): " << options.initSteps + step
             << " steps in all"
             << (fromSingle && arch.topology == models::Architecture::Topology::Flat
                     ? "; batch norms frozen (running statistics) while training"
                     : "")
             << (fromOtherDomain ? "; those weights were trained on the other domain and only lend their start" : "")
             << "\n";
    card << "- Validation while training (8 held-out CBSD68 photos, 128x128 centre crops, "
         << (arch.domain == models::Architecture::Domain::LinearRaw ? "unprocessed, LP10, true metadata" : "P10")
         << (arch.kind == models::Architecture::Kind::Stereo ? ", the second view a second noisy copy of the photo" : "")
         << ", seeds 1000+i" << (validatesClean ? "; and the same crops clean" : "") << "):\n";
    for (std::size_t i = 0; i < validations.size(); ++i) {
        card << "  - step " << validations[i].first << ": " << validations[i].second << " dB";
        if (!std::isnan(cleanValidations[i])) card << ", clean " << cleanValidations[i] << " dB";
        card << "\n";
    }
    const fs::path plot = fs::path(options.output).replace_extension(".validation.png");
    writeValidationPlot(validations, arch.describe() + ": held-out PSNR (dB) while training", plot);
    card << "- Validation curve: ![validation](" << plot.filename().string() << ")\n";
    card << "- Evaluation on PROTOCOL.md's val split and Kodak/McMaster: see README.md (`stereoisp eval`).\n";
    std::cout << "wrote " << options.output << " after " << step << " steps (" << formatDuration(seconds)
              << "), validation P10 " << lastValidation << " dB\n";
    return 0;
}

}  // namespace stereoisp
