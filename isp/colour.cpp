#include "isp/colour.h"

#include <cmath>
#include <vector>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

namespace stereoisp {

cv::Mat whiteBalanceMosaic(const cv::Mat& mosaic, const BayerFormat& format, const std::array<double, 3>& gains) {
    CV_Assert(mosaic.type() == CV_32FC1);
    cv::Mat out(mosaic.size(), CV_32FC1);
    const float tile[2][2] = {{static_cast<float>(gains[static_cast<int>(format.colourAt(0, 0))]),
                               static_cast<float>(gains[static_cast<int>(format.colourAt(1, 0))])},
                              {static_cast<float>(gains[static_cast<int>(format.colourAt(0, 1))]),
                               static_cast<float>(gains[static_cast<int>(format.colourAt(1, 1))])}};
    for (int y = 0; y < mosaic.rows; ++y) {
        const float* in = mosaic.ptr<float>(y);
        float* o = out.ptr<float>(y);
        for (int x = 0; x < mosaic.cols; ++x) o[x] = in[x] * tile[y & 1][x & 1];
    }
    return out;
}

namespace {

// Gamma 1/2.2 then smoothstep, tabulated over s = sqrt(x): in s the curve is s^0.91, nearly a
// line, so linear interpolation in a 16384-entry table stays within 1e-5 of the formula (the
// formula itself, a pow per sample, made the colour stages 8 ms per 640x480 frame).
struct DisplayTone {
    static constexpr int kSize = 16384;
    std::vector<float> table;
    DisplayTone() : table(kSize + 1) {
        for (int i = 0; i <= kSize; ++i) {
            const double s = static_cast<double>(i) / kSize;
            const double v = std::pow(std::max(s * s, 1e-8), 1.0 / 2.2);
            table[static_cast<std::size_t>(i)] = static_cast<float>(3 * v * v - 2 * v * v * v);
        }
    }
    float operator()(float x) const {
        // Written so that NaN maps to black too: an index made from NaN reads anywhere (a
        // frame holding inf - inf crashed the benchmark).
        const float s = std::sqrt(x > 0.f ? std::min(x, 1.f) : 0.f) * kSize;
        const int i = std::min(static_cast<int>(s), kSize - 1);
        const float t = s - static_cast<float>(i);
        return table[static_cast<std::size_t>(i)] + t * (table[static_cast<std::size_t>(i) + 1] - table[static_cast<std::size_t>(i)]);
    }
};

}  // namespace

cv::Mat cameraToDisplay(const cv::Mat& cameraRgb, const cv::Matx33d& cameraToSrgb) {
    return cameraToDisplay(cameraRgb, cameraToSrgb, cv::Mat());
}

namespace {

// Gains, matrix and `transfer` in one pass over the frame, rows split across OpenCV's pool.
template <typename Transfer>
cv::Mat colourPass(const cv::Mat& cameraRgb, const cv::Matx33d& cameraToSrgb, const cv::Mat& gains, const Transfer& transfer) {
    CV_Assert(cameraRgb.type() == CV_32FC3);
    CV_Assert(gains.empty() || (gains.type() == CV_32FC3 && gains.size() == cameraRgb.size()));
    const cv::Matx33f m(cameraToSrgb);
    cv::Mat out(cameraRgb.size(), CV_32FC3);
    cv::parallel_for_(cv::Range(0, cameraRgb.rows), [&](const cv::Range& rows) {
        for (int y = rows.start; y < rows.end; ++y) {
            const float* in = cameraRgb.ptr<float>(y);
            const float* gain = gains.empty() ? nullptr : gains.ptr<float>(y);
            float* o = out.ptr<float>(y);
            for (int x = 0; x < 3 * cameraRgb.cols; x += 3) {
                float r = in[x], g = in[x + 1], b = in[x + 2];
                if (gain) r *= gain[x], g *= gain[x + 1], b *= gain[x + 2];
                o[x] = transfer(m(0, 0) * r + m(0, 1) * g + m(0, 2) * b);
                o[x + 1] = transfer(m(1, 0) * r + m(1, 1) * g + m(1, 2) * b);
                o[x + 2] = transfer(m(2, 0) * r + m(2, 1) * g + m(2, 2) * b);
            }
        }
    });
    return out;
}

}  // namespace

cv::Mat cameraToDisplay(const cv::Mat& cameraRgb, const cv::Matx33d& cameraToSrgb, const cv::Mat& gains) {
    static const DisplayTone tone;  // immutable after construction, shared by every thread
    return colourPass(cameraRgb, cameraToSrgb, gains, tone);
}

cv::Mat cameraToLinearSrgb(const cv::Mat& cameraRgb, const cv::Matx33d& cameraToSrgb, const cv::Mat& gains) {
    // Written so that NaN maps to black, as the tone does.
    return colourPass(cameraRgb, cameraToSrgb, gains, [](float v) { return v > 0.f ? std::min(v, 1.f) : 0.f; });
}

cv::Mat gammaEncode(const cv::Mat& linear) {
    cv::Mat clipped, out;
    cv::max(linear, 1e-8, clipped);
    cv::pow(clipped, 1.0 / 2.2, out);
    return out;
}

cv::Mat gammaDecode(const cv::Mat& encoded) {
    cv::Mat clipped, out;
    cv::max(encoded, 0.0, clipped);
    cv::pow(clipped, 2.2, out);
    return out;
}

NoiseParams noiseAfterGamma(const NoiseParams& linear, double meanSignal, double gain) {
    // y = (g x)^(1/2.2): dy/dx at the mean level m (of g x) is (1/2.2) m^(1/2.2 - 1) g, and
    // var(x) = a m / g + b there.
    const double m = std::max(meanSignal, 1e-4);
    const double slope = (1.0 / 2.2) * std::pow(m, 1.0 / 2.2 - 1.0);
    NoiseParams out;
    out.b = slope * slope * (gain * linear.a * m + gain * gain * linear.b);
    return out;
}

namespace {

cv::Vec3d srgbToLab(const cv::Vec3f& srgb) {
    auto linear = [](double c) { return c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4); };
    const double r = linear(std::clamp<double>(srgb[0], 0, 1)), g = linear(std::clamp<double>(srgb[1], 0, 1)),
                 b = linear(std::clamp<double>(srgb[2], 0, 1));
    const double X = (0.4124564 * r + 0.3575761 * g + 0.1804375 * b) / 0.95047;
    const double Y = 0.2126729 * r + 0.7151522 * g + 0.0721750 * b;
    const double Z = (0.0193339 * r + 0.1191920 * g + 0.9503041 * b) / 1.08883;
    auto f = [](double t) { return t > 216.0 / 24389.0 ? std::cbrt(t) : (24389.0 / 27.0 * t + 16.0) / 116.0; };
    return {116 * f(Y) - 16, 500 * (f(X) - f(Y)), 200 * (f(Y) - f(Z))};
}

}  // namespace

