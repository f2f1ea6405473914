#pragma once
// Lens shading: a lens passes less light towards the edges of the picture (vignetting), and a
// little differently per colour (microlenses, the IR filter), so a white card that fills the
// view comes out dark and tinted in the corners. The correction is a gain per colour on a
// coarse grid over the frame, measured once per camera and lens from captures of a flat field
// (`stereoisp shading`), as libcamera's ALSC tables are.
//
// In the linear-raw path the gains act on the restored camera RGB, before the white balance
// and the colour matrix (isp/restorer.h): the matcher, the fusion and the network all see the
// sensor's own samples, so the noise model holds everywhere and the dark corners are denoised
// at the level they really had.

#include <array>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/noise.h"
#include "isp/sensor_area.h"
#include "isp/warp.h"

namespace stereoisp {

// The gains of one camera. Cell (i, j) covers columns [j W / cols, (j + 1) W / cols) and the
// rows likewise; its gain holds at the cell's centre and is interpolated linearly between
// centres (in the outer half cells extrapolated by a quadratic through the last three).
struct LensShading {
    cv::Size imageSize;            // the frame the table describes, pixels
    std::array<cv::Mat, 3> gains;  // CV_32FC1 rows x cols, per camera R, G, B
    cv::Size grid() const { return gains[0].size(); }
};

// Gains beyond this (either way) are refused: no lens darkens a corner sixteen-fold.
constexpr double kMaxLensShadingGain = 16.0;

// Throws std::invalid_argument naming the problem: an empty size, fewer than 2x2 cells, tables
// of different sizes, a gain that is not finite or outside [1 / kMax.., kMax..].
void validateLensShading(const LensShading& shading);

// Full-resolution gains (CV_32FC3, R, G, B) of imageSize: made once, applied per frame by one
// cv::multiply (cheaper than interpolating per frame; NOTES.md, session 15).
cv::Mat lensShadingGainMap(const LensShading& shading);
// Per mosaic sample the gain of its CFA colour (CV_32FC1, imageSize).
cv::Mat lensShadingMosaicGains(const LensShading& shading, const BayerFormat& format);

// The secondary view, warped onto the primary, shaded as the primary lens shades each place:
// every sample times the secondary lens's gain where it was taken (warped.sourceGains) over the
// primary lens's gain where it lands (`primaryGains`, lensShadingMosaicGains of the primary's
// table), its noise scale grown by what that ratio does to its shot and read noise. Even two
// identical lenses differ there: a point near the edge of the picture is seen a disparity apart
// by the two, where vignetting changes fastest, and the fusion would refuse (or, at low light,
// average) samples of different brightness. Without sourceGains the view is returned as it is.
WarpedView shadedLikePrimary(const WarpedView& warped, const cv::Mat& primaryGains, const NoiseParams& noise);

// A table measured over the sensor's whole active array (a tuning file's), for frames of
// frameSize read from area's crop: the same grid of cells laid over the frame, each cell the
// whole table's gain at its centre. Throws std::invalid_argument for an invalid table or area.
LensShading lensShadingOverArea(const LensShading& whole, const SensorArea& area, const cv::Size& frameSize);

// The table from captures of a flat field (normalised mosaics, CV_32FC1, all one size): per
// colour the mean of each cell over every frame, and the gain that brings it to that colour's
// mean in the brightest green cell (so the gains are 1 there and the white balance keeps its
// meaning for the centre of the lens), clamped to maxGain.
struct LensShadingFit {
    LensShading shading;
    double referenceLevel = 0;  // green's mean in the brightest cell (1 = white)
    double largestGain = 0;
    int clampedCells = 0;       // cells whose gain hit maxGain
    // RMS of each gain against the mean of its two neighbours along a row or column,
    // relative: a flat field gives a smooth table (under 1 %); a picture with structure does not.
    double roughness = 0;
};
// Throws std::runtime_error naming the problem: no frames, frames of different sizes, a grid
// too fine for the frame, a flat field too dark to measure, or clipped.
LensShadingFit measureLensShading(const std::vector<cv::Mat>& flatFields, const BayerFormat& format,
                                  const cv::Size& grid, double maxGain);

// The file `stereoisp shading` writes: OpenCV FileStorage YAML with the rig's cameras as
// `primary` and `secondary` (image_width, image_height, red, green, blue). readLensShading
// takes one camera and, when sensorSize is not empty, checks the frame size; errors name the
// file and the problem (std::runtime_error).
LensShading readLensShading(const std::string& path, const std::string& camera = "primary",
                            const cv::Size& sensorSize = {});
// Whether the file holds `camera` at all (a hand-made file may have the primary's only).
bool lensShadingFileHasCamera(const std::string& path, const std::string& camera);
void writeLensShading(const std::string& path, const LensShading& primary, const LensShading& secondary,
                      const std::string& comment);

}  // namespace stereoisp
