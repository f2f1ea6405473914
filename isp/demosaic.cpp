#include "isp/demosaic.h"

#include <opencv2/imgproc.hpp>

#include "isp/mosaic.h"

namespace stereoisp {

cv::Mat demosaicBilinear(const cv::Mat& mosaic, const BayerFormat& format) {
    CV_Assert(mosaic.type() == CV_32FC1);
    // The classic bilinear kernels: a 3x3 tent reaches every missing red/blue site from its
    // 2 or 4 neighbours, and the cross reaches every missing green site from 4.
    const cv::Mat tent = (cv::Mat_<float>(3, 3) << 1, 2, 1, 2, 4, 2, 1, 2, 1) / 4.0f;
    const cv::Mat cross = (cv::Mat_<float>(3, 3) << 0, 1, 0, 1, 4, 1, 0, 1, 0) / 4.0f;

    cv::Mat samples = maskedMosaic(mosaic, format);
    cv::Mat ones(mosaic.size(), CV_32FC1, cv::Scalar(1.0f));
    cv::Mat mask = maskedMosaic(ones, format);
    std::vector<cv::Mat> sampleChannels, maskChannels, out(3);
    cv::split(samples, sampleChannels);
    cv::split(mask, maskChannels);
    for (int c = 0; c < 3; ++c) {
        const cv::Mat& kernel = c == 1 ? cross : tent;
        cv::Mat num, den;
        cv::filter2D(sampleChannels[c], num, CV_32F, kernel, {-1, -1}, 0, cv::BORDER_REFLECT_101);
        cv::filter2D(maskChannels[c], den, CV_32F, kernel, {-1, -1}, 0, cv::BORDER_REFLECT_101);
        cv::divide(num, den, out[c]);
    }
    cv::Mat rgb;
    cv::merge(out, rgb);
    return rgb;
}

}  // namespace stereoisp
