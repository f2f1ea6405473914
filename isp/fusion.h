#pragma once
// View fusion: the secondary, warped onto the primary, averaged into the primary mosaic where
// the two show the same scene. The result has less noise than one view and is restored by a
// single-view restorer told how much noise is left (`views`).

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/noise.h"
#include "isp/warp.h"

namespace stereoisp {

// The two views averaged where they agree (PROTOCOL's `oracle` by construction there):
// `views` is the equivalent number of raw samples per pixel (1 where the primary stands
// alone, up to 2.67 where averaged with a warped sample, which interpolation made less noisy),
// so the noise variance of `mosaic` is variance(x) / views.
struct FusedMosaic {
    cv::Mat mosaic;  // CV_32FC1
    cv::Mat views;   // CV_32FC1, 1 to 2.67
};

struct FusionOptions {
    int radius = 4;          // agreement test window: (2r+1)^2 plane samples
    double tolerance = 3.0;  // in standard deviations of the window energy's chi-square spread
    // The same where the disparity was filled, not measured: a guess deserves a stricter
    // test. Train-split scenes at P10 with SGBM disparity: +0.717 dB at 3, +0.736 at 2,
    // +0.739 at 1, +0.704 at 0; equal at P100.
    double filledTolerance = 1.5;
    // A second test, on the difference box-filtered over lowpass x lowpass samples (0 or 1:
    // off), in the same window: white noise shrinks by lowpass^2 there, a mismatch of coarse
    // structure does not. Such mismatches pass the first test, cost little mosaic MSE, but
    // survive the network, which removes the white noise anyway. Train-split scenes (Jadeplant,
    // Pipes, Shelves, Vintage, FlyingThings TRAIN), SGBM disparity, dB over single for
    // gt / est / unwarped / same at P10, then P100:
    //   off                      +1.095 / +0.739 / -0.129 / +1.708
    //   2, tolerance 3           +1.101 / +0.753 / +0.007 / +1.706
    //   2, tolerance 2           +1.097 / +0.818 / +0.124 / +1.698   +0.442 / +0.339 / +0.037 / +1.116
    //   3, tolerance 2 (chosen)  +1.104 / +0.815 / +0.119 / +1.711   +0.447 / +0.341 / +0.034 / +1.122
    //   3, tolerance 1.5         +1.098 / +0.823 / +0.175 / +1.697   +0.440 / +0.337 / +0.040 / +1.117
    // (rows 3-5 measured after the Wiener pre-filter and the coarse levelling were in.)
    int lowpass = 3;
    double lowpassTolerance = 2.0;
};

// Per CFA plane, the warped view is first re-levelled on the primary's local mean, by a gain
// where there is light and an offset in the dark (so brightness differences between the
// cameras do not leak in; the correction is shrunk by its own noise, leaving equal views
// untouched), first over 17x17 then over 7x7 samples. A warped sample then joins the average
// only where it and its (2r+1)^2 neighbourhood are valid and the window mean of the squared
// difference, each divided by its variance under the noise model, stays within `tolerance`
// standard deviations of its chi-square spread (and the same for the coarse difference).
// The 9x9 window (radius 4) beat 5x5 on the train-split scenes Pipes, Shelves and Vintage
// at P10: the loss from an unwarped (wrong) view fell from -0.51 to -0.22 dB, the gain with
// ground-truth disparity stayed +1.04 dB and `same` went from +1.73 to +1.75 dB. The gain
// (rather than offset) correction then gave -0.15 and +1.05 dB on the same scenes. A merge
// per tile and spatial frequency (Hasinoff et al. 2016) did not beat it (NOTES.md).
FusedMosaic fuseViews(const cv::Mat& primary, const WarpedView& warped, const BayerFormat& format,
                      const NoiseParams& noise, const FusionOptions& options = {});

}  // namespace stereoisp
