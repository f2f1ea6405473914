#include "isp/synthesis.h"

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
