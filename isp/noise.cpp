#include "isp/noise.h"

#include <cctype>
#include <cmath>
#include <algorithm>
#include <cstdio>
#include <stdexcept>

namespace stereoisp {

std::optional<NoiseCondition> NoiseCondition::parse(const std::string& text) {
    if (text == "clean" || text == "CLEAN") return clean();
    if (text.size() < 2) return std::nullopt;
    const char kind = static_cast<char>(std::toupper(static_cast<unsigned char>(text[0])));
    char* end = nullptr;
    const double value = std::strtod(text.c_str() + 1, &end);
    if (end == text.c_str() + 1 || *end != '\0' || !(value > 0) || !std::isfinite(value))
        return std::nullopt;
    if (kind == 'P') return photons(value);
    if (kind == 'G') return gaussian(value);
    return std::nullopt;
}

static std::string formatNumber(double value) {
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%g", value);
    return buffer;
}

NoiseCondition NoiseCondition::photons(double alpha) {
    NoiseCondition condition;
    condition.name_ = "P" + formatNumber(alpha);
    condition.photons_ = alpha;
    return condition;
}

NoiseCondition NoiseCondition::gaussian(double sigma255) {
    NoiseCondition condition;
    condition.name_ = "G" + formatNumber(sigma255);
    condition.sigma_ = sigma255 / 255.0;
    return condition;
}

NoiseCondition NoiseCondition::doubledPhotons() const {
    if (photons_ > 0) return photons(photons_ * 2);
    if (sigma_ > 0) return gaussian(sigma_ * 255.0 / std::sqrt(2.0));
    return *this;
}

NoiseParams NoiseCondition::paramsFor(double meanSignal) const {
    NoiseParams params;
    if (photons_ > 0 && meanSignal > 0) params.a = meanSignal / photons_;  // a = 1 / k
    params.b = sigma_ * sigma_;
    return params;
}

void addNoise(cv::Mat& mosaic, const NoiseParams& params, std::mt19937_64& rng) {
    CV_Assert(mosaic.type() == CV_32FC1);
    if (params.isClean()) return;
    const double k = params.a > 0 ? 1.0 / params.a : 0.0;
    std::normal_distribution<double> gaussian(0.0, std::sqrt(params.b)), unit(0.0, 1.0);
    // Beyond this many expected photons a sample's shot noise is drawn as a Gaussian.
    constexpr double kPoissonLimit = 1e7;
    for (int y = 0; y < mosaic.rows; ++y) {
        float* row = mosaic.ptr<float>(y);
        for (int x = 0; x < mosaic.cols; ++x) {
            double value = row[x];
            if (k > 0) {
                const double expected = k * std::max(value, 0.0);
                if (expected < kPoissonLimit) {
                    std::poisson_distribution<long> poisson(expected);
                    value = static_cast<double>(poisson(rng)) / k;
                } else {
                    // As good as exact this far out, and libstdc++'s Poisson sampler all but
                    // stalls on means near 1e19 (a training draw of nearly no noise on a dark
                    // patch stopped a training run for minutes).
                    value += std::sqrt(expected) * unit(rng) / k;
                }
            }
            if (params.b > 0) value += gaussian(rng);
            row[x] = static_cast<float>(value);
        }
    }
}

namespace {

// Weighted least squares for variance = a * mean + b over the brightness bins' averages.
NoiseFit fitBins(const std::vector<double>& count, const std::vector<double>& meanSum,
                 const std::vector<double>& varianceSum, const std::vector<bool>& use) {
    const int kBins = static_cast<int>(count.size());
    double sw = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
    NoiseFit fit;
    for (int i = 0; i < kBins; ++i) {
        if (!use[i]) continue;
        const double w = count[i], xm = meanSum[i] / count[i], yv = varianceSum[i] / count[i];
        sw += w;
        sx += w * xm;
        sy += w * yv;
        sxx += w * xm * xm;
        sxy += w * xm * yv;
        ++fit.bins;
    }
    if (fit.bins == 0)
        throw std::invalid_argument("noise fit: no brightness level held enough pixels clear of clipping");
    const double spread = sw * sxx - sx * sx;
    if (fit.bins >= 2 && spread > 1e-12 * sw * sw) {
        fit.params.a = std::max(0.0, (sw * sxy - sx * sy) / spread);
        fit.params.b = std::max(0.0, (sy - fit.params.a * sx) / sw);
    } else {
        fit.params.b = sy / sw;  // one brightness only: signal-independent noise is all it shows
    }
    double residual = 0;
    for (int i = 0; i < kBins; ++i) {
        if (!use[i]) continue;
        const double r = varianceSum[i] / count[i] - fit.params.variance(meanSum[i] / count[i]);
        residual += count[i] * r * r;
    }
    fit.rms = std::sqrt(residual / sw);
    return fit;
}

}  // namespace

NoiseFit fitNoiseModel(const std::vector<cv::Mat>& frames) {
    if (frames.size() < 2) throw std::invalid_argument("a noise fit needs at least 2 frames of a still scene");
    for (const auto& frame : frames)
        if (frame.type() != CV_32FC1 || frame.size() != frames[0].size())
            throw std::invalid_argument("noise fit: every frame must be a normalised mosaic of one size");
    cv::Mat sum = cv::Mat::zeros(frames[0].size(), CV_64FC1), sumOfSquares = sum.clone();
    for (const auto& frame : frames) {
        cv::Mat f;
        frame.convertTo(f, CV_64F);
        sum += f;
        sumOfSquares += f.mul(f);
    }
    const double n = static_cast<double>(frames.size());
    const cv::Mat mean = sum / n;
    const cv::Mat variance = (sumOfSquares - sum.mul(sum) / n) / (n - 1.0);  // unbiased

    constexpr int kBins = 64;
    std::vector<double> count(kBins, 0.0), meanSum(kBins, 0.0), varianceSum(kBins, 0.0);
    for (int y = 0; y < mean.rows; ++y)
        for (int x = 0; x < mean.cols; ++x) {
            const double m = mean.at<double>(y, x);
            if (m <= 0.0 || m >= 1.0) continue;  // clipped or black: not on the model
            const int bin = std::min(kBins - 1, static_cast<int>(m * kBins));
            count[bin] += 1.0;
            meanSum[bin] += m;
            varianceSum[bin] += variance.at<double>(y, x);
        }
    // Samples clip at the sensor's black and white levels, which shrinks the variance near
    // them (at 10 photons, white clipping halves it at 0.9): only brightness levels whose
    // spread (2.5 sigma) stays inside the range the frames reach take part.
    double lowest = 0, highest = 0;
    for (const auto& frame : frames) {
        double lo = 0, hi = 0;
        cv::minMaxLoc(frame, &lo, &hi);
        lowest = std::min(lowest, lo);
        highest = std::max(highest, hi);
    }
    constexpr double kMinimumPixels = 50.0;
    std::vector<bool> use(kBins, false);
    for (int i = 0; i < kBins; ++i) {
        if (count[i] < kMinimumPixels) continue;
        const double m = meanSum[i] / count[i], spread = 2.5 * std::sqrt(std::max(0.0, varianceSum[i] / count[i]));
        use[i] = m - spread > lowest && m + spread < highest;
    }
    return fitBins(count, meanSum, varianceSum, use);
}

NoiseFit estimateNoiseFromGreens(const cv::Mat& mosaic, const BayerFormat& format) {
    if (mosaic.type() != CV_32FC1 || mosaic.rows < 8 || mosaic.cols < 8)
        throw std::invalid_argument("single-frame noise estimate: needs a normalised mosaic of at least 8x8");
    // The two greens of a 2x2 block lie on a diagonal: (0,0)-(1,1) or (1,0)-(0,1).
    const bool onMainDiagonal = format.colourAt(0, 0) == CfaColour::Green;
    const int gx = onMainDiagonal ? 0 : 1, gy = 0, ox = onMainDiagonal ? 1 : 0, oy = 1;
    constexpr int kBins = 64;
    std::vector<std::vector<float>> differences(kBins);
    std::vector<double> count(kBins, 0.0), meanSum(kBins, 0.0);
    double lowest = 0, highest = 0;
    cv::minMaxLoc(mosaic, &lowest, &highest);
    for (int y = 0; y + 1 < mosaic.rows; y += 2)
        for (int x = 0; x + 1 < mosaic.cols; x += 2) {
            const float a = mosaic.at<float>(y + gy, x + gx), b = mosaic.at<float>(y + oy, x + ox);
            const double m = 0.5 * (a + b);
            if (m <= 0.0 || m >= 1.0) continue;
            const int bin = std::min(kBins - 1, static_cast<int>(m * kBins));
            differences[bin].push_back(a - b);
            count[bin] += 1.0;
            meanSum[bin] += m;
        }
    // Per bin the variance of one sample from the lower quartile of the absolute differences:
    // texture only ever widens them, so the flattest quarter says most about the noise. For
    // a Gaussian difference of spread s, that quartile is 0.3186 s; var(a - b) = 2 sigma^2.
    std::vector<double> varianceSum(kBins, 0.0);
    std::vector<bool> use(kBins, false);
    for (int i = 0; i < kBins; ++i) {
        if (count[i] < 50.0) continue;
        auto& d = differences[i];
        for (float& v : d) v = std::abs(v);
        std::nth_element(d.begin(), d.begin() + d.size() / 4, d.end());
        const double sigmaOfDifference = d[d.size() / 4] / 0.3186;
        const double variance = 0.5 * sigmaOfDifference * sigmaOfDifference;
        varianceSum[i] = variance * count[i];
        const double m = meanSum[i] / count[i], spread = 2.5 * std::sqrt(variance);
        use[i] = m - spread > lowest && m + spread < highest;
    }
    return fitBins(count, meanSum, varianceSum, use);
}

GainNoiseModel GainNoiseModel::fromMeasurement(const NoiseParams& measured, double gain, double readAfterGain) {
    if (!(gain > 0)) throw std::invalid_argument("the gain of a noise measurement must be positive");
    if (readAfterGain < 0 || readAfterGain > measured.b)
        throw std::invalid_argument("the read noise after the gain stage must lie within 0 and the measured read noise");
    return {measured.a / gain, (measured.b - readAfterGain) / (gain * gain), readAfterGain};
}

GainNoiseFit fitGainNoiseModel(const std::vector<std::pair<double, NoiseParams>>& perGain) {
    std::vector<double> gains;
    for (const auto& [gain, params] : perGain) {
        if (!(gain > 0) || !std::isfinite(gain)) throw std::invalid_argument("a noise fit's gain must be positive");
        if (std::find(gains.begin(), gains.end(), gain) == gains.end()) gains.push_back(gain);
    }
    if (gains.size() < 2) throw std::invalid_argument("fitting the noise across gain needs fits at two or more gains");
    GainNoiseFit fit;
    // a = k g: k = sum(a g) / sum(g^2).
    double ag = 0, gg = 0;
    for (const auto& [g, p] : perGain) ag += p.a * g, gg += g * g;
    fit.model.shotPerGain = std::max(0.0, ag / gg);
    // b = u g^2 + v: the normal equations of two unknowns; a negative part is dropped and the
    // other refitted alone.
    double s4 = 0, s2 = 0, n = 0, bg2 = 0, bsum = 0;
    for (const auto& [g, p] : perGain) {
        const double g2 = g * g;
        s4 += g2 * g2, s2 += g2, n += 1, bg2 += p.b * g2, bsum += p.b;
    }
    const double det = s4 * n - s2 * s2;
    double u = (bg2 * n - s2 * bsum) / det, v = (s4 * bsum - s2 * bg2) / det;
    if (v < 0) u = bg2 / s4, v = 0;
    if (u < 0) u = 0, v = bsum / n;
    fit.model.readBeforeGain = u;
    fit.model.readAfterGain = std::max(0.0, v);
    double shotResidual = 0, readResidual = 0, shotMean = 0, readMean = 0;
    for (const auto& [g, p] : perGain) {
        const NoiseParams predicted = fit.model.at(g);
        shotResidual += (p.a - predicted.a) * (p.a - predicted.a), readResidual += (p.b - predicted.b) * (p.b - predicted.b);
        shotMean += p.a / n, readMean += p.b / n;
    }
    fit.rmsShot = shotMean > 0 ? std::sqrt(shotResidual / n) / shotMean : 0;
    fit.rmsRead = readMean > 0 ? std::sqrt(readResidual / n) / readMean : 0;
    return fit;
}

NoiseParams noiseOfMode(const NoiseParams& fullResolution, const SensorArea& area, const cv::Size& frameSize) {
    const double binned = std::max(1.0, static_cast<double>(area.crop.width) / frameSize.width) *
                          std::max(1.0, static_cast<double>(area.crop.height) / frameSize.height);
    return {fullResolution.a / binned, fullResolution.b / binned};
}

NoiseParams noiseFollowing(const NoiseParams& other, const NoiseParams& referenceThen, const NoiseParams& referenceNow) {
    auto follow = [](double part, double then, double now) { return then > 0 ? part * now / then : part; };
    return {follow(other.a, referenceThen.a, referenceNow.a), follow(other.b, referenceThen.b, referenceNow.b)};
}

}  // namespace stereoisp
