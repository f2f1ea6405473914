#include "isp/white_balance.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "isp/median.h"

namespace stereoisp {

const std::array<const char*, WhiteBalanceCues::kCues>& WhiteBalanceCues::names() {
    static const std::array<const char*, kCues> kNames{"grey-world", "shades-of-grey-4", "brightest-5%", "grey-edge",
                                                       "achromatic", "median-chroma"};
    return kNames;
}

namespace {

// One RGB pixel per 2x2 block of CFA tiles: the block's mean red, green and blue samples
// (quarter-size cues are as good and a quarter of the work).
cv::Mat binnedCameraRgb(const cv::Mat& mosaic, const BayerFormat& format) {
    CV_Assert(mosaic.type() == CV_32FC1);
    int channel[2][2];
    for (int dy = 0; dy < 2; ++dy)
        for (int dx = 0; dx < 2; ++dx) channel[dy][dx] = static_cast<int>(format.colourAt(dx, dy));
    const float weight[3] = {0.25f, 0.125f, 0.25f};  // four red, eight green, four blue samples per block
    cv::Mat rgb(mosaic.rows / 4, mosaic.cols / 4, CV_32FC3);
    for (int y = 0; y < rgb.rows; ++y) {
        cv::Vec3f* out = rgb.ptr<cv::Vec3f>(y);
        for (int x = 0; x < rgb.cols; ++x) out[x] = {0, 0, 0};
        for (int dy = 0; dy < 4; ++dy) {
            const float* row = mosaic.ptr<float>(4 * y + dy);
            const int* colour = channel[dy & 1];
            for (int x = 0; x < rgb.cols; ++x) {
                const float* tile = row + 4 * x;
                out[x][colour[0]] += tile[0] + tile[2];
                out[x][colour[1]] += tile[1] + tile[3];
            }
        }
        for (int x = 0; x < rgb.cols; ++x)
            for (int c = 0; c < 3; ++c) out[x][c] *= weight[c];
    }
    return rgb;
}

// (log G/R, log G/B) of a statistic; grey where a channel has nothing to say.
void putCue(WhiteBalanceCues& cues, int cue, const cv::Vec3d& statistic) {
    const bool usable = statistic[0] > 0 && statistic[1] > 0 && statistic[2] > 0 && std::isfinite(statistic[0] + statistic[1] + statistic[2]);
    cues.values[2 * cue] = usable ? std::log(statistic[1] / statistic[0]) : 0.0;
    cues.values[2 * cue + 1] = usable ? std::log(statistic[1] / statistic[2]) : 0.0;
}

// Natural log to 1.3e-4 (a histogram bin is 0.04 wide): the exponent bits plus a least-squares
// quartic for log2 of the mantissa, avoiding a libm call per contrast-histogram sample.
// x must be positive and finite.
inline float approximateLog(float x) {
    uint32_t bits = 0;
    std::memcpy(&bits, &x, sizeof bits);
    const int exponent = static_cast<int>(bits >> 23) - 127;
    bits = (bits & 0x007fffffu) | 0x3f800000u;  // the mantissa as a float in [1, 2)
    float mantissa = 0;
    std::memcpy(&mantissa, &bits, sizeof mantissa);
    const float m = mantissa - 1;
    const float log2OfMantissa = m * (1.4385454f + m * (-0.6780715f + m * (0.3236105f + m * -0.0842732f)));
    return (static_cast<float>(exponent) + log2OfMantissa) * 0.69314718f;
}

// A usable binned pixel, smoothed, and its local contrast.
struct Sample {
    cv::Vec3f value;
    cv::Vec3f edge;
};

// The log-chroma histograms of the pixels (their G/R, G/B) and of their contrast, each summing to 1.
std::array<cv::Mat, 2> chromaHistograms(const std::vector<float>& redChroma, const std::vector<float>& blueChroma,
                                        const std::vector<Sample>& samples, const ChromaGrid& grid) {
    const float last = static_cast<float>(grid.bins - 1), perBin = static_cast<float>(1 / grid.step);
    const float origin[2] = {static_cast<float>(grid.origin[0]), static_cast<float>(grid.origin[1])};
    auto bin = [&](float logChroma, int axis) {  // the nearest bin, without libm's round
        return static_cast<int>(std::clamp((logChroma - origin[axis]) * perBin, 0.0f, last) + 0.5f);
    };
    cv::Mat pixels = cv::Mat::zeros(grid.bins, grid.bins, CV_32FC1), contrast = pixels.clone();
    // Every sixth sample is plenty for the histograms (held-out error as with every third)
    // and keeps the estimate within the colour stages' 3 ms per 640x480 frame.
    constexpr std::size_t kStride = 6;
    for (std::size_t i = 0; i < redChroma.size(); i += kStride)
        pixels.at<float>(bin(std::log(redChroma[i]), 0), bin(std::log(blueChroma[i]), 1)) += 1;
    for (std::size_t i = 0; i < samples.size(); i += kStride) {
        const cv::Vec3f& e = samples[i].edge;
        if (e[0] > 0 && e[1] > 0 && e[2] > 0)
            contrast.at<float>(bin(approximateLog(e[1] / e[0]), 0), bin(approximateLog(e[1] / e[2]), 1)) += 1;
    }
    for (cv::Mat* counts : {&pixels, &contrast}) {
        const double total = cv::sum(*counts)[0];
        if (total > 0) *counts /= total;
    }
    return {pixels, contrast};
}

}  // namespace

double lightAngleDegrees(const std::array<double, 3>& gains, const std::array<double, 3>& trueGains) {
    const cv::Vec3d light(1 / gains[0], 1 / gains[1], 1 / gains[2]);
    const cv::Vec3d truth(1 / trueGains[0], 1 / trueGains[1], 1 / trueGains[2]);
    const double c = light.dot(truth) / (cv::norm(light) * cv::norm(truth));
    return std::acos(std::clamp(c, -1.0, 1.0)) * 180 / CV_PI;
}

WhiteBalanceCues measureWhiteBalanceCues(const cv::Mat& mosaic, const BayerFormat& format, const ChromaGrid& grid) {
    WhiteBalanceCues cues;
    const cv::Mat binned = binnedCameraRgb(mosaic, format);
    cv::Mat rgb, brightest, nearClipped;
    cv::blur(binned, rgb, {3, 3});
    // A clipped sample also spoils the smoothed pixels around it.
    cv::Mat channels[3];
    cv::split(binned, channels);
    cv::max(channels[0], channels[1], brightest);
    cv::max(brightest, channels[2], brightest);
    cv::dilate(brightest, nearClipped, cv::Mat());
    // Usable: above the noise floor, below clipping (a clipped channel hides the light's colour).
    constexpr float kDark = 0.01f, kClipped = 0.95f;
    std::vector<Sample> samples;
    samples.reserve(rgb.total());
    for (int y = 1; y + 1 < rgb.rows; ++y) {
        const cv::Vec3f* up = rgb.ptr<cv::Vec3f>(y - 1);
        const cv::Vec3f* row = rgb.ptr<cv::Vec3f>(y);
        const cv::Vec3f* down = rgb.ptr<cv::Vec3f>(y + 1);
        const float* clipped = nearClipped.ptr<float>(y);
        for (int x = 1; x + 1 < rgb.cols; ++x) {
            const cv::Vec3f p = row[x];
            if ((p[0] + p[1] + p[2]) / 3 < kDark || clipped[x] > kClipped) continue;
            Sample s{p, {}};
            for (int c = 0; c < 3; ++c)
                s.edge[c] = std::abs(row[x + 1][c] - row[x - 1][c]) + std::abs(down[x][c] - up[x][c]);
            samples.push_back(s);
        }
    }
    if (samples.size() < 16) return cues;
    const double n = static_cast<double>(samples.size());

    cv::Vec3d mean(0, 0, 0), fourth(0, 0, 0), edges(0, 0, 0);
    // Chroma as G/R and G/B: their logs are taken only where needed (log is monotonic, so the
    // log of the median ratio is the median log chroma), 2 libm calls per sample saved.
    std::vector<double> luma;
    std::vector<float> redChroma, blueChroma;
    luma.reserve(samples.size());
    redChroma.reserve(samples.size());
    blueChroma.reserve(samples.size());
    for (const Sample& s : samples) {
        for (int c = 0; c < 3; ++c) {
            mean[c] += s.value[c];
            const double v2 = static_cast<double>(s.value[c]) * s.value[c];
            fourth[c] += v2 * v2;
            edges[c] += s.edge[c];
        }
        luma.push_back((s.value[0] + s.value[1] + s.value[2]) / 3.0);
        if (s.value[0] > 0 && s.value[2] > 0 && s.value[1] > 0) {
            redChroma.push_back(s.value[1] / s.value[0]);
            blueChroma.push_back(s.value[1] / s.value[2]);
        }
    }
    // Sums divided once (a division per sample and channel was a fifth of the estimate's time).
    mean /= n, fourth /= n, edges /= n;
    putCue(cues, 0, mean);
    putCue(cues, 1, {std::pow(fourth[0], 0.25), std::pow(fourth[1], 0.25), std::pow(fourth[2], 0.25)});
    putCue(cues, 3, edges);

    std::vector<double> sorted = luma;
    const auto top = sorted.begin() + static_cast<std::ptrdiff_t>(0.95 * n);
    std::nth_element(sorted.begin(), top, sorted.end());
    const double brightLimit = *top;
    cv::Vec3d bright(0, 0, 0);
    for (std::size_t i = 0; i < samples.size(); ++i)
        if (luma[i] >= brightLimit) bright += cv::Vec3d(samples[i].value[0], samples[i].value[1], samples[i].value[2]);
    putCue(cues, 2, bright);

    // Grey world re-weighted: pixels far from grey under the current gains are coloured
    // objects, not the light.
    cv::Vec3d gains(mean[0] > 0 ? mean[1] / mean[0] : 1, 1, mean[2] > 0 ? mean[1] / mean[2] : 1);
    cv::Vec3d achromatic = mean;
    std::vector<double> inverseLuma(luma.size());
    for (std::size_t i = 0; i < luma.size(); ++i) inverseLuma[i] = 1.0 / std::max(luma[i], 1e-6);
    for (int iteration = 0; iteration < 3; ++iteration) {
        cv::Vec3d sum(0, 0, 0);
        for (std::size_t i = 0; i < samples.size(); ++i) {
            const cv::Vec3f& p = samples[i].value;
            const double r = p[0] * gains[0], g = p[1], b = p[2] * gains[2];
            const double chroma = (std::abs(r - g) + std::abs(b - g)) * inverseLuma[i];
            const double weight = 1.0 / (1.0 + 4.0 * chroma * chroma);
            sum += cv::Vec3d(weight * p[0], weight * p[1], weight * p[2]);
        }
        if (sum[0] <= 0 || sum[2] <= 0) break;
        achromatic = sum;
        gains = {sum[1] / sum[0], 1, sum[1] / sum[2]};
    }
    putCue(cues, 4, achromatic);
    // Before the median below reorders the two chroma lists apart.
    if (grid.bins > 0) cues.histograms = chromaHistograms(redChroma, blueChroma, samples, grid);
    cues.values[2 * 5] = redChroma.empty() ? 0.0 : std::log(median(redChroma));
    cues.values[2 * 5 + 1] = blueChroma.empty() ? 0.0 : std::log(median(blueChroma));
    return cues;
}

cv::Vec2d ChromaFilter::estimate(const std::array<cv::Mat, 2>& histograms, const cv::Vec2d& cueEstimate) const {
    if (histograms[0].empty()) return cueEstimate;
    cv::Mat score = bias.clone();
    for (std::size_t h = 0; h < 2; ++h) {
        cv::Mat part;
        cv::matchTemplate(histograms[h], filters[h], part, cv::TM_CCORR);
        score += part;
    }
    const int n = lights();
    const double spread = 2 * cueSigma * cueSigma;
    for (int a = 0; a < n; ++a)
        for (int b = 0; b < n; ++b) {
            const cv::Vec2d d = lightAt(a, b) - cueEstimate;
            score.at<float>(a, b) -= static_cast<float>(d.dot(d) / spread);
        }
    double highest = 0;
    cv::minMaxLoc(score, nullptr, &highest);
    double total = 0;
    cv::Vec2d mean(0, 0);
    for (int a = 0; a < n; ++a)
        for (int b = 0; b < n; ++b) {
            const double p = std::exp(score.at<float>(a, b) - highest);
            total += p;
            mean += p * lightAt(a, b);
        }
    return mean / total;
}

namespace {
// Throws std::invalid_argument naming what does not fit.
void checkFilter(const ChromaFilter& f) {
    const ChromaGrid& g = f.grid;
    if (!(g.bins > 0 && g.bins <= 512 && f.size > 0 && f.size <= g.bins))
        throw std::invalid_argument("white-balance model: the histogram needs 1 to 512 bins and a filter no larger");
    // Bounds a fitted model is far inside; beyond them scores would overflow to inf and NaN.
    if (!(g.step >= 1e-4 && g.step <= 10 && std::abs(g.origin[0]) <= 100 && std::abs(g.origin[1]) <= 100))
        throw std::invalid_argument("white-balance model: the histogram grid needs a step of 1e-4 to 10 and an origin within +-100");
    if (!(f.cueSigma >= 1e-3 && f.cueSigma <= 1e4))
        throw std::invalid_argument("white-balance model: the cue sigma must be 1e-3 to 1e4");
    constexpr double kLargest = 1e6;
    const auto bounded = [&](const cv::Mat& m, int side) {
        return m.type() == CV_32FC1 && m.rows == side && m.cols == side && cv::checkRange(m, true, nullptr, -kLargest, kLargest);
    };
    if (!bounded(f.filters[0], f.size) || !bounded(f.filters[1], f.size) || !bounded(f.bias, f.lights()))
        throw std::invalid_argument("white-balance model: a filter or the bias has the wrong size or a value beyond +-1e6");
}
}  // namespace

WhiteBalanceModel::WhiteBalanceModel(const Weights& weights, const cv::Vec2d& lowLogGain, const cv::Vec2d& highLogGain,
                                     std::optional<ChromaFilter> filter)
    : weights_(weights), low_(lowLogGain), high_(highLogGain), filter_(std::move(filter)) {
    if (filter_) checkFilter(*filter_);
    for (int i = 0; i < Weights::rows * Weights::cols; ++i)
        // Finite and bounded, so that no sum of weighted cues overflows into inf - inf.
        if (!(std::abs(weights_.val[i]) <= 1e6)) throw std::invalid_argument("white-balance model: a weight is not finite or beyond +-1e6");
    for (int c = 0; c < 2; ++c)
        if (!(std::abs(low_[c]) <= 10 && std::abs(high_[c]) <= 10 && low_[c] <= high_[c]))
            throw std::invalid_argument("white-balance model: the log gain range is empty, not finite or beyond +-10");
}

cv::Vec2d WhiteBalanceModel::cueEstimate(const WhiteBalanceCues& cues) const {
    cv::Vec2d logGains;
    for (int c = 0; c < 2; ++c) {
        double log = weights_(c, WhiteBalanceCues::kValues);
        for (int i = 0; i < WhiteBalanceCues::kValues; ++i) log += weights_(c, i) * cues.values[static_cast<std::size_t>(i)];
        logGains[c] = std::clamp(log, low_[c], high_[c]);
    }
    return logGains;
}

std::array<double, 3> WhiteBalanceModel::estimate(const WhiteBalanceCues& cues) const {
    cv::Vec2d logGains = cueEstimate(cues);
    if (filter_ && !cues.histograms[0].empty()) {
        if (cues.histograms[0].rows != filter_->grid.bins)
            throw std::invalid_argument("white-balance model: cues measured on another histogram grid");
        logGains = filter_->estimate(cues.histograms, logGains);
        for (int c = 0; c < 2; ++c) logGains[c] = std::clamp(logGains[c], low_[c], high_[c]);
    }
    return {std::exp(logGains[0]), 1, std::exp(logGains[1])};
}

namespace {
constexpr const char* kMagic = "stereoisp-awb 1";            // the cue fit alone
constexpr const char* kMagicWithFilter = "stereoisp-awb 2";  // and a histogram filter
}

void WhiteBalanceModel::save(const std::string& path, const std::string& comment) const {
    std::ofstream out(path);
    if (!out) throw std::runtime_error(path + ": cannot write");
    out.precision(17);
    out << (filter_ ? kMagicWithFilter : kMagic) << "\n";
    std::istringstream lines(comment);
    for (std::string line; std::getline(lines, line);) out << "# " << line << "\n";
    out << "cues";
    for (const char* name : WhiteBalanceCues::names()) out << " " << name;
    out << "\n";
    for (int c = 0; c < 2; ++c) {
        out << (c == 0 ? "red" : "blue");
        for (int i = 0; i <= WhiteBalanceCues::kValues; ++i) out << " " << weights_(c, i);
        out << "\n";
    }
    out << "range " << low_[0] << " " << high_[0] << " " << low_[1] << " " << high_[1] << "\n";
    if (filter_) {
        const ChromaFilter& f = *filter_;
        out << "histogram " << f.grid.origin[0] << " " << f.grid.origin[1] << " " << f.grid.step << " " << f.grid.bins
            << " " << f.size << " " << f.cueSigma << "\n";
        out.precision(9);
        auto rows = [&](const std::string& key, const cv::Mat& m) {
            for (int r = 0; r < m.rows; ++r) {
                out << key << " " << r;
                for (int c = 0; c < m.cols; ++c) out << " " << m.at<float>(r, c);
                out << "\n";
            }
        };
        rows("filter-pixels", f.filters[0]);
        rows("filter-edges", f.filters[1]);
        rows("bias", f.bias);
    }
    if (!out) throw std::runtime_error(path + ": write failed");
}

WhiteBalanceModel WhiteBalanceModel::load(const std::string& path) {
    std::ifstream in(path);
    if (!in) throw std::runtime_error(path + ": cannot open the white-balance model");
    auto fail = [&](int line, const std::string& what) {
        return std::runtime_error(path + ":" + std::to_string(line) + ": " + what);
    };
    std::string text;
    int number = 1;
    if (!std::getline(in, text) || (text != kMagic && text != kMagicWithFilter))
        throw fail(number, std::string("not a white-balance model (expected '") + kMagic + "' or '" + kMagicWithFilter + "')");
    const bool withFilter = text == kMagicWithFilter;
    Weights weights;
    cv::Vec2d low, high;
    bool seen[4] = {false, false, false, false};
    std::optional<ChromaFilter> filter;
    int rowsSeen = 0, rowsNeeded = 0;
    while (std::getline(in, text)) {
        ++number;
        if (text.size() > 65536) throw fail(number, "line too long");
        if (text.empty() || text[0] == '#') continue;
        std::istringstream line(text);
        std::string key;
        line >> key;
        if (key == "cues") {
            for (const char* name : WhiteBalanceCues::names()) {
                std::string got;
                if (!(line >> got) || got != name) throw fail(number, std::string("cues differ from this build's (expected ") + name + ")");
            }
            seen[0] = true;
        } else if (key == "red" || key == "blue") {
            const int c = key == "red" ? 0 : 1;
            for (int i = 0; i <= WhiteBalanceCues::kValues; ++i)
                if (!(line >> weights(c, i))) throw fail(number, "expected " + std::to_string(WhiteBalanceCues::kValues + 1) + " weights");
            seen[1 + c] = true;
        } else if (key == "range") {
            if (!(line >> low[0] >> high[0] >> low[1] >> high[1])) throw fail(number, "expected four numbers");
            seen[3] = true;
        } else if (key == "histogram" && withFilter && !filter) {
            ChromaFilter f;
            if (!(line >> f.grid.origin[0] >> f.grid.origin[1] >> f.grid.step >> f.grid.bins >> f.size >> f.cueSigma))
                throw fail(number, "expected origin (2), step, bins, filter size and cue sigma");
            if (!(f.grid.bins > 0 && f.grid.bins <= 512 && f.size > 0 && f.size <= f.grid.bins))
                throw fail(number, "the histogram needs 1 to 512 bins and a filter no larger");
            for (auto& m : f.filters) m = cv::Mat(f.size, f.size, CV_32FC1, cv::Scalar(std::nanf("")));
            f.bias = cv::Mat(f.lights(), f.lights(), CV_32FC1, cv::Scalar(std::nanf("")));
            rowsNeeded = 2 * f.size + f.lights();
            filter = std::move(f);
        } else if ((key == "filter-pixels" || key == "filter-edges" || key == "bias") && filter) {
            cv::Mat& m = key == "bias" ? filter->bias : filter->filters[key == "filter-pixels" ? 0 : 1];
            int row = -1;
            if (!(line >> row) || row < 0 || row >= m.rows) throw fail(number, "expected a row number below " + std::to_string(m.rows));
            if (!std::isnan(m.at<float>(row, 0))) throw fail(number, key + " row " + std::to_string(row) + " given twice");
            for (int c = 0; c < m.cols; ++c)
                if (!(line >> m.at<float>(row, c)) || !std::isfinite(m.at<float>(row, c)))
                    throw fail(number, "expected " + std::to_string(m.cols) + " finite numbers");
            ++rowsSeen;
        } else {
            throw fail(number, "unknown key '" + key + "'");
        }
        std::string rest;
        if (line >> rest) throw fail(number, "unexpected '" + rest + "'");
    }
    for (bool s : seen)
        if (!s) throw std::runtime_error(path + ": incomplete white-balance model (needs cues, red, blue, range)");
    if (withFilter && (!filter || rowsSeen != rowsNeeded))
        throw std::runtime_error(path + ": incomplete histogram filter (needs histogram, then every filter and bias row)");
    try {
        return WhiteBalanceModel(weights, low, high, std::move(filter));
    } catch (const std::invalid_argument& e) {
        throw std::runtime_error(path + ": " + e.what());
    }
}

}  // namespace stereoisp