// Sharma, Wu and Dalal (2005).
double ciede2000(const cv::Vec3d& lab1, const cv::Vec3d& lab2) {
    const double L1 = lab1[0], a1 = lab1[1], b1 = lab1[2], L2 = lab2[0], a2 = lab2[1], b2 = lab2[2];
    const double C1 = std::hypot(a1, b1), C2 = std::hypot(a2, b2), Cm = (C1 + C2) / 2;
    const double G = 0.5 * (1 - std::sqrt(std::pow(Cm, 7) / (std::pow(Cm, 7) + std::pow(25.0, 7))));
    const double a1p = (1 + G) * a1, a2p = (1 + G) * a2;
    const double C1p = std::hypot(a1p, b1), C2p = std::hypot(a2p, b2);
    auto hue = [](double b, double a) {
        if (a == 0 && b == 0) return 0.0;
        double h = std::atan2(b, a) * 180 / CV_PI;
        return h < 0 ? h + 360 : h;
    };
    const double h1p = hue(b1, a1p), h2p = hue(b2, a2p);
    const double dLp = L2 - L1, dCp = C2p - C1p;
    double dhp = 0;
    if (C1p * C2p != 0) {
        dhp = h2p - h1p;
        if (dhp > 180) dhp -= 360;
        else if (dhp < -180) dhp += 360;
    }
    const double dHp = 2 * std::sqrt(C1p * C2p) * std::sin(dhp * CV_PI / 360);
    const double Lpm = (L1 + L2) / 2, Cpm = (C1p + C2p) / 2;
    double hpm = h1p + h2p;
    if (C1p * C2p != 0) {
        if (std::abs(h1p - h2p) <= 180) hpm = (h1p + h2p) / 2;
        else hpm = h1p + h2p < 360 ? (h1p + h2p + 360) / 2 : (h1p + h2p - 360) / 2;
    }
    const double rad = CV_PI / 180;
    const double T = 1 - 0.17 * std::cos((hpm - 30) * rad) + 0.24 * std::cos(2 * hpm * rad) +
                     0.32 * std::cos((3 * hpm + 6) * rad) - 0.20 * std::cos((4 * hpm - 63) * rad);
    const double dTheta = 30 * std::exp(-std::pow((hpm - 275) / 25, 2));
    const double Rc = 2 * std::sqrt(std::pow(Cpm, 7) / (std::pow(Cpm, 7) + std::pow(25.0, 7)));
    const double Sl = 1 + 0.015 * std::pow(Lpm - 50, 2) / std::sqrt(20 + std::pow(Lpm - 50, 2));
    const double Sc = 1 + 0.045 * Cpm, Sh = 1 + 0.015 * Cpm * T;
    const double Rt = -std::sin(2 * dTheta * rad) * Rc;
    return std::sqrt(std::pow(dLp / Sl, 2) + std::pow(dCp / Sc, 2) + std::pow(dHp / Sh, 2) + Rt * (dCp / Sc) * (dHp / Sh));
}

double meanCiede2000(const cv::Mat& srgbA, const cv::Mat& srgbB) {
    CV_Assert(srgbA.type() == CV_32FC3 && srgbB.type() == CV_32FC3 && srgbA.size() == srgbB.size());
    double sum = 0;
    for (int y = 0; y < srgbA.rows; ++y)
        for (int x = 0; x < srgbA.cols; ++x)
            sum += ciede2000(srgbToLab(srgbA.at<cv::Vec3f>(y, x)), srgbToLab(srgbB.at<cv::Vec3f>(y, x)));
    return sum / static_cast<double>(srgbA.total());
}

}  // namespace stereoisp
