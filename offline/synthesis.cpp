#include "offline/synthesis.h"

#include "isp/rectification.h"

#include "isp/mosaic.h"

namespace stereoisp {

cv::Mat cropToEven(const cv::Mat& image) {
    return image(cv::Rect(0, 0, image.cols & ~1, image.rows & ~1));
}

NoisyRawPair synthesiseRawPair(const cv::Mat& primaryRgb, const cv::Mat& secondaryRgb,
                               const BayerFormat& format, const NoiseCondition& condition,
                               std::mt19937_64& rng) {
    CV_Assert(primaryRgb.size() == secondaryRgb.size());
    NoisyRawPair pair;
    pair.primary = mosaicFromRgb(cropToEven(primaryRgb), format);
    pair.secondary = mosaicFromRgb(cropToEven(secondaryRgb), format);
    pair.noise = condition.paramsFor(cv::mean(pair.primary)[0]);
    addNoise(pair.primary, pair.noise, rng);
    addNoise(pair.secondary, pair.noise, rng);
    return pair;
}

LinearRawMetadata drawTunedSensorMetadata(const ColourTuning& tuning, std::mt19937_64& rng) {
    if (tuning.whitePoints.size() < 2) throw std::invalid_argument(tuning.source + ": has no white-point curve to draw lights from");
    const double lowMired = 1e6 / tuning.whitePoints.back().kelvin, highMired = 1e6 / tuning.whitePoints.front().kelvin;
    const double kelvin = 1e6 / std::uniform_real_distribution<double>(lowMired, highMired)(rng);
    const double across =
        std::uniform_real_distribution<double>(-tuning.transverseNegative, tuning.transversePositive + 1e-12)(rng);
    LinearRawMetadata metadata;
    metadata.cameraToSrgb = tuning.matrixAt(kelvin);
    metadata.rgbToCamera = metadata.cameraToSrgb.inv();
    std::normal_distribution<double> brightness(0.8, 0.1);
    const double rgbGain = 1.0 / brightness(rng);
    const auto gains = tuning.whiteBalanceAt(kelvin, across);
    metadata.whiteBalance = {gains[0] * rgbGain, rgbGain, gains[2] * rgbGain};
    return metadata;
}

LinearRawMetadata drawLinearRawMetadata(std::mt19937_64& rng) {
    // Brooks et al.'s four XYZ-to-camera matrices and the sRGB (D65) RGB-to-XYZ matrix.
    static const cv::Matx33d kXyzToCamera[4] = {
        {1.0234, -0.2969, -0.2266, -0.5625, 1.6328, -0.0469, -0.0703, 0.2188, 0.6406},
        {0.4913, -0.0541, -0.0202, -0.613, 1.3513, 0.2906, -0.1564, 0.2151, 0.7183},
        {0.838, -0.263, -0.0639, -0.2887, 1.0725, 0.2496, -0.0627, 0.1427, 0.5438},
        {0.6596, -0.2079, -0.0562, -0.4782, 1.3016, 0.1933, -0.097, 0.1581, 0.5181}};
    static const cv::Matx33d kRgbToXyz(0.4124564, 0.3575761, 0.1804375, 0.2126729, 0.7151522, 0.0721750, 0.0193339,
                                       0.1191920, 0.9503041);
    std::uniform_real_distribution<double> weight(1e-8, 1e8);
    cv::Matx33d xyzToCamera = cv::Matx33d::zeros();
    double total = 0;
    for (const auto& matrix : kXyzToCamera) {
        const double w = weight(rng);
        xyzToCamera += matrix * w;
        total += w;
    }
    xyzToCamera *= 1.0 / total;
    LinearRawMetadata metadata;
    metadata.rgbToCamera = xyzToCamera * kRgbToXyz;
    for (int r = 0; r < 3; ++r) {
        const double sum = metadata.rgbToCamera(r, 0) + metadata.rgbToCamera(r, 1) + metadata.rgbToCamera(r, 2);
        for (int c = 0; c < 3; ++c) metadata.rgbToCamera(r, c) /= sum;
    }
    metadata.cameraToSrgb = metadata.rgbToCamera.inv();
    std::normal_distribution<double> brightness(0.8, 0.1);
    const double rgbGain = 1.0 / brightness(rng);
    const double redGain = std::uniform_real_distribution<double>(1.9, 2.4)(rng);
    const double blueGain = std::uniform_real_distribution<double>(1.5, 1.9)(rng);
    metadata.whiteBalance = {redGain * rgbGain, rgbGain, blueGain * rgbGain};
    return metadata;
}

cv::Mat unprocessToLinear(const cv::Mat& srgb, const LinearRawMetadata& metadata) {
    CV_Assert(srgb.type() == CV_32FC3);
    const cv::Matx33f toCamera(metadata.rgbToCamera);
    const cv::Vec3f inverse(static_cast<float>(1 / metadata.whiteBalance[0]), static_cast<float>(1 / metadata.whiteBalance[1]),
                            static_cast<float>(1 / metadata.whiteBalance[2]));
    cv::Mat out(srgb.size(), CV_32FC3);
    for (int y = 0; y < srgb.rows; ++y) {
        const cv::Vec3f* in = srgb.ptr<cv::Vec3f>(y);
        cv::Vec3f* o = out.ptr<cv::Vec3f>(y);
        for (int x = 0; x < srgb.cols; ++x) {
            cv::Vec3f linear;
            for (int c = 0; c < 3; ++c) {
                const float tone = 0.5f - std::sin(std::asin(1.f - 2.f * std::clamp(in[x][c], 0.f, 1.f)) / 3.f);
                linear[c] = std::pow(std::max(tone, 1e-8f), 2.2f);
            }
            cv::Vec3f camera = toCamera * linear;
            // Highlights keep their gain towards 1, so bright areas do not clip to colour casts.
            const float grey = (camera[0] + camera[1] + camera[2]) / 3.f;
            const float mask = std::pow(std::max(grey - 0.9f, 0.f) / 0.1f, 2.f);
            for (int c = 0; c < 3; ++c) {
                const float gain = std::max(mask + (1.f - mask) * inverse[c], inverse[c]);
                o[x][c] = std::clamp(camera[c] * gain, 0.f, 1.f);
            }
        }
    }
    return out;
}

std::optional<LinearCondition> parseLinearCondition(const std::string& text) {
    if (text.size() < 2 || text[0] != 'L') return std::nullopt;
    if (text == "Lclean") return LinearCondition{text, 0, false};
    if (text == "LREAD") return LinearCondition{text, 0, true};
    const auto photons = NoiseCondition::parse(text.substr(1));
    if (!photons || photons->name()[0] != 'P') return std::nullopt;
    return LinearCondition{text, std::stod(text.substr(2)), false};
}

TunedLensShading lensOfTuning(const std::string& nameOrPath) {
    const ColourTuning tuning = readRaspberryPiTuning(findTuningFile(nameOrPath));
    if (!tuning.lensShading) throw std::runtime_error(tuning.source + ": the tuning has no rpi.alsc tables");
    return *tuning.lensShading;
}

void shadeThroughLens(cv::Mat& primary, cv::Mat& secondary, const cv::Mat& lensGains) {
    if (lensGains.empty()) return;
    cv::divide(primary, lensGains, primary);
    cv::divide(secondary, lensGains, secondary);
}

NoiseParams linearNoiseFor(const LinearCondition& condition, const cv::Mat& primaryMosaic, std::mt19937_64& rng) {
    if (condition.shotRead) {
        const double logShot = std::uniform_real_distribution<double>(std::log(1e-4), std::log(1.2e-2))(rng);
        const double logRead = 2.18 * logShot + 1.20 + std::normal_distribution<double>(0.0, 0.26)(rng);
        return {std::exp(logShot), std::exp(logRead)};
    }
    if (condition.photons > 0) return NoiseCondition::photons(condition.photons).paramsFor(cv::mean(primaryMosaic)[0]);
    return {};
}

UnrectifiedPair unrectifyPair(const cv::Mat& left, const cv::Mat& right, const cv::Mat& disparity, const StereoRig& rig) {
    const cv::Size canvas = rectifiedCanvas(rig);
    if (left.cols < canvas.width || left.rows < canvas.height)
        throw std::invalid_argument("scene of " + std::to_string(left.cols) + "x" + std::to_string(left.rows) +
                                    " is smaller than the rig's rectified canvas " + std::to_string(canvas.width) + "x" +
                                    std::to_string(canvas.height));
    const cv::Rect crop((left.cols - canvas.width) / 2, (left.rows - canvas.height) / 2, canvas.width, canvas.height);
    UnrectifiedPair out;
    out.rectifiedLeft = left(crop).clone();
    out.rectifiedRight = right(crop).clone();
    out.rectifiedDisparity = disparity(crop).clone();
    cv::Mat insideLeft, insideRight;
    out.left = nativeFromRectified(out.rectifiedLeft, rig, 0, false, &insideLeft);
    out.right = nativeFromRectified(out.rectifiedRight, rig, 1, false, &insideRight);
    cv::Mat known = out.rectifiedDisparity.clone();
    cv::patchNaNs(known, -1);
    out.disparity = nativeFromRectified(known, rig, 0, true);
    out.disparity.setTo(std::numeric_limits<float>::infinity(), (out.disparity < 0) | (insideLeft == 0));
    out.outsideShare = 1.0 - cv::countNonZero(insideLeft) / static_cast<double>(insideLeft.total());
    return out;
}

}  // namespace stereoisp
