#include "isp/noise.h"

#include <cctype>
#include <cmath>
#include <cstdio>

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
    std::normal_distribution<double> gaussian(0.0, std::sqrt(params.b));
    for (int y = 0; y < mosaic.rows; ++y) {
        float* row = mosaic.ptr<float>(y);
        for (int x = 0; x < mosaic.cols; ++x) {
            double value = row[x];
            if (k > 0) {
                std::poisson_distribution<long> poisson(k * std::max(value, 0.0));
                value = static_cast<double>(poisson(rng)) / k;
            }
            if (params.b > 0) value += gaussian(rng);
            row[x] = static_cast<float>(value);
        }
    }
}

}  // namespace stereoisp
