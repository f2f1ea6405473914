#pragma once
// The joint demosaic + denoise stage: primary mosaic (and optionally the secondary warped
// onto it) in, RGB of the primary view out. Learned restorers plug in behind this interface.

#include <memory>
#include <string>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/noise.h"
#include "isp/fusion.h"
#include "isp/warp.h"

namespace stereoisp {

struct RestoreInput {
    const cv::Mat& primary;          // normalised mosaic, CV_32FC1
    const WarpedView* warped;        // secondary on the primary's grid; nullptr for one view
    const BayerFormat& format;
    const NoiseParams& noise;
    // For a primary that is already a fusion of views (e.g. fused in linear light before a
    // tone change): how many samples each pixel averages, as FusedMosaic::views. Null: one.
    const cv::Mat* views = nullptr;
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

// Single view: bilinear demosaic of the primary, no denoising.
std::unique_ptr<Restorer> makeBilinearRestorer();
// Two views: fuseViews, then bilinear demosaic.
std::unique_ptr<Restorer> makeFusedBilinearRestorer();

}  // namespace stereoisp
