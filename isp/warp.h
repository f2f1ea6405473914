#pragma once
#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/stereo_matcher.h"

namespace stereoisp {

struct WarpedView {
    cv::Mat mosaic;  // CV_32FC1, the secondary resampled onto the primary's pixel grid
    cv::Mat valid;   // CV_8UC1, 255 where the source pixel exists and the disparity is valid
    // CV_32FC1, noise variance of each warped sample relative to one raw sample: linear
    // interpolation at fraction t averages two samples, t^2 + (1-t)^2. Empty means 1.
    cv::Mat noiseScale;
    // CV_8UC1, 255 where the disparity used was measured, 0 where it was filled (see
    // Disparity::measured). Empty means all measured.
    cv::Mat measured;
};

// The disparity with occluded pixels marked invalid: primary pixels whose match in the
// secondary is hidden there by a nearer surface (one whose pixels land further left in the
// secondary although they lie further right in the primary). A backward warp would fetch
// the occluder's colour for them. `tolerance` (full-resolution pixels) keeps the sub-pixel
// jitter of an estimated disparity on slanted surfaces from reading as occlusion.
// Measured with ground-truth disparity at P10 (fused restorer): the gain over one view rose
// from +0.71 to +1.01 dB on Playtable and +1.16 to +1.32 dB on FlyingThings TEST/A, since
// Middlebury and FlyingThings give a disparity to occluded pixels too.
Disparity maskOccluded(const Disparity& disparity, float tolerance = 1.0f);

// Backward warp of the secondary mosaic onto the primary by the primary's disparity
// (occluded pixels masked first, see maskOccluded).
// Works per CFA plane: a red sample is interpolated only from red samples of the secondary,
// so colours never mix. Interpolation is linear along the row (the pair is rectified).
WarpedView warpToPrimary(const cv::Mat& secondaryMosaic, const Disparity& disparity,
                         const BayerFormat& format);

// The general form: `coordinates` (CV_32FC2, full-resolution pixels) says for each primary
// pixel where in the secondary mosaic its sample comes from; `valid` (CV_8UC1) where it has
// one, `measured` (optional) as in Disparity. Per CFA plane, bilinear in both directions.
WarpedView warpByCoordinates(const cv::Mat& secondaryMosaic, const cv::Mat& coordinates, const cv::Mat& valid,
                             const cv::Mat& measured, const BayerFormat& format);

// Disparity from a ground-truth map that may hold non-finite values (unknown).
Disparity disparityFromTruth(const cv::Mat& truth);

}  // namespace stereoisp
