#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include <opencv2/core.hpp>

#include "isp/nonlocal_means.h"

using namespace stereoisp;

namespace {

// Non-local means as its definition reads, one sample at a time, with std::exp.
cv::Mat directNonLocalMeans(const cv::Mat& image, float h, const NonLocalMeansOptions& options) {
    const int t = options.patch / 2, r = options.search / 2, pad = t + r;
    cv::Mat padded;
    cv::copyMakeBorder(image, padded, pad, pad, pad, pad, cv::BORDER_REFLECT_101);
    cv::Mat out(image.size(), CV_32FC1);
    for (int y = 0; y < image.rows; ++y)
        for (int x = 0; x < image.cols; ++x) {
            double sum = 0, weights = 0;
            for (int dy = -r; dy <= r; ++dy)
                for (int dx = -r; dx <= r; ++dx) {
                    if (dx % options.stride != 0 || dy % options.stride != 0) continue;
                    double distance = 0;
                    for (int ky = -t; ky <= t; ++ky)
                        for (int kx = -t; kx <= t; ++kx) {
                            const double d = padded.at<float>(y + pad + ky, x + pad + kx) -
                                             padded.at<float>(y + pad + dy + ky, x + pad + dx + kx);
                            distance += d * d;
                        }
                    distance /= options.patch * options.patch;
                    double weight = std::exp(-distance / (h * h));
                    if (weight < 0.001) weight = 0;
                    sum += weight * padded.at<float>(y + pad + dy, x + pad + dx);
                    weights += weight;
                }
            out.at<float>(y, x) = static_cast<float>(sum / weights);
        }
    return out;
}

cv::Mat structuredImage(int width, int height, uint64_t seed) {
    cv::Mat image(height, width, CV_32FC1);
    cv::RNG rng(seed);
    for (int y = 0; y < height; ++y)
        for (int x = 0; x < width; ++x)
            image.at<float>(y, x) = (x < width / 2 ? 0.3f : 0.7f) + 0.1f * std::sin(0.7f * y) +
                                    static_cast<float>(rng.gaussian(0.05));
    return image;
}

}  // namespace

TEST(NonLocalMeans, AgreesWithTheDefinitionComputedSampleBySample) {
    const cv::Mat image = structuredImage(23, 19, 7);
    for (const NonLocalMeansOptions options : {NonLocalMeansOptions{3, 7, 1}, NonLocalMeansOptions{5, 11, 2},
                                               NonLocalMeansOptions{9, 5, 1}}) {
        const cv::Mat fast = nonLocalMeans(image, 0.08f, options);
        const cv::Mat direct = directNonLocalMeans(image, 0.08f, options);
        // The fast weights approximate exp within 2.3 % near the cut-off: far below the signal's 0.4 step.
        EXPECT_LT(cv::norm(fast, direct, cv::NORM_INF), 3e-3)
            << "patch " << options.patch << ", search " << options.search << ", stride " << options.stride;
    }
}

TEST(NonLocalMeans, RemovesNoiseAndKeepsAnEdge) {
    cv::Mat clean(64, 64, CV_32FC1, cv::Scalar(0.3f));
    clean.colRange(32, 64).setTo(0.7f);
    cv::Mat noise(clean.size(), CV_32FC1);
    cv::RNG rng(11);
    rng.fill(noise, cv::RNG::NORMAL, 0.0, 0.05);
    const cv::Mat noisy = clean + noise;
    const cv::Mat denoised = nonLocalMeans(noisy, 0.075f, {5, 11, 2});
    const double noisyError = cv::norm(noisy, clean, cv::NORM_L2SQR), denoisedError = cv::norm(denoised, clean, cv::NORM_L2SQR);
    EXPECT_LT(denoisedError, 0.2 * noisyError) << noisyError << " -> " << denoisedError;
    // Next to the edge the patches on the other side do not match: no blur across it.
    EXPECT_NEAR(cv::mean(denoised.col(31))[0], 0.3, 0.02);
    EXPECT_NEAR(cv::mean(denoised.col(32))[0], 0.7, 0.02);
}

TEST(NonLocalMeans, NoStrengthKeepsTheImageAndBadSizesAreRefused) {
    const cv::Mat image = structuredImage(16, 12, 3);
    EXPECT_EQ(cv::norm(nonLocalMeans(image, 0.f), image, cv::NORM_INF), 0.0);
    EXPECT_THROW(nonLocalMeans(image, 0.1f, {4, 11, 1}), std::invalid_argument);
    EXPECT_THROW(nonLocalMeans(image, 0.1f, {5, 0, 1}), std::invalid_argument);
    EXPECT_THROW(nonLocalMeans(image, 0.1f, {5, 11, 0}), std::invalid_argument);
    cv::Mat bytes;
    image.convertTo(bytes, CV_8U, 255.0);
    EXPECT_THROW(nonLocalMeans(bytes, 10.f), std::invalid_argument);
}
