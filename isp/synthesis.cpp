#include "isp/synthesis.h"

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

}  // namespace stereoisp
