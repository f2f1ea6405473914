#include "isp/classic.h"

#include <cmath>

#include <opencv2/imgproc.hpp>
#include <opencv2/photo.hpp>

namespace stereoisp {

int opencvBayerToRgbCode(BayerFormat::Order order, bool edgeAware) {
    switch (order) {
    case BayerFormat::Order::RGGB: return edgeAware ? cv::COLOR_BayerBG2RGB_EA : cv::COLOR_BayerBG2RGB;
    case BayerFormat::Order::BGGR: return edgeAware ? cv::COLOR_BayerRG2RGB_EA : cv::COLOR_BayerRG2RGB;
    case BayerFormat::Order::GRBG: return edgeAware ? cv::COLOR_BayerGB2RGB_EA : cv::COLOR_BayerGB2RGB;
    case BayerFormat::Order::GBRG: return edgeAware ? cv::COLOR_BayerGR2RGB_EA : cv::COLOR_BayerGR2RGB;
    }
    return cv::COLOR_BayerBG2RGB;
}

cv::Mat classicRestore(const cv::Mat& mosaic, const BayerFormat& format, const NoiseParams& noise) {
    cv::Mat mosaic16, rgb16;
    mosaic.convertTo(mosaic16, CV_16U, 65535.0);
    cv::demosaicing(mosaic16, rgb16, opencvBayerToRgbCode(format.order(), true));
    if (noise.isClean()) {
        cv::Mat out;
        rgb16.convertTo(out, CV_32FC3, 1.0 / 65535.0);
        return out;
    }
    cv::Mat rgb8;
    rgb16.convertTo(rgb8, CV_8UC3, 255.0 / 65535.0);
    // NLM's filter strength follows the noise at the image's mean level (8-bit units); the
    // factor 0.9 is a first choice, not tuned.
    const double sigma = 255.0 * std::sqrt(noise.variance(cv::mean(mosaic)[0]));
    const float h = static_cast<float>(0.9 * sigma);
    cv::Mat denoised;
    cv::fastNlMeansDenoisingColored(rgb8, denoised, h, h, 7, 21);
    cv::Mat out;
    denoised.convertTo(out, CV_32FC3, 1.0 / 255.0);
    return out;
}

}  // namespace stereoisp
