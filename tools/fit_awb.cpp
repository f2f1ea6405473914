#include "tools/fit_awb.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <numeric>
#include <optional>
#include <random>
#include <sstream>
#include <vector>

#include <unistd.h>

#include "isp/colour_tuning.h"
#include "isp/mosaic.h"
#include "isp/noise.h"
#include "isp/white_balance.h"
#include "models/chroma_filter_fit.h"
#include "offline/synthesis.h"
#include "tools/training_set.h"

namespace stereoisp {
namespace {

struct Example {
    WhiteBalanceCues cues;
    WhiteBalanceCues compareCues;  // on the compared model's histogram grid
    cv::Vec2d target;  // true log gains of red and blue against green
    bool heldOut = false;
};

// The angle between the light the gains imply and the true one, in camera RGB.
double angularErrorDegrees(const std::array<double, 3>& gains, const cv::Vec2d& trueLogGains) {
    return lightAngleDegrees(gains, {std::exp(trueLogGains[0]), 1, std::exp(trueLogGains[1])});
}

struct ErrorSummary {
    double mean = 0, median = 0, worstQuarter = 0;
};

ErrorSummary summarise(std::vector<double> errors) {
    ErrorSummary s;
    if (errors.empty()) return s;
    std::sort(errors.begin(), errors.end());
    s.mean = std::accumulate(errors.begin(), errors.end(), 0.0) / errors.size();
    s.median = errors[errors.size() / 2];
    const std::size_t from = errors.size() * 3 / 4;
    s.worstQuarter = std::accumulate(errors.begin() + static_cast<std::ptrdiff_t>(from), errors.end(), 0.0) /
                     static_cast<double>(errors.size() - from);
    return s;
}

// Ridge regression of each log gain on the cues, intercept unpenalised.
WhiteBalanceModel fit(const std::vector<Example>& examples, double ridge, bool interceptOnly, double margin) {
    constexpr int n = WhiteBalanceCues::kValues + 1;
    cv::Matx<double, n, n> normal = cv::Matx<double, n, n>::zeros();
    cv::Matx<double, n, 2> right = cv::Matx<double, n, 2>::zeros();
    cv::Vec2d low(1e9, 1e9), high(-1e9, -1e9);
    std::size_t used = 0;
    for (const Example& e : examples) {
        if (e.heldOut) continue;
        cv::Vec<double, n> x;
        for (int i = 0; i < WhiteBalanceCues::kValues; ++i) x[i] = interceptOnly ? 0 : e.cues.values[static_cast<std::size_t>(i)];
        x[n - 1] = 1;
        normal += x * x.t();
        for (int c = 0; c < 2; ++c) {
            for (int i = 0; i < n; ++i) right(i, c) += x[i] * e.target[c];
            low[c] = std::min(low[c], e.target[c]);
            high[c] = std::max(high[c], e.target[c]);
        }
        ++used;
    }
    if (used < 2 * n) throw std::runtime_error("fit-awb: too few examples (" + std::to_string(used) + ")");
    for (int i = 0; i + 1 < n; ++i) normal(i, i) += ridge * static_cast<double>(used);
    if (interceptOnly)
        for (int i = 0; i + 1 < n; ++i) normal(i, i) = 1;
    cv::Matx<double, n, 2> solution;
    if (!cv::solve(normal, right, solution, cv::DECOMP_CHOLESKY)) throw std::runtime_error("fit-awb: singular system");
    return WhiteBalanceModel(solution.t(), low - cv::Vec2d(margin, margin), high + cv::Vec2d(margin, margin));
}

// The cue fit plus a histogram filter fitted on the same (not held-out) examples.
WhiteBalanceModel withHistogramFilter(const WhiteBalanceModel& cueFit, const std::vector<Example>& examples,
                                      const ChromaGrid& grid, const FitAwbOptions& options) {
    models::ChromaFilterProblem problem;
    problem.bins = grid.bins;
    problem.size = options.filterSize;
    problem.origin = {grid.origin[0], grid.origin[1]};
    problem.step = grid.step;
    for (const Example& e : examples) {
        if (e.heldOut || e.cues.histograms[0].empty()) continue;
        for (const cv::Mat& h : e.cues.histograms) problem.histograms.insert(problem.histograms.end(), h.begin<float>(), h.end<float>());
        const cv::Vec2d cue = cueFit.cueEstimate(e.cues);
        problem.cueEstimates.insert(problem.cueEstimates.end(), {static_cast<float>(cue[0]), static_cast<float>(cue[1])});
        problem.targets.insert(problem.targets.end(), {static_cast<float>(e.target[0]), static_cast<float>(e.target[1])});
        ++problem.examples;
    }
    models::ChromaFilterFitOptions how;
    how.smoothness = options.smoothness;
    how.iterations = options.iterations;
    const models::ChromaFilterSolution solution = models::fitChromaFilter(problem, how);
    ChromaFilter filter;
    filter.grid = grid;
    filter.size = options.filterSize;
    const int taps = filter.size * filter.size;
    for (int h = 0; h < 2; ++h)
        filter.filters[static_cast<std::size_t>(h)] =
            cv::Mat(filter.size, filter.size, CV_32FC1, const_cast<float*>(solution.filters.data()) + h * taps).clone();
    filter.bias = cv::Mat(filter.lights(), filter.lights(), CV_32FC1, const_cast<float*>(solution.bias.data())).clone();
    filter.cueSigma = solution.cueSigma;
    return WhiteBalanceModel(cueFit.weights(), cueFit.rangeLow(), cueFit.rangeHigh(), filter);
}

}  // namespace

int runFitAwb(const FitAwbOptions& options) {
    std::optional<ColourTuning> tuning;
    if (!options.tuning.empty()) {
        tuning = readRaspberryPiTuning(findTuningFile(options.tuning));
        if (tuning->whitePoints.size() < 2)
            throw TuningError(tuning->source + ": has no white-point curve (rpi.awb ct_curve) to draw lights along");
    }
    std::optional<WhiteBalanceModel> compared;
    if (!options.compare.empty()) compared = WhiteBalanceModel::load(options.compare);
    auto draw = [&](std::mt19937_64& rng) { return tuning ? drawTunedSensorMetadata(*tuning, rng) : drawLinearRawMetadata(rng); };
    const TrainingSet set = loadTrainingSet(options.dataDir);
    const BayerFormat format(BayerFormat::Order::RGGB, 16);
    const std::vector<std::string> conditions{"LP10", "LP100", "LREAD", "Lclean"};
    std::vector<Example> examples;
    std::vector<const cv::Mat*> images;
    for (const auto& image : set.train) images.push_back(&image);
    for (const auto& image : set.holdout) images.push_back(&image);
    std::printf("fit-awb: %zu photos x %d draws (camera, light, brightness, noise: one of LP10 LP100 LREAD Lclean)\n",
                images.size(), options.draws);
    const bool terminal = isatty(STDERR_FILENO) == 1;
    auto drawSeed = [&](std::size_t i, int d) { return options.seed * 1000003 + i * 101 + static_cast<uint64_t>(d); };
    // The histogram grid: lights over the drawn range and a margin, pixels the filter's reach beyond.
    cv::Vec2d lowest(1e9, 1e9), highest(-1e9, -1e9);
    for (std::size_t i = 0; i < images.size(); ++i)
        for (int d = 0; d < options.draws; ++d) {
            std::mt19937_64 rng(drawSeed(i, d));
            const auto wb = draw(rng).whiteBalance;
            const cv::Vec2d light(std::log(wb[0] / wb[1]), std::log(wb[2] / wb[1]));
            for (int c = 0; c < 2; ++c) lowest[c] = std::min(lowest[c], light[c]), highest[c] = std::max(highest[c], light[c]);
        }
    constexpr double kMargin = 0.05;
    ChromaGrid grid;
    if (options.filterSize > 0) {
        grid.step = options.histogramStep;
        const double span = std::max(highest[0] - lowest[0], highest[1] - lowest[1]) + 2 * kMargin;
        const int lights = static_cast<int>(std::ceil(span / grid.step)) + 1;
        grid.bins = lights + options.filterSize - 1;
        for (int c = 0; c < 2; ++c)
            grid.origin[c] = 0.5 * (lowest[c] + highest[c]) - ((lights - 1) / 2.0 + options.filterSize / 2) * grid.step;
    }
    for (std::size_t i = 0; i < images.size(); ++i) {
        // Every tenth training photo and the held-out CBSD68 photos only score the fit.
        const bool heldOut = i >= set.train.size() || i % 10 == 9;
        const cv::Mat rgb = cropToEven(*images[i]);
        for (int d = 0; d < options.draws; ++d) {
            std::mt19937_64 rng(drawSeed(i, d));
            const LinearRawMetadata metadata = draw(rng);
            cv::Mat mosaic = mosaicFromRgb(unprocessToLinear(rgb, metadata), format);
            const auto condition = parseLinearCondition(conditions[static_cast<std::size_t>(d) % conditions.size()]);
            addNoise(mosaic, linearNoiseFor(*condition, mosaic, rng), rng);
            Example e;
            e.cues = measureWhiteBalanceCues(mosaic, format, grid);
            if (compared) e.compareCues = measureWhiteBalanceCues(mosaic, format, compared->histogramGrid());
            e.target = {std::log(metadata.whiteBalance[0] / metadata.whiteBalance[1]),
                        std::log(metadata.whiteBalance[2] / metadata.whiteBalance[1])};
            e.heldOut = heldOut;
            examples.push_back(e);
        }
        // A terminal gets a counter in place; a log file a line every 50 photos.
        if (terminal) std::fprintf(stderr, "\r%zu/%zu", i + 1, images.size());
        else if ((i + 1) % 50 == 0 || i + 1 == images.size()) std::fprintf(stderr, "%zu/%zu photos\n", i + 1, images.size());
    }
    if (terminal) std::fprintf(stderr, "\n");
    const WhiteBalanceModel cueFit = fit(examples, options.ridge, false, kMargin);
    const WhiteBalanceModel prior = fit(examples, options.ridge, true, kMargin);
    std::optional<WhiteBalanceModel> withFilter;
    if (options.filterSize > 0) withFilter.emplace(withHistogramFilter(cueFit, examples, grid, options));
    const WhiteBalanceModel& model = withFilter ? *withFilter : cueFit;
    auto score = [&](const std::function<std::array<double, 3>(const Example&)>& estimator, bool heldOut) {
        std::vector<double> errors;
        for (const Example& e : examples)
            if (e.heldOut == heldOut) errors.push_back(angularErrorDegrees(estimator(e), e.target));
        return summarise(errors);
    };
    auto cue = [](int c) {
        return [c](const Example& e) {
            return std::array<double, 3>{std::exp(e.cues.values[2 * c]), 1, std::exp(e.cues.values[2 * c + 1])};
        };
    };
    std::ostringstream report;
    report << "fitted by: stereoisp fit-awb --draws " << options.draws << " --seed " << options.seed << " --ridge "
           << options.ridge << " --filter-size " << options.filterSize << " --histogram-step " << options.histogramStep
           << " --smoothness " << options.smoothness << " --iterations " << options.iterations << "\n";
    if (tuning) {
        char lights[160];
        std::snprintf(lights, sizeof lights, "%.0f-%.0f K, up to %.3f / %.3f across", tuning->whitePoints.front().kelvin,
                      tuning->whitePoints.back().kelvin, tuning->transversePositive, tuning->transverseNegative);
        report << "sensor: --tuning " << tuning->source << " (its matrices; lights uniform in mired along its white-point "
               << "curve, " << lights << ")\n";
    }
    report << "data: PROTOCOL.md train split, unprocessed (" << (tuning ? "the sensor's camera" : "section 6's camera")
           << ", gain and brightness draws), noise LP10 / "
              "LP100 / LREAD / Lclean in turn; every tenth photo and the 8 held-out CBSD68 photos score only\n";
    report << "angular error of the light, degrees (mean / median / worst quarter), held-out examples:\n";
    auto line = [&](const std::string& name, const std::function<std::array<double, 3>(const Example&)>& estimator) {
        const ErrorSummary held = score(estimator, true), fitted = score(estimator, false);
        char text[256];
        std::snprintf(text, sizeof text, "  %-18s %5.2f / %5.2f / %5.2f   (fitted examples: %5.2f mean)\n", name.c_str(),
                      held.mean, held.median, held.worstQuarter, fitted.mean);
        report << text;
    };
    line("model", [&](const Example& e) { return model.estimate(e.cues); });
    if (withFilter) line("cue fit alone", [&](const Example& e) { return cueFit.estimate(e.cues); });
    line("prior only", [&](const Example& e) { return prior.estimate(e.cues); });
    if (compared) line("compared (--compare)", [&](const Example& e) { return compared->estimate(e.compareCues); });
    if (tuning) {
        // What the daemon does with --tuning: the estimate kept near the sensor's white-point curve.
        line("model on the curve", [&](const Example& e) { return tuning->constrainedToCurve(model.estimate(e.cues)); });
        if (compared)
            line("compared, on curve", [&](const Example& e) { return tuning->constrainedToCurve(compared->estimate(e.compareCues)); });
    }
    for (int c = 0; c < WhiteBalanceCues::kCues; ++c) line(WhiteBalanceCues::names()[static_cast<std::size_t>(c)], cue(c));
    std::fputs(report.str().c_str(), stdout);
    model.save(options.output, report.str());
    std::printf("wrote %s\n", options.output.c_str());
    return 0;
}

}  // namespace stereoisp
