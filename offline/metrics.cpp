#include "offline/metrics.h"

#include <cmath>

#include <opencv2/imgproc.hpp>

namespace stereoisp {

static cv::Mat inner(const cv::Mat& image, int border) {
    CV_Assert(image.cols > 2 * border && image.rows > 2 * border);
    return image(cv::Rect(border, border, image.cols - 2 * border, image.rows - 2 * border));
}

static cv::Mat as8(const cv::Mat& image) { return image.type() == CV_8UC3 ? image : toRgb8(image); }

double psnr8(const cv::Mat& output, const cv::Mat& truth, int border) {
    CV_Assert(truth.type() == CV_8UC3 && output.size() == truth.size());
    cv::Mat a, b;
    inner(as8(output), border).convertTo(a, CV_64F);
    inner(truth, border).convertTo(b, CV_64F);
    cv::Mat diff = a - b;
    const cv::Scalar perChannel = cv::sum(diff.mul(diff));
    const double mse = (perChannel[0] + perChannel[1] + perChannel[2]) / (static_cast<double>(a.total()) * 3);
    if (mse <= 0) return 100.0;  // identical images; a finite cap keeps means defined
    return 10.0 * std::log10(255.0 * 255.0 / mse);
}

double ssim8(const cv::Mat& output, const cv::Mat& truth, int border) {
    CV_Assert(truth.type() == CV_8UC3 && output.size() == truth.size());
    const double c1 = (0.01 * 255) * (0.01 * 255), c2 = (0.03 * 255) * (0.03 * 255);
    std::vector<cv::Mat> xs, ys;
    cv::split(as8(output), xs);
    cv::split(truth, ys);
    auto gauss = [](const cv::Mat& in) {
        cv::Mat out;
        cv::GaussianBlur(in, out, {11, 11}, 1.5, 1.5, cv::BORDER_REFLECT);
        return out;
    };
    double sum = 0;
    for (int c = 0; c < 3; ++c) {  // single-channel maths: scalars add to every element
        cv::Mat x, y;
        xs[c].convertTo(x, CV_64F);
        ys[c].convertTo(y, CV_64F);
        const cv::Mat mx = gauss(x), my = gauss(y);
        const cv::Mat sxx = gauss(x.mul(x)) - mx.mul(mx);
        const cv::Mat syy = gauss(y.mul(y)) - my.mul(my);
        const cv::Mat sxy = gauss(x.mul(y)) - mx.mul(my);
        const cv::Mat num = (2 * mx.mul(my) + c1).mul(2 * sxy + c2);
        const cv::Mat den = (mx.mul(mx) + my.mul(my) + c1).mul(sxx + syy + c2);
        cv::Mat map;
        cv::divide(num, den, map);
        sum += cv::mean(inner(map, border))[0];
    }
    return sum / 3.0;
}

StereoScores scoreDisparity(const cv::Mat& disparity, const cv::Mat& valid, const cv::Mat& truth) {
    CV_Assert(disparity.type() == CV_32FC1 && valid.type() == CV_8UC1 && truth.type() == CV_32FC1 &&
              disparity.size() == truth.size() && valid.size() == truth.size());
    StereoScores scores;
    double errorSum = 0;
    long withOutput = 0, d1 = 0, bad2 = 0;
    for (int y = 0; y < truth.rows; ++y) {
        const float* gt = truth.ptr<float>(y);
        const float* d = disparity.ptr<float>(y);
        const uint8_t* ok = valid.ptr<uint8_t>(y);
        for (int x = 0; x < truth.cols; ++x) {
            if (!std::isfinite(gt[x]) || gt[x] <= 0.f) continue;
            ++scores.pixels;
            if (!ok[x]) {
                ++d1;
                ++bad2;
                continue;
            }
            ++withOutput;
            const double error = std::abs(static_cast<double>(d[x]) - gt[x]);
            errorSum += error;
            if (error > 3.0 && error > 0.05 * gt[x]) ++d1;
            if (error > 2.0) ++bad2;
        }
    }
    if (scores.pixels == 0) return scores;
    const double n = static_cast<double>(scores.pixels);
    scores.epe = withOutput ? errorSum / withOutput : 0;
    scores.d1 = 100.0 * d1 / n;
    scores.bad2 = 100.0 * bad2 / n;
    scores.density = 100.0 * withOutput / n;
    return scores;
}

}  // namespace stereoisp
