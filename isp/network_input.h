#pragma once
// The input planes of the learned restorers (models/demosaicnet.h), built the same way for
// training and for inference so the two can never drift apart.

#include <vector>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/mosaic.h"
#include "isp/noise.h"

namespace stereoisp {

// The networks see RGGB. Other CFAs are padded by one row and/or column (reflect-101 keeps
// the CFA phase) so that red sits at (0, 0); `crop` cuts the result back to the input size.
struct RggbAlignment {
    int padLeft = 0, padTop = 0;
    cv::Mat pad(const cv::Mat& image) const;     // for mosaics and per-pixel maps
    cv::Mat crop(const cv::Mat& image, cv::Size original) const;
};
RggbAlignment rggbAlignment(const BayerFormat& format);

// Per packed pixel: the noise standard deviation of its samples, sqrt(a * mu + b) with mu the
// local mean signal (3x3 box over the binned tile means, clipped at 0), divided by
// sqrt(views) where views (full resolution, 1 or 2) says how many samples were averaged.
cv::Mat noiseLevelPlane(const BayerPlanes& planes, const NoiseParams& noise, const cv::Mat* views = nullptr);
// The same with `views` per CFA plane: the tile's mean of 1 / views from its four planes.
cv::Mat noiseLevelPlane(const BayerPlanes& planes, const NoiseParams& noise, const BayerPlanes& views);

struct NetworkInput {
    int halfHeight = 0, halfWidth = 0;
    std::vector<float> data;  // planes x h x w
    void append(const cv::Mat& plane);  // CV_32FC1, h x w
};

// Single view: 4 RGGB planes + noise plane. `views` marks a fused mosaic's averaged pixels.
NetworkInput singleViewInput(const cv::Mat& rggbMosaic, const NoiseParams& noise, const cv::Mat* views = nullptr);
// The same from the CFA planes of an RGGB mosaic and their views (fuseViewPlanes' output).
NetworkInput singleViewInput(const BayerPlanes& rggbPlanes, const NoiseParams& noise, const BayerPlanes& views);
// Stereo: primary planes, warped planes, noise plane (of one view), optional validity plane.
NetworkInput stereoViewInput(const cv::Mat& rggbPrimary, const cv::Mat& rggbWarped, const cv::Mat& warpedValid,
                             const NoiseParams& noise, bool validityPlane);

// The learned stereo restorer: the fusion's RGGB planes and their views (fuseViewPlanes), the
// warped secondary's planes, the noise plane of the fusion, the warped view's validity plane.
NetworkInput fusedStereoInput(const BayerPlanes& fusedPlanes, const BayerPlanes& views, const cv::Mat& rggbWarped,
                              const cv::Mat& warpedValid, const NoiseParams& noise);

// Network output (3 x 2h x 2w planar) as CV_32FC3 RGB.
cv::Mat rgbFromPlanar(const std::vector<float>& planar, int height, int width);

}  // namespace stereoisp
