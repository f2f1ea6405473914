#pragma once
// The joint demosaic + denoise stage: primary mosaic (and optionally the secondary warped
// onto it) in, RGB of the primary view out. Learned restorers plug in behind this interface.

#include <memory>
#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/colour.h"
#include "isp/colour_tuning.h"
#include "isp/noise.h"
#include "isp/fusion.h"
#include "isp/lens_shading.h"
#include "isp/warp.h"
#include "isp/white_balance.h"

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
    // For linear raw: the white balance and matrix the last restore() applied.
    virtual std::optional<ColourMetadata> colourUsed() const { return std::nullopt; }
    // What restore() expects: the paper's gamma-encoded sRGB mosaic (all restorers so far),
    // or a sensor's linear raw, not white balanced, giving linear camera RGB (networks
    // trained on unprocessed raw).
    enum class Domain { SrgbMosaic, LinearRaw };
    virtual Domain domain() const { return Domain::SrgbMosaic; }
    // For restorers that fuse the views first and then restore the fusion as one view told how
    // many samples each pixel averages (`views`): the fusion they apply. Decorators that run
    // the restorer on several copies of one input (the self-ensemble) then fuse once.
    virtual std::optional<FusionOptions> fusesFirst() const { return std::nullopt; }
    // For restorers that bring the secondary view to the primary lens's shading before fusing:
    // the secondary lens's table. Whoever warps the secondary then warps its mosaic gains the
    // same way into WarpedView::sourceGains.
    virtual std::optional<LensShading> secondaryLensShading() const { return std::nullopt; }
};

// One linear raw view (fused with `warped` when given, in the raw linear domain where the
// noise model holds for every CFA colour) restored by `restorer` in its own
// domain, white balanced by `whiteBalance`: linear camera RGB, ready for the colour matrix.
// An sRGB-mosaic restorer gets the white-balanced mosaic gamma-encoded, with the noise
// carried through the gamma; a linear-raw one gets the raw and its exact noise, and a
// linear-raw one that uses the secondary (a stereo network) both views, to fuse itself.
// `fusion`: the agreement tests of that fusion (not used by a stereo restorer, which has its own).
cv::Mat restoreLinearRaw(Restorer& restorer, const cv::Mat& primary, const WarpedView* warped,
                         const BayerFormat& format, const NoiseParams& noise, const std::array<double, 3>& whiteBalance,
                         const FusionOptions& fusion = {});

inline constexpr int kWhiteBalanceStartupFrames = 10;
inline constexpr int kDefaultWhiteBalancePeriod = 10;

// How the colour stages around a linear-raw restorer run.
struct ColourStageOptions {
    // Estimated per frame and smoothed over time when given, else the metadata's gains. It
    // estimates on each of the first kWhiteBalanceStartupFrames frames, then on every
    // `whiteBalancePeriod`-th, the gains moving towards the latest estimate on every frame
    // (libcamera's Raspberry Pi AWB: frame_period 10, startup_frames 10).
    std::optional<WhiteBalanceModel> automaticWhiteBalance;
    int whiteBalancePeriod = kDefaultWhiteBalancePeriod;
    // The primary lens's shading gains; the estimate of the white balance sees them too.
    std::optional<LensShadingSource> lensShading;
    // The secondary lens's (with lensShading only): a fused view is brought to the primary's
    // shading first (shadedLikePrimary), both lenses taken at lensShading's first light.
    std::optional<LensShading> secondaryLensShading;
    // A sensor tuning: the colour matrix for the light the gains balance; estimated gains kept
    // near its white-point curve; its lens shading follows that light.
    std::optional<ColourTuning> tuning;
    // Linear sRGB out (cameraToLinearSrgb) instead of display sRGB (gamma and tone).
    bool linearOutput = false;
};

// Linear raw to sRGB around a restorer (restoreLinearRaw): the views fused in the raw linear
// domain (with `fusion`'s tests when given; a linear-raw stereo restorer fuses them itself), white balance, the
// network domain (gamma-encoded, isp/colour.h), the inner restorer told how many views each
// pixel averages, then linearise, the lens shading gains, colour matrix, gamma and tone (or
// linear output), as `stages` says.
std::unique_ptr<Restorer> makeLinearColourRestorer(std::unique_ptr<Restorer> singleView, std::optional<FusionOptions> fusion,
                                                   const ColourMetadata& colour, ColourStageOptions stages = {});

// Single view: bilinear demosaic of the primary, no denoising.
std::unique_ptr<Restorer> makeBilinearRestorer();
// Two views: fuseViews, then bilinear demosaic.
std::unique_ptr<Restorer> makeFusedBilinearRestorer(const FusionOptions& fusion = {});
// Single view, the classic peer (PROTOCOL's `classic` row): OpenCV's edge-aware demosaic,
// then non-local means at the known noise level (isp/classic.h).
std::unique_ptr<Restorer> makeClassicRestorer();

}  // namespace stereoisp
