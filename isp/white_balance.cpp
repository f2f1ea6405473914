#include "isp/white_balance.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <vector>

#include <opencv2/imgproc.hpp>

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

double median(std::vector<double>& values) {
    if (values.empty()) return 0;
    auto middle = values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2);
    std::nth_element(values.begin(), middle, values.end());
    return *middle;
}

}  // namespace

WhiteBalanceCues measureWhiteBalanceCues(const cv::Mat& mosaic, const BayerFormat& format) {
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
    struct Sample {
        cv::Vec3f value;
        cv::Vec3f edge;
    };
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
    std::vector<double> luma, logRed, logBlue;
    luma.reserve(samples.size());
    for (const Sample& s : samples) {
        for (int c = 0; c < 3; ++c) {
            mean[c] += s.value[c] / n;
            const double v2 = static_cast<double>(s.value[c]) * s.value[c];
            fourth[c] += v2 * v2 / n;
            edges[c] += s.edge[c] / n;
        }
        luma.push_back((s.value[0] + s.value[1] + s.value[2]) / 3.0);
        if (s.value[0] > 0 && s.value[2] > 0 && s.value[1] > 0) {
            logRed.push_back(std::log(s.value[1] / s.value[0]));
            logBlue.push_back(std::log(s.value[1] / s.value[2]));
        }
    }
    putCue(cues, 0, mean);
    putCue(cues, 1, {std::pow(fourth[0], 0.25), std::pow(fourth[1], 0.25), std::pow(fourth[2], 0.25)});

    std::vector<double> sorted = luma;
    const auto top = sorted.begin() + static_cast<std::ptrdiff_t>(0.95 * n);
    std::nth_element(sorted.begin(), top, sorted.end());
    const double brightLimit = *top;
    cv::Vec3d bright(0, 0, 0);
    for (std::size_t i = 0; i < samples.size(); ++i)
        if (luma[i] >= brightLimit) bright += cv::Vec3d(samples[i].value[0], samples[i].value[1], samples[i].value[2]);
    putCue(cues, 2, bright);
    putCue(cues, 3, edges);

    // Grey world re-weighted: pixels far from grey under the current gains are coloured
    // objects, not the light.
    cv::Vec3d gains(mean[0] > 0 ? mean[1] / mean[0] : 1, 1, mean[2] > 0 ? mean[1] / mean[2] : 1);
    cv::Vec3d achromatic = mean;
    for (int iteration = 0; iteration < 3; ++iteration) {
        cv::Vec3d sum(0, 0, 0);
        for (std::size_t i = 0; i < samples.size(); ++i) {
            const cv::Vec3f& p = samples[i].value;
            const double r = p[0] * gains[0], g = p[1], b = p[2] * gains[2];
            const double chroma = (std::abs(r - g) + std::abs(b - g)) / std::max(luma[i], 1e-6);
            sum += cv::Vec3d(p[0], p[1], p[2]) / (1.0 + 4.0 * chroma * chroma);
        }
        if (sum[0] <= 0 || sum[2] <= 0) break;
        achromatic = sum;
        gains = {sum[1] / sum[0], 1, sum[1] / sum[2]};
    }
    putCue(cues, 4, achromatic);
    // The median chroma is already in log chroma.
    cues.values[2 * 5] = median(logRed);
    cues.values[2 * 5 + 1] = median(logBlue);
    return cues;
}

WhiteBalanceModel::WhiteBalanceModel(const Weights& weights, const cv::Vec2d& lowLogGain, const cv::Vec2d& highLogGain)
    : weights_(weights), low_(lowLogGain), high_(highLogGain) {
    for (int i = 0; i < Weights::rows * Weights::cols; ++i)
        if (!std::isfinite(weights_.val[i])) throw std::invalid_argument("white-balance model: a weight is not finite");
    for (int c = 0; c < 2; ++c)
        if (!std::isfinite(low_[c]) || !std::isfinite(high_[c]) || low_[c] > high_[c])
            throw std::invalid_argument("white-balance model: the gain range is empty or not finite");
}

std::array<double, 3> WhiteBalanceModel::estimate(const WhiteBalanceCues& cues) const {
    std::array<double, 3> gains{1, 1, 1};
    for (int c = 0; c < 2; ++c) {
        double log = weights_(c, WhiteBalanceCues::kValues);
        for (int i = 0; i < WhiteBalanceCues::kValues; ++i) log += weights_(c, i) * cues.values[static_cast<std::size_t>(i)];
        gains[c == 0 ? 0 : 2] = std::exp(std::clamp(log, low_[c], high_[c]));
    }
    return gains;
}

namespace {
constexpr const char* kMagic = "stereoisp-awb 1";
}

void WhiteBalanceModel::save(const std::string& path, const std::string& comment) const {
    std::ofstream out(path);
    if (!out) throw std::runtime_error(path + ": cannot write");
    out.precision(17);
    out << kMagic << "\n";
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
    if (!std::getline(in, text) || text != kMagic) throw fail(number, std::string("not a white-balance model (expected '") + kMagic + "')");
    Weights weights;
    cv::Vec2d low, high;
    bool seen[4] = {false, false, false, false};
    while (std::getline(in, text)) {
        ++number;
        if (text.size() > 4096) throw fail(number, "line too long");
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
        } else {
            throw fail(number, "unknown key '" + key + "'");
        }
        std::string rest;
        if (line >> rest) throw fail(number, "unexpected '" + rest + "'");
    }
    for (bool s : seen)
        if (!s) throw std::runtime_error(path + ": incomplete white-balance model (needs cues, red, blue, range)");
    try {
        return WhiteBalanceModel(weights, low, high);
    } catch (const std::invalid_argument& e) {
        throw std::runtime_error(path + ": " + e.what());
    }
}

}  // namespace stereoisp
