#pragma once
#include <cmath>
#include <optional>

#include <opencv2/core.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "isp/mosaic.h"

#include "isp/bayer_format.h"
#include "isp/noise.h"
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
    // CV_32FC1, the secondary lens's shading gain where each sample was taken (its mosaic gains
    // warped the same way), for the restorer to bring the view to the primary lens's shading
    // (shadedLikePrimary, isp/lens_shading.h). Empty: the secondary's lens is not known.
    cv::Mat sourceGains;
    // The noise of the camera the samples came from, where it differs from the primary's (a
    // noisier unit): the fusion then weighs the views by their variances. Empty: the primary's.
    std::optional<NoiseParams> sourceNoise;
};

// A view already on the primary's grid (the same image again, an aligned test pair): no
// interpolation, every disparity measured, the primary's lens and noise.
inline WarpedView alignedView(const cv::Mat& mosaic, const cv::Mat& valid) {
    WarpedView view;
    view.mosaic = mosaic;
    view.valid = valid;
    return view;
}

// The disparity with occluded pixels marked invalid: primary pixels whose match in the
// secondary is hidden there by a nearer surface (one whose pixels land further left in the
// secondary although they lie further right in the primary). A backward warp would fetch
// the occluder's colour for them. `tolerance` (full-resolution pixels) keeps the sub-pixel
// jitter of an estimated disparity on slanted surfaces from reading as occlusion.
// Measured with ground-truth disparity at P10 (fused restorer): the gain over one view rose
// from +0.71 to +1.01 dB on Playtable and +1.16 to +1.32 dB on FlyingThings TEST/A, since
// Middlebury and FlyingThings give a disparity to occluded pixels too.
constexpr float kOcclusionTolerance = 1.0f;
Disparity maskOccluded(const Disparity& disparity, float tolerance = kOcclusionTolerance);

// Backward warp of the secondary mosaic onto the primary by the primary's disparity
// (occluded pixels masked first, see maskOccluded). Even width and height.
// Works per CFA plane: a red sample is interpolated only from red samples of the secondary,
// so colours never mix. Interpolation is linear along the row (the pair is rectified).
WarpedView warpToPrimary(const cv::Mat& secondaryMosaic, const Disparity& disparity,
                         const BayerFormat& format);

// The warp for any geometry: `source(x, y, sx, sy)` gives for primary pixel (x, y) the
// full-resolution position (sx, sy) of its match in the secondary mosaic, or false when it has
// none. Sampled per CFA plane (a red sample from red samples only), bilinear in both
// directions; `measured` (optional, primary pixels) as in Disparity. A template so the
// per-pixel call is inlined.
template <typename Source>
WarpedView warpPlanesFrom(const cv::Mat& secondaryMosaic, const BayerFormat& format, const cv::Mat& measured,
                          Source&& source) {
    CV_Assert(secondaryMosaic.type() == CV_32FC1);
    const BayerPlanes planes = packPlanes(secondaryMosaic, format);
    const int w = planes[0].cols, h = planes[0].rows;
    BayerPlanes warped, validPlanes, scalePlanes;
    // The four planes are independent: one task each.
    cv::parallel_for_(cv::Range(0, kBayerPlanes), [&](const cv::Range& range) {
      for (int p = range.start; p < range.end; ++p) {
        cv::Mat mapX(h, w, CV_32FC1), mapY(h, w, CV_32FC1);
        const PlaneOffset offset = format.planeOffset(static_cast<BayerPlane>(p));
        validPlanes[p].create(h, w, CV_32FC1);
        scalePlanes[p].create(h, w, CV_32FC1);
        for (int v = 0; v < h; ++v) {
            float* mx = mapX.ptr<float>(v);
            float* my = mapY.ptr<float>(v);
            float* validOut = validPlanes[p].ptr<float>(v);
            float* scale = scalePlanes[p].ptr<float>(v);
            for (int u = 0; u < w; ++u) {
                float sx = 0, sy = 0;
                // The same plane of the secondary: full-resolution (x, y) is plane ((x - ox) / 2, (y - oy) / 2).
                const bool found = source(2 * u + offset.x, 2 * v + offset.y, sx, sy);
                const float su = 0.5f * (sx - static_cast<float>(offset.x));
                const float sv = 0.5f * (sy - static_cast<float>(offset.y));
                const bool inside = found && su >= 0.f && sv >= 0.f && su <= static_cast<float>(w - 1) &&
                                    sv <= static_cast<float>(h - 1);
                // Outside: a coordinate far beyond the border, which remap fills with 0 cheaply.
                mx[u] = inside ? su : -10.f;
                my[u] = inside ? sv : -10.f;
                validOut[u] = inside ? 1.f : 0.f;
                const float tx = su - std::floor(su), ty = sv - std::floor(sv);
                scale[u] = inside ? (tx * tx + (1.f - tx) * (1.f - tx)) * (ty * ty + (1.f - ty) * (1.f - ty)) : 1.f;
            }
        }
        cv::remap(planes[p], warped[p], mapX, mapY, cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
      }
    });
    WarpedView out;
    out.mosaic = unpackPlanes(warped, format);
    unpackPlanes(validPlanes, format).convertTo(out.valid, CV_8U, 255.0);
    out.noiseScale = unpackPlanes(scalePlanes, format);
    if (!measured.empty()) out.measured = measured & out.valid;
    return out;
}

// The general form: `coordinates` (CV_32FC2, full-resolution pixels) says for each primary
// pixel where in the secondary mosaic its sample comes from; `valid` (CV_8UC1) where it has
// one, `measured` (optional) as in Disparity. Per CFA plane, bilinear in both directions.
WarpedView warpByCoordinates(const cv::Mat& secondaryMosaic, const cv::Mat& coordinates, const cv::Mat& valid,
                             const cv::Mat& measured, const BayerFormat& format);

// Disparity from a ground-truth map that may hold non-finite values (unknown).
Disparity disparityFromTruth(const cv::Mat& truth);

}  // namespace stereoisp
