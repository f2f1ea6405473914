#pragma once
// Stereo matching on raw mosaics: the disparity of the primary (left) view, in pixels of
// the full-resolution raw frame, so that primary pixel x matches secondary pixel x - d.

#include <cstdint>
#include <memory>
#include <string>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/noise.h"
#include "isp/nonlocal_means.h"
#include "isp/semi_global_matching.h"

namespace stereoisp {

struct Disparity {
    cv::Mat values;  // CV_32FC1, full resolution, 0 where invalid
    cv::Mat valid;   // CV_8UC1, 255 where `values` holds a disparity (measured or filled)
    // CV_8UC1, 255 where the matcher measured the disparity, 0 where it filled a hole (or has
    // none). Empty means every valid pixel was measured.
    cv::Mat measured;

    // 255 where the disparity is valid and measured (CV_8UC1).
    cv::Mat measuredMask() const { return measured.empty() ? valid : measured & valid; }
    // The validity as published: 255 measured, 128 filled, 0 none (CV_8UC1).
    cv::Mat validityCode() const;
};

constexpr uint8_t kValidityMeasured = 255;
constexpr uint8_t kValidityFilled = 128;

// Fills the invalid runs of each row (occlusions, low texture, failed left-right checks) with
// the smaller disparity at their two ends: a hole next to a depth edge is most often the
// background the nearer surface hides in the other view. Runs with one end take that end.
// `measured` is set to the input's validity.
Disparity fillHoles(const Disparity& disparity);

class StereoRectifier;

struct MatchInput {
    const cv::Mat& primary;    // normalised mosaic, CV_32FC1
    const cv::Mat& secondary;  // normalised mosaic, same size
    const BayerFormat& format;
    const NoiseParams& noise;
    // For a rig that is not rectified: the views are rectified before matching and the
    // disparity is in the rectified frame (isp/rectification.h). Null: the pair is rectified.
    const StereoRectifier* rectifier = nullptr;
};

// Thread rules: one matcher object is used by one pipeline thread at a time.
class StereoMatcher {
public:
    virtual ~StereoMatcher() = default;
    virtual std::string name() const = 0;
    virtual Disparity match(const MatchInput& input) = 0;
    // The same method on a clean RGB pair (CV_32FC3), for PROTOCOL section 3's comparison of
    // raw-domain with RGB matching: identical resolution, range and parameters.
    virtual Disparity matchRgb(const cv::Mat& leftRgb, const cv::Mat& rightRgb) = 0;
    virtual float maxDisparity() const = 0;
};

struct SgbmOptions {
    float maxDisparity = 128.f;  // full-resolution pixels
    int speckleWindow = 100;
    int disp12MaxDiff = 1;       // left-right consistency, binned pixels
    // What the semi-global matching minimises. Intensity (the default since session 27,
    // "sgbm-raw"): the matcher's own engine (isp/semi_global_matching.h) on the float views, the
    // lower of two absolute differences, of the views divided by their local means and of the
    // intensities scaled to the primary's mean, with `semiGlobal`'s settings. OpenCvSobel
    // ("sgbm-raw-opencv", and "sgbm-raw-8path", "sgbm-raw-nlm"): OpenCV's StereoSGBM (the x-Sobel of
    // the 8-bit image, clipped, plus a quarter of its intensity) with the settings below. Train
    // split (Jadeplant, Pipes, Shelves, Vintage, FlyingThings TRAIN), fused-demosaicnet stereo-est
    // over single, P10 / P100 / LP10, OpenCvSobel -> Intensity: +0.692 / +0.444 / +0.644 -> +0.737 /
    // +0.465 / +0.681 dB, LP10 through the imx219's lens shading +0.670 -> +0.739; EPE of measured
    // pixels P10 / P100 5.31 / 4.12 -> 5.15 / 4.20 px, through the val rig 9.02 -> 8.88 at P10,
    // ETH3D 1.54 / 0.81 -> 1.22 / 0.56 (NOTES.md, session 27).
    enum class Cost { Intensity, OpenCvSobel };
    Cost cost = Cost::Intensity;
    SemiGlobalOptions semiGlobal;  // its numDisparities, disp12MaxDiff and speckleWindow are set from here
    // OpenCvSobel's settings.
    int blockSize = 5;         // on the binned image
    int uniquenessRatio = 10;
    int p1 = 8, p2 = 32;       // smoothness penalties, times blockSize^2 (OpenCV's advice)
    bool fullPaths = false;    // 8 aggregation paths (MODE_HH) instead of 3-way's 4
    // Denoising of the square-rooted binned image before matching, at prefilterStrength
    // times the noise std. Train split (Middlebury Jadeplant, Pipes, Shelves, Vintage,
    // FlyingThings TRAIN, ETH3D), EPE of measured pixels P100 / P10 (clean RGB 1.88 px):
    // a Gaussian by noise level (session 1) 2.66 / 4.12, LocalWiener 7x7 x1.5 2.46 / 3.93,
    // OpenCV's 8-bit non-local means 5 / 15 x1 2.37 / 3.37 at +110 ms per pair. Non-local means
    // on the float image, patch 5, every second offset of an 11 x 11 window, x1.5 (the default
    // since session 26): fused-demosaicnet stereo-est over single on the train split's five
    // colour scenes +0.635 / +0.421 -> +0.662 / +0.431 dB at P10 / P100 (LP10 / LP100 +0.602 /
    // +0.329 -> +0.624 / +0.333) for +2.3 ms per 640x480 pair; every offset +0.678 / +0.433 for
    // +13 ms; "sgbm-raw-nlm" (every offset of 15 x 15, 8 paths) +0.710 / +0.441 (x1 +0.694 /
    // +0.435). Strength x1.2 / x1.95 / x2.4 for the default: +0.648 / +0.662 / +0.660 at P10.
    // Intensity matches best with less smoothing: x1 / x1.5 +0.728 / +0.717 at P10 with the local
    // means alone (x0.75 / x1.25 / x2 +0.717 / +0.726 / +0.696; the local Wiener filter +0.715).
    enum class Prefilter { LocalWiener, NonLocalMeans };
    Prefilter prefilter = Prefilter::NonLocalMeans;
    double prefilterStrength = 0;  // 0: the cost's own, x1 Intensity, x1.5 OpenCvSobel
    NonLocalMeansOptions nonLocalMeans{5, 11, 2};
    // Fill holes (see fillHoles). The fusion's agreement test refuses the filled pixels that
    // are wrong; on the train-split scenes at P10 filling raised the fused restorer's gain
    // from +0.53 to +0.72 dB.
    bool fillHoles = true;
    // One Lucas-Kanade step on the binned luminance refines each measured disparity to the
    // offset that best aligns a refineWindow x refineWindow neighbourhood (0: off). SGBM's
    // sub-pixel fit is coarse on noisy raw, and a misregistered warped view fails the fusion's
    // tests where the texture is strong. Train split, fused-demosaicnet stereo-est over single:
    // P10 / P100 +0.608 / +0.381 -> +0.635 / +0.421 dB, LP10 / LP100 +0.577 / +0.302 -> +0.602 /
    // +0.329 (NOTES.md, session 25).
    int refineWindow = 9;
    // Passes of a 5x5 median over the binned disparity after the holes are filled (0: none): it
    // removes the small clusters of wrong matches that noise leaves and SGBM's speckle filter keeps.
    // Train split, fused-demosaicnet stereo-est over single, P10 / P100 / LP10 / LP100: none
    // +0.662 / +0.431 / +0.624 / +0.333 dB; one pass +0.683 / +0.441 / +0.640 / +0.338; three
    // +0.692 / +0.444 / +0.644 / +0.339; six +0.696 at P10 (NOTES.md, session 26).
    int medianPasses = 3;
};

// Semi-global matching (our own or OpenCV's StereoSGBM, SgbmOptions::cost) on the 2x2-binned raw: each 2x2 tile averaged to one luminance sample
// (4x the photons, no demosaic needed), square-rooted (variance-stabilising for shot
// noise) and pre-filtered. The half-resolution result is doubled and upsampled.
std::unique_ptr<StereoMatcher> makeSgbmRawMatcher(const SgbmOptions& options);

// The matchers by name, for configuration: "sgbm-raw" (the default: our own engine, the
// Intensity cost, the sparse non-local-means pre-filter), "sgbm-raw-opencv" (OpenCV's StereoSGBM
// on the same views, the default before session 27), "sgbm-raw-8path" (OpenCV's, MODE_HH) and
// "sgbm-raw-nlm" (OpenCV's, 8 paths, every offset of a 15 x 15 window: the most accurate with the
// quality networks, for replay). Throws std::invalid_argument naming the choices.
std::unique_ptr<StereoMatcher> makeStereoMatcher(const std::string& name, SgbmOptions options);
const char* stereoMatcherNames();  // "sgbm-raw, sgbm-raw-opencv, sgbm-raw-8path, sgbm-raw-nlm"

// Binned luminance used by the matcher, CV_32FC1, half resolution.
cv::Mat binnedLuminance(const cv::Mat& mosaic, const BayerFormat& format);

}  // namespace stereoisp
