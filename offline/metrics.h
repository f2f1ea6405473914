#pragma once
// Quality measures exactly as PROTOCOL.md (v1) defines them: offline (eval, train, tests), never
// linked by the daemon.

#include <opencv2/core.hpp>

#include "isp/rgb8.h"  // the quantisation every score applies

namespace stereoisp {

constexpr int kPsnrBorder = 8;

// PSNR (dB, MAX 255) over all channels and pixels except `border` pixels on each side.
// `output` is CV_32FC3 (quantised to 8 bits first) or CV_8UC3; `truth` is CV_8UC3.
double psnr8(const cv::Mat& output, const cv::Mat& truth, int border = kPsnrBorder);
// Mean SSIM (Gaussian window 11, sigma 1.5) over channels, same border and quantisation.
double ssim8(const cv::Mat& output, const cv::Mat& truth, int border = kPsnrBorder);

struct StereoScores {
    double epe = 0;      // mean absolute error at pixels with GT, px
    double d1 = 0;       // % of GT pixels with error > 3 px and > 5 % of GT
    double bad2 = 0;     // % of GT pixels with error > 2 px
    double density = 0;  // % of GT pixels with an output disparity
    long pixels = 0;     // GT pixels counted
};

// Invalid outputs count as errors in D1 and bad2, and are left out of EPE.
StereoScores scoreDisparity(const cv::Mat& disparity, const cv::Mat& valid, const cv::Mat& truth);

}  // namespace stereoisp
