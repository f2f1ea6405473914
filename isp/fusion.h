#pragma once
// View fusion: the secondary, warped onto the primary, averaged into the primary mosaic where
// the two show the same scene. The result has less noise than one view and is restored by a
// single-view restorer told how much noise is left (`views`).

#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/mosaic.h"
#include "isp/noise.h"
#include "isp/warp.h"

namespace stereoisp {

// The two views averaged where they agree (PROTOCOL's `oracle` by construction there):
// `views` is the equivalent number of raw samples per pixel (1 where the primary stands
// alone, up to 2.67 where averaged with a warped sample, which interpolation made less noisy;
// less where the secondary camera is the noisier), so the noise variance of `mosaic` is the
// primary's variance(x) / views.
struct FusedMosaic {
    cv::Mat mosaic;  // CV_32FC1
    cv::Mat views;   // CV_32FC1, 1 to 2.67
};

struct FusionOptions {
    int radius = 4;          // agreement test window: (2r+1)^2 plane samples
    double tolerance = 3.0;  // in standard deviations of the window energy's chi-square spread
    // The same where the disparity was filled, not measured: a guess deserves a stricter
    // test (chosen on train-split scenes; NOTES.md, "Fusion parameters").
    double filledTolerance = 1.5;
    // A second test, on the difference box-filtered over lowpass x lowpass samples (0 or 1:
    // off), in the same window: white noise shrinks by lowpass^2 there, a mismatch of coarse
    // structure does not. Such mismatches pass the first test, cost little mosaic MSE, but
    // survive the network, which removes the white noise anyway (NOTES.md, "Fusion parameters").
    int lowpass = 3;
    double lowpassTolerance = 2.0;
};

// "T,F,L": tolerance, filledTolerance, lowpassTolerance, as command lines and config files give
// them (the windows stay); std::nullopt unless three finite numbers above zero. And back.
std::optional<FusionOptions> parseFusionTolerances(const std::string& text);
std::string fusionTolerancesText(const FusionOptions& options);

// Per CFA plane, the warped view is first re-levelled on the primary's local mean, by a gain
// where there is light and an offset in the dark (so brightness differences between the
// cameras do not leak in; the correction is shrunk by its own noise, leaving equal views
// untouched), first over 17x17 then over 7x7 samples. A warped sample then joins the average
// only where it and its (2r+1)^2 neighbourhood are valid and the window mean of the squared
// difference, each divided by its variance under the noise model, stays within `tolerance`
// standard deviations of its chi-square spread (and the same for the coarse difference).
// `noise` is the primary camera's; a warped view with its own camera's (WarpedView::sourceNoise)
// is tested against the sum of both variances and averaged with inverse-variance weights.
// Window sizes, tolerances and the gain correction were chosen on train-split scenes; the
// measurements, and a merge per tile and frequency that did not beat this, are in NOTES.md
// ("Fusion parameters"). The four CFA planes run in parallel on OpenCV's pool.
FusedMosaic fuseViews(const cv::Mat& primary, const WarpedView& warped, const BayerFormat& format,
                      const NoiseParams& noise, const FusionOptions& options = {});

// The same per CFA plane (indexed by BayerPlane, as packPlanes gives them), for consumers that
// work on planes (the networks' input): saves unpacking and packing again.
struct FusedPlanes {
    BayerPlanes mosaic;
    BayerPlanes views;
};
FusedPlanes fuseViewPlanes(const cv::Mat& primary, const WarpedView& warped, const BayerFormat& format,
                           const NoiseParams& noise, const FusionOptions& options = {});

}  // namespace stereoisp
