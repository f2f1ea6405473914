#pragma once

#include <opencv2/core.hpp>

namespace stereoisp {

// Non-local means (Buades, Coll and Morel 2005) for one float channel: each sample becomes the
// weighted average of the samples at the offsets of its search window, weight exp(-d / h^2)
// with d the mean squared difference of the two patch x patch neighbourhoods (weights below
// 0.001 dropped, as in OpenCV's fastNlMeansDenoising; the sample itself weighs 1). Each pair
// of samples is weighed once for both ends (the weight is symmetric). `stride` > 1 keeps only
// the offsets whose both coordinates are multiples of it: stride 2 in an 11 x 11 window weighs
// 24 neighbours instead of 120, at a fifth of the cost, and still gives the matcher most of
// what the full window does (NOTES.md, session 26).
struct NonLocalMeansOptions {
    int patch = 5;    // odd
    int search = 11;  // odd
    int stride = 1;
};

// `image` CV_32FC1; `h` in the image's units (the noise's standard deviation works well for
// matching); h <= 0 returns a copy. Borders are reflected (BORDER_REFLECT_101). Throws
// std::invalid_argument for another type or even / non-positive sizes.
cv::Mat nonLocalMeans(const cv::Mat& image, float h, const NonLocalMeansOptions& options = {});

}  // namespace stereoisp
