#include "isp/auto_exposure.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>

namespace stereoisp {
namespace {

constexpr int kHistogramBins = 512;
// A black frame (lens cap, dark room) has no level to scale by: the loop then opens up by this
// factor per update, until the range ends or a level appears.
constexpr double kDarkStep = 8.0;
// Settings that differ by less than this are the same (driver rounding, the range's end).
constexpr double kSameSettings = 0.005;

}  // namespace

std::string validate(const AutoExposureOptions& o) {
    if (!(o.targetLevel > 0.005 && o.targetLevel < 0.9)) return "auto-exposure target level must be within (0.005, 0.9)";
    if (!(o.highlightQuantile > 0.5 && o.highlightQuantile < 1)) return "highlight quantile must be within (0.5, 1)";
    if (!(o.highlightLevel > o.targetLevel && o.highlightLevel <= 1))
        return "highlight level must exceed the target level and be at most 1";
    if (!(o.speed > 0 && o.speed <= 1)) return "auto-exposure speed must be within (0, 1]";
    if (!(o.deadBand >= 0 && o.deadBand < 0.5)) return "auto-exposure dead band must be within [0, 0.5)";
    if (o.settleFrames > 30) return "settle frames must be at most 30";
    if (o.meterStep < 1 || o.meterStep > 64) return "meter step must be within 1..64";
    if (!(o.maxExposureUs >= 0) || !(o.maxGain >= 0)) return "exposure and gain limits must not be negative";
    if (!(o.flickerPeriodUs >= 0 && o.flickerPeriodUs <= 1e6)) return "the flicker period must be within 0..1 s";
    return {};
}

ExposureMeasurement combineRigViews(const ExposureMeasurement& primary, const ExposureMeasurement& secondary) {
    ExposureMeasurement rig = primary;
    rig.highlight = std::max(primary.highlight, secondary.highlight);
    rig.clipped = std::max(primary.clipped, secondary.clipped);
    return rig;
}

namespace {

// The weight of a cell at (x, y) of a width x height frame in the mean.
double meteringWeight(Metering metering, unsigned x, unsigned y, unsigned width, unsigned height) {
    if (metering == Metering::Average) return 1;
    // Distance from the centre in half-diagonals: 0 at the centre, 1 at the corners.
    const double dx = (x + 1.0) / width - 0.5, dy = (y + 1.0) / height - 0.5;
    const double r = std::sqrt((dx * dx + dy * dy) / 0.5);
    if (metering == Metering::Spot) return r < 0.1 ? 1 : 0;
    return r < 0.25 ? 3 : r < 0.5 ? 2 : 1;
}

}  // namespace

ExposureMeasurement meterExposure(const uint16_t* samples, unsigned width, unsigned height, unsigned blackLevel,
                                  unsigned whiteLevel, double highlightQuantile, unsigned step, Metering metering) {
    if (width % 2 || height % 2) throw std::invalid_argument("meterExposure: the mosaic needs even sizes");
    if (whiteLevel <= blackLevel) throw std::invalid_argument("meterExposure: white level must exceed black level");
    step = std::max(1u, step);
    const double scale = 1.0 / (4.0 * (whiteLevel - blackLevel));
    std::array<std::size_t, kHistogramBins> histogram{};
    ExposureMeasurement out;
    double sum = 0, weightedSum = 0, weights = 0;
    std::size_t clipped = 0;
    for (unsigned y = 0; y + 1 < height; y += 2 * step) {
        const uint16_t* top = samples + static_cast<std::size_t>(y) * width;
        const uint16_t* bottom = top + width;
        for (unsigned x = 0; x + 1 < width; x += 2 * step) {
            const uint16_t cell[4] = {top[x], top[x + 1], bottom[x], bottom[x + 1]};
            double total = 0;
            bool atWhite = false;
            for (uint16_t v : cell) {
                const unsigned value = std::min<unsigned>(v, whiteLevel);
                atWhite |= value >= whiteLevel;
                total += value > blackLevel ? value - blackLevel : 0;
            }
            const double level = total * scale;
            const double weight = meteringWeight(metering, x, y, width, height);
            sum += level;
            weightedSum += weight * level;
            weights += weight;
            clipped += atWhite;
            ++histogram[std::min(kHistogramBins - 1, static_cast<int>(level * kHistogramBins))];
            ++out.cells;
        }
    }
    if (out.cells == 0) return out;
    // A spot no metered cell falls in (a tiny frame, a coarse step): the whole frame.
    out.mean = weights > 0 ? weightedSum / weights : sum / out.cells;
    out.clipped = static_cast<double>(clipped) / out.cells;
    // The quantile, interpolated within its bin.
    const double wanted = std::clamp(highlightQuantile, 0.0, 1.0) * out.cells;
    double below = 0;
    for (int bin = 0; bin < kHistogramBins; ++bin) {
        const double count = static_cast<double>(histogram[bin]);
        if (below + count >= wanted && count > 0) {
            out.highlight = (bin + (wanted - below) / count) / kHistogramBins;
            break;
        }
        below += count;
    }
    return out;
}

AutoExposure::AutoExposure(const AutoExposureOptions& options, const ExposureRange& range, const ExposureSettings& start)
    : options_(options), range_(range), framesSinceChange_(options.settleFrames) {
    if (const std::string problem = validate(options_); !problem.empty()) throw std::invalid_argument(problem);
    if (!(range_.minExposure > 0 && range_.maxExposure >= range_.minExposure))
        throw std::invalid_argument("auto exposure: the cameras' exposure range is empty");
    if (!(range_.minGain > 0 && range_.maxGain >= range_.minGain))
        throw std::invalid_argument("auto exposure: the cameras' gain range is empty");
    if (options_.maxExposureUs > 0 && range_.microseconds)
        range_.maxExposure = std::max(range_.minExposure, std::min(range_.maxExposure, options_.maxExposureUs));
    if (options_.maxGain > 0) range_.maxGain = std::max(range_.minGain, std::min(range_.maxGain, options_.maxGain));
    settings_.exposure = std::clamp(start.exposure > 0 ? start.exposure : range_.minExposure, range_.minExposure,
                                    range_.maxExposure);
    settings_.gain = std::clamp(start.gain > 0 ? start.gain : range_.minGain, range_.minGain, range_.maxGain);
}

ExposureSettings AutoExposure::split(double total) const {
    ExposureSettings out;
    out.exposure = std::clamp(total / range_.minGain, range_.minExposure, range_.maxExposure);
    const double period = range_.microseconds ? options_.flickerPeriodUs : 0;
    if (period > 0 && out.exposure >= period) {
        // Whole periods of the lamps' flicker; the gain makes up the rest where it can.
        const double whole = std::floor(out.exposure / period) * period;
        if (whole >= range_.minExposure && total / whole <= range_.maxGain) out.exposure = whole;
    }
    out.gain = std::clamp(total / out.exposure, range_.minGain, range_.maxGain);
    return out;
}

void AutoExposure::adopt(const ExposureSettings& applied) {
    if (applied.exposure > 0) settings_.exposure = applied.exposure;
    if (applied.gain > 0) settings_.gain = applied.gain;
}

std::optional<ExposureSettings> AutoExposure::update(const ExposureMeasurement& m) {
    if (framesSinceChange_ < options_.settleFrames) {
        ++framesSinceChange_;  // a frame still taken, at least partly, with the old settings
        return std::nullopt;
    }
    if (m.cells == 0) return std::nullopt;
    meteredLevel_ = m.mean;
    double ratio = m.mean > 1e-4 ? options_.targetLevel / m.mean : kDarkStep;
    if (m.highlight > 0) {
        // Bright parts would clip: lower the exposure, but not by more than kMaxHighlightStops.
        const double highlightRatio = options_.highlightLevel / m.highlight;
        if (highlightRatio < ratio) ratio = std::max(highlightRatio, ratio * std::exp2(-kMaxHighlightStops));
    }
    if (std::abs(ratio - 1) <= options_.deadBand) {
        converged_ = true;
        return std::nullopt;
    }
    const ExposureSettings next = split(settings_.total() * std::exp(options_.speed * std::log(ratio)));
    if (std::abs(next.total() / settings_.total() - 1) < kSameSettings) {
        converged_ = true;  // at the end of the range: as close as the cameras allow
        return std::nullopt;
    }
    converged_ = false;
    settings_ = next;
    framesSinceChange_ = 0;
    return settings_;
}

}  // namespace stereoisp
