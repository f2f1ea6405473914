#pragma once
// Deterministic test images, so unit tests do not depend on files.

#include <random>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace stereoisp::fixtures {

// Smooth random colour texture in [0.05, 0.95], CV_32FC3: band-limited so that bilinear
// demosaicking and stereo matching behave as on natural images.
inline cv::Mat randomTexture(int width, int height, uint64_t seed, double blurSigma = 1.5) {
    cv::Mat noise(height, width, CV_32FC3);
    cv::RNG rng(seed);
    rng.fill(noise, cv::RNG::UNIFORM, cv::Scalar::all(0), cv::Scalar::all(1));
    cv::Mat smooth;
    cv::GaussianBlur(noise, smooth, {0, 0}, blurSigma);
    cv::normalize(smooth.reshape(1), smooth, 0.05, 0.95, cv::NORM_MINMAX);
    return smooth.reshape(3, height);
}

// The right view of `left` for a constant disparity d: right(x - d) = left(x).
inline cv::Mat shiftedRight(const cv::Mat& left, int d) {
    cv::Mat right(left.size(), left.type(), cv::Scalar::all(0.5));
    left(cv::Rect(d, 0, left.cols - d, left.rows)).copyTo(right(cv::Rect(0, 0, left.cols - d, left.rows)));
    return right;
}

}  // namespace stereoisp::fixtures
