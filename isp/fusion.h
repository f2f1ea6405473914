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

// The two views averaged where they agree (PROTOCOL's `oracle` by construction where they agree
// easily; the warped view weighs less where they barely do):
// `views` is the equivalent number of raw samples per pixel (1 where the primary stands
// alone, up to 2.67 where averaged with a warped sample, which interpolation made less noisy;
// less where the secondary camera is the noisier), so the noise variance of `mosaic` is the
// primary's variance(x) / views.
struct FusedMosaic {
    cv::Mat mosaic;  // CV_32FC1
    cv::Mat views;   // CV_32FC1, 1 to 2.67
};

struct FusionOptions {
    // Agreement test window: (2r+1)^2 plane samples; 0 (the default): chosen per frame from the
    // noise (agreementRadius). The less noise, the smaller the mismatch one sample shows and the
    // less a wide window should refuse around it (NOTES.md, session 28).
    int radius = 0;
    double tolerance = 3.0;  // in standard deviations of the window energy's chi-square spread
    // The same where the disparity was filled, not measured: a guess deserves a stricter
    // test (chosen on train-split scenes; NOTES.md, "Fusion parameters").
    double filledTolerance = 1.5;
    // A second test, on the difference box-filtered over lowpass x lowpass samples (0 or 1:
    // off), in the same window: white noise shrinks by lowpass^2 there, a mismatch of coarse
    // structure does not. Such mismatches pass the first test, cost little mosaic MSE, but
    // survive the network, which removes the white noise anyway (NOTES.md, "Fusion parameters").
    int lowpass = 3;
    double lowpassTolerance = 2.5;  // 2 until session 28's adaptive window
    // A third pair of tests, on the four CFA planes' window statistics pooled (four times the
    // terms, so bounds in the pooled statistic's own, halved, spread): a mismatch the planes
    // share (a shifted edge, a moved shadow) fails it at about half the excess per sample that
    // fails one plane's test. Looser in standard deviations than the plane tests, it refuses
    // what they miss rather than what they already catch (chosen on train-split scenes;
    // NOTES.md, session 24).
    double pooledTolerance = 4.0;
    double pooledFilledTolerance = 2.0;
    double pooledLowpassTolerance = 2.5;
    // The tests' verdict as a weight rather than all or nothing: a warped sample gets its full
    // share of the average where every test passes by rampWidth standard deviations of its
    // statistic, none where one fails by as much, linearly between (0: all or nothing). The
    // warped view is never quite the primary's scene (interpolation, sub-pixel error, lighting),
    // so a window that barely passes is worth less than one that passes easily (chosen on
    // train-split scenes; NOTES.md, session 24).
    double rampWidth = 3.0;
};

// The agreement window's radius for a frame of the noise `noise` (the two cameras' mean) at the
// primary's median level `medianLevel`: 3 (7x7) where the noise is above a quarter of that level, 2 above an
// eighth, else 1 (chosen on train-split scenes from P10 to P300, G10 and linear raw: each
// condition's best fixed radius; NOTES.md, session 28).
int agreementRadius(const NoiseParams& noise, double medianLevel);

// "T,F,L": tolerance, filledTolerance, lowpassTolerance, as command lines and config files give
// them (the windows and the pooled tests stay), or "T,F,L,PT,PF,PL" with the pooled tests' three;
// std::nullopt unless three or six finite numbers above zero. And back (three numbers where the
// pooled tests are the defaults).
std::optional<FusionOptions> parseFusionTolerances(const std::string& text);
std::string fusionTolerancesText(const FusionOptions& options);

// Per CFA plane, the warped view is first re-levelled on the primary's local mean, by a gain
// where there is light and an offset in the dark (so brightness differences between the
// cameras do not leak in; the correction is shrunk by its own noise, leaving equal views
// untouched), first over 17x17 then over 7x7 samples. A warped sample then joins the average
// only where it and its (2r+1)^2 neighbourhood (r: `radius`, or agreementRadius at the
// primary's median) are valid and the window mean of the squared difference, each divided by
// its variance under the noise model, stays within `tolerance`
// standard deviations of its chi-square spread (and the same for the coarse difference, and both
// on the four planes pooled), its weight ramping down near the bounds (`rampWidth`).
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
