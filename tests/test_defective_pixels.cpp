// Defective pixel correction: hot and dead samples are found and replaced; noise, fine
// texture and thin lines are left as they are.
#include <cstdio>
#include <random>

#include <opencv2/imgproc.hpp>

#include <gtest/gtest.h>

#include "isp/defective_pixels.h"
#include "isp/demosaic.h"
#include "isp/mosaic.h"
#include "isp/noise.h"
#include "offline/metrics.h"
#include "test_images.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;

namespace {

const BayerFormat kFormat(BayerFormat::Order::GRBG, 12);
const NoiseParams kNoise{1e-3, 1e-5};  // a sensor at moderate gain: 1000 electrons at white

}  // namespace

TEST(DefectivePixels, HotAndDeadSamplesAreReplacedAndTheRestIsLeftAlone) {
    const cv::Mat rgb = randomTexture(320, 240, 17);  // fine colour texture, 0.05-0.95
    const cv::Mat clean = mosaicFromRgb(rgb, kFormat);
    std::mt19937_64 rng(4);
    cv::Mat noisy = clean.clone();
    addNoise(noisy, kNoise, rng);

    // Noise and texture alone: almost nothing is touched (a peak of this texture, finer than
    // most lenses draw, passes a sample now and then: 8 of 76800 when this was written).
    cv::Mat untouched = noisy.clone();
    const int falseAlarms = correctDefectivePixels(untouched, kFormat, kNoise);
    EXPECT_LE(falseAlarms, 16) << "of " << noisy.total() << " samples";

    // 300 hot samples (stuck near white, or half a white brighter than the scene) and 100 dead.
    cv::Mat defective = noisy.clone();
    std::uniform_int_distribution<int> column(0, noisy.cols - 1), row(0, noisy.rows - 1);
    int injected = 0;
    for (int k = 0; k < 400; ++k) {
        const int x = column(rng), y = row(rng);
        float& v = defective.at<float>(y, x);
        if (k < 300) v = k % 2 ? 1.0f : std::min(1.0f, clean.at<float>(y, x) + 0.5f);
        else v = clean.at<float>(y, x) > 0.25f ? 0.0f : v;
        injected += v != noisy.at<float>(y, x);
    }
    cv::Mat corrected = defective.clone();
    const int replaced = correctDefectivePixels(corrected, kFormat, kNoise);
    int missed = 0;
    for (int y = 0; y < noisy.rows; ++y)
        for (int x = 0; x < noisy.cols; ++x)
            if (defective.at<float>(y, x) != noisy.at<float>(y, x) && corrected.at<float>(y, x) == defective.at<float>(y, x))
                ++missed;
    EXPECT_LE(missed, injected / 20) << "of " << injected << " defects";
    EXPECT_LE(replaced, injected + falseAlarms + 4);
    const cv::Mat truth = toRgb8(rgb);
    const double before = psnr8(demosaicBilinear(defective, kFormat), truth);
    const double after = psnr8(demosaicBilinear(corrected, kFormat), truth);
    const double none = psnr8(demosaicBilinear(noisy, kFormat), truth);
    std::printf("  bilinear demosaic: %.2f dB with %d defects, %.2f after correcting %d samples, %.2f without "
                "defects (%d false alarms there)\n", before, injected, after, replaced, none, falseAlarms);
    EXPECT_GT(after, before + 2);
    EXPECT_GT(after, none - 0.3);
}

// Lines one pixel wide, as a sharp lens draws them (its blur a third of a pixel), upright and
// slanted: where a same-colour neighbour along the line is missed, the adjacent samples of the
// other colours still see the light.
TEST(DefectivePixels, AThinLineIsDetailNotADefect) {
    cv::Mat rgb(96, 128, CV_32FC3, cv::Scalar::all(0.2));
    cv::line(rgb, {64, 0}, {64, 95}, cv::Scalar::all(0.9), 1, cv::LINE_AA);
    cv::line(rgb, {10, 10}, {110, 80}, cv::Scalar::all(0.95), 1, cv::LINE_AA);
    cv::line(rgb, {5, 90}, {120, 5}, cv::Scalar::all(0.6), 1, cv::LINE_AA);
    cv::GaussianBlur(rgb, rgb, {0, 0}, 0.33);
    cv::Mat mosaic = mosaicFromRgb(rgb, kFormat);
    EXPECT_EQ(correctDefectivePixels(mosaic, kFormat, kNoise), 0);
}
