#include "isp/network_input.h"

#include <cstring>

#include <opencv2/imgproc.hpp>

namespace stereoisp {

RggbAlignment rggbAlignment(const BayerFormat& format) {
    const PlaneOffset red = format.planeOffset(BayerPlane::R);
    return {red.x, red.y};
}

cv::Mat RggbAlignment::pad(const cv::Mat& image) const {
    if (!padLeft && !padTop) return image;
    cv::Mat out;
    cv::copyMakeBorder(image, out, padTop, padTop, padLeft, padLeft, cv::BORDER_REFLECT_101);
    return out;
}

cv::Mat RggbAlignment::crop(const cv::Mat& image, cv::Size original) const {
    return image(cv::Rect(padLeft, padTop, original.width, original.height));
}

namespace {

// sqrt(a * mu + b) per packed pixel, mu the 3x3 mean of the tile means; times `reduction`
// (the tile's mean of 1 / views) when given.
cv::Mat noiseSigma(const BayerPlanes& planes, const NoiseParams& noise, const cv::Mat* reduction) {
    cv::Mat mean = (planes[0] + planes[1] + planes[2] + planes[3]) * 0.25;
    cv::blur(mean, mean, {3, 3}, {-1, -1}, cv::BORDER_REFLECT_101);
    cv::max(mean, 0.0, mean);
    cv::Mat variance = mean * noise.a + noise.b;
    if (reduction) variance = variance.mul(*reduction);
    cv::Mat sigma;
    cv::sqrt(variance, sigma);
    return sigma;
}

}  // namespace

cv::Mat noiseLevelPlane(const BayerPlanes& planes, const NoiseParams& noise, const cv::Mat* views) {
    if (!views) return noiseSigma(planes, noise, nullptr);
    // Mean over the tile of 1 / views: the average variance reduction of its samples.
    cv::Mat inverse;
    cv::divide(1.0, *views, inverse, CV_32F);
    cv::Mat tile;
    cv::resize(inverse, tile, planes[0].size(), 0, 0, cv::INTER_AREA);
    return noiseSigma(planes, noise, &tile);
}

cv::Mat noiseLevelPlane(const BayerPlanes& planes, const NoiseParams& noise, const BayerPlanes& views) {
    cv::Mat tile(planes[0].size(), CV_32FC1);
    for (int y = 0; y < tile.rows; ++y) {
        const float* v0 = views[0].ptr<float>(y);
        const float* v1 = views[1].ptr<float>(y);
        const float* v2 = views[2].ptr<float>(y);
        const float* v3 = views[3].ptr<float>(y);
        float* out = tile.ptr<float>(y);
        for (int x = 0; x < tile.cols; ++x) out[x] = 0.25f * (1.f / v0[x] + 1.f / v1[x] + 1.f / v2[x] + 1.f / v3[x]);
    }
    return noiseSigma(planes, noise, &tile);
}

void NetworkInput::append(const cv::Mat& plane) {
    CV_Assert(plane.type() == CV_32FC1 && plane.rows == halfHeight && plane.cols == halfWidth);
    const std::size_t offset = data.size();
    data.resize(offset + plane.total());
    for (int y = 0; y < plane.rows; ++y)
        std::memcpy(data.data() + offset + static_cast<std::size_t>(y) * plane.cols, plane.ptr<float>(y),
                    sizeof(float) * plane.cols);
}

static const BayerFormat kRggb(BayerFormat::Order::RGGB, 16);

namespace {

// The four RGGB planes, then the noise plane.
NetworkInput singleViewInputOf(const BayerPlanes& planes, const cv::Mat& noiseLevel) {
    NetworkInput input{planes[0].rows, planes[0].cols, {}};
    input.data.reserve(5 * planes[0].total());
    for (const auto& plane : planes) input.append(plane);
    input.append(noiseLevel);
    return input;
}

}  // namespace

NetworkInput singleViewInput(const cv::Mat& rggbMosaic, const NoiseParams& noise, const cv::Mat* views) {
    const BayerPlanes planes = packPlanes(rggbMosaic, kRggb);
    return singleViewInputOf(planes, noiseLevelPlane(planes, noise, views));
}

NetworkInput singleViewInput(const BayerPlanes& planes, const NoiseParams& noise, const BayerPlanes& views) {
    return singleViewInputOf(planes, noiseLevelPlane(planes, noise, views));
}

namespace {

// Primary (or fused) planes, warped planes, noise plane, and the validity plane (the share of
// the tile's samples that are valid) when `warpedValid` is given.
NetworkInput stereoInputOf(const BayerPlanes& primary, const cv::Mat& rggbWarped, const cv::Mat& noiseLevel,
                           const cv::Mat* warpedValid) {
    const BayerPlanes warped = packPlanes(rggbWarped, kRggb);
    NetworkInput input{primary[0].rows, primary[0].cols, {}};
    input.data.reserve(10 * primary[0].total());
    for (const auto& plane : primary) input.append(plane);
    for (const auto& plane : warped) input.append(plane);
    input.append(noiseLevel);
    if (warpedValid) {
        cv::Mat valid, tile;
        warpedValid->convertTo(valid, CV_32F, 1.0 / 255.0);
        cv::resize(valid, tile, primary[0].size(), 0, 0, cv::INTER_AREA);
        input.append(tile);
    }
    return input;
}

}  // namespace

NetworkInput stereoViewInput(const cv::Mat& rggbPrimary, const cv::Mat& rggbWarped, const cv::Mat& warpedValid,
                             const NoiseParams& noise, bool validityPlane) {
    const BayerPlanes primary = packPlanes(rggbPrimary, kRggb);
    return stereoInputOf(primary, rggbWarped, noiseLevelPlane(primary, noise), validityPlane ? &warpedValid : nullptr);
}

NetworkInput fusedStereoInput(const BayerPlanes& fusedPlanes, const BayerPlanes& views, const cv::Mat& rggbWarped,
                              const cv::Mat& warpedValid, const NoiseParams& noise) {
    return stereoInputOf(fusedPlanes, rggbWarped, noiseLevelPlane(fusedPlanes, noise, views), &warpedValid);
}

cv::Mat rgbFromPlanar(const std::vector<float>& planar, int height, int width) {
    CV_Assert(planar.size() == 3u * height * width);
    std::vector<cv::Mat> channels;
    for (int c = 0; c < 3; ++c)
        channels.emplace_back(height, width, CV_32FC1, const_cast<float*>(planar.data()) + static_cast<std::size_t>(c) * height * width);
    cv::Mat rgb;
    cv::merge(channels, rgb);
    return rgb;
}

}  // namespace stereoisp
