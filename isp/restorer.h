#pragma once
// The joint demosaic + denoise stage: primary mosaic (and optionally the secondary warped
// onto it) in, RGB of the primary view out. Learned restorers plug in behind this interface.

#include <memory>
#include <string>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/noise.h"
#include "isp/warp.h"

namespace stereoisp {

struct RestoreInput {
    const cv::Mat& primary;          // normalised mosaic, CV_32FC1
    const WarpedView* warped;        // secondary on the primary's grid; nullptr for one view
    const BayerFormat& format;
    const NoiseParams& noise;
};

// Thread rules: one restorer object is used by one pipeline thread at a time.
class Restorer {
public:
    virtual ~Restorer() = default;
    virtual std::string name() const = 0;
    virtual bool usesSecondary() const = 0;
    // RGB (CV_32FC3, R,G,B order) of the primary view; values may leave [0, 1].
    virtual cv::Mat restore(const RestoreInput& input) = 0;
};

// The two views averaged where they agree (PROTOCOL's `oracle` by construction there):
// `views` is the equivalent number of raw samples per pixel (1 where the primary stands
// alone, 2 to 2.67 where averaged with a warped sample, which interpolation made less noisy),
// so the noise variance of `mosaic` is variance(x) / views.
struct FusedMosaic {
    cv::Mat mosaic;  // CV_32FC1
    cv::Mat views;   // CV_32FC1, 1 to 2.67
};

// Per CFA plane, the warped view is re-levelled on the primary's local mean, by a gain where
// there is light and an offset in the dark (so brightness differences between the cameras
// do not leak in; the correction is shrunk by its own noise, leaving equal views untouched), and a warped sample joins the average only
// where it and its (2r+1)^2 neighbourhood are valid and the window energy of the two views'
// difference stays within `tolerance` standard deviations of its chi-square spread under the
// noise model. The 9x9 window (radius 4) beat 5x5 on the train-split scenes Pipes, Shelves and
// Vintage at P10: the loss from an unwarped (wrong) view fell from -0.51 to -0.22 dB, the gain
// with ground-truth disparity stayed +1.04 dB and `same` went from +1.73 to +1.75 dB. The
// gain (rather than offset) correction then gave -0.15 and +1.05 dB on the same scenes.
FusedMosaic fuseViews(const cv::Mat& primary, const WarpedView& warped, const BayerFormat& format,
                      const NoiseParams& noise, int radius = 4, double tolerance = 3.0);

// Single view: bilinear demosaic of the primary, no denoising.
std::unique_ptr<Restorer> makeBilinearRestorer();
// Two views: fuseViews, then bilinear demosaic.
std::unique_ptr<Restorer> makeFusedBilinearRestorer();

}  // namespace stereoisp
