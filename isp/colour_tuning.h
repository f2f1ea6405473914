#pragma once
// A sensor's colour calibration as camera tuning files give it: the colour of a grey under
// lights of several colour temperatures (the white-point curve) and a colour correction matrix
// measured at each of several temperatures. A light's temperature is found from the white
// balance gains, and the matrix follows it, as libcamera's Raspberry Pi IPA (rpi.awb ct_curve,
// rpi.ccm) does: one matrix measured in daylight renders tungsten-lit scenes with wrong colours.
//
// Source: the Raspberry Pi tuning files Debian ships in libcamera-ipa
// (/usr/share/libcamera/ipa/raspberrypi/<sensor>.json: imx219, imx477, ov5647, ...), read by
// readRaspberryPiTuning.

#include <array>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "isp/lens_shading.h"
#include "isp/noise.h"

namespace stereoisp {

// A tuning file that cannot be used; the message names the file and the problem.
class TuningError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

struct WhitePoint {
    double kelvin = 0;
    double redRatio = 0;   // camera R / G of a grey under this light
    double blueRatio = 0;  // camera B / G
};

struct ColourTemperatureMatrix {
    double kelvin = 0;
    cv::Matx33d cameraToSrgb;  // white-balanced camera RGB -> linear sRGB
};

// A tuning file's lens shading (rpi.alsc), for the sensor's own lens module over its whole
// field of view: a luminance table (gains, 1 at the brightest cell) applied at a strength, and
// per colour temperature the red and blue gains relative to green of a flat field.
struct TunedLensShading {
    cv::Size grid;                         // cells, e.g. 16 x 12
    std::vector<float> luminance;          // grid.area() gains, row-major from the top left
    double luminanceStrength = 1;          // 1 + (luminance - 1) x strength is applied
    struct ColourTable {
        double kelvin = 0;
        std::vector<float> gains;          // grid.area(), row-major
    };
    std::vector<ColourTable> red, blue;    // by temperature, ascending

    // The table for a frame of imageSize under a light of `kelvin` (colour tables linear in
    // temperature between the measured ones), each colour's gain 1 at the brightest cell, so
    // the white balance keeps its meaning at the centre of the lens.
    LensShading at(double kelvin, const cv::Size& imageSize) const;
    // The same for frames read from `area` of the sensor (a cropped mode sees the middle of the
    // table); no area: the frames cover the whole array. Throws std::invalid_argument for an
    // area that cannot hold the frames.
    LensShading at(double kelvin, const cv::Size& frameSize, const std::optional<SensorArea>& area) const;
};

// Throws TuningError naming what cannot be used: a grid of 1 to 64 cells a side, every table of
// its size, gains within (1 / kMaxLensShadingGain, kMaxLensShadingGain), temperatures ascending
// within 1000-30000 K, a strength within [0, 1].
void validateTunedLensShading(const TunedLensShading& shading);

// The light assumed where a tuning has no white-point curve: between tungsten and daylight.
inline constexpr double kUnknownLightKelvin = 5000;

// The primary lens's shading correction for a stream of frames: one measured table (a
// recording's, `stereoisp shading`), or a tuning's tables, whose colour part was measured per
// light and is followed frame by frame, as libcamera's ALSC follows its AWB. Owned by one
// restorer; not thread-safe.
class LensShadingSource {
public:
    // Implicit: a measured table is a source that never changes.
    LensShadingSource(LensShading fixed) : table_(std::move(fixed)) {}
    // The tuning's tables for frames of frameSize read from `area` of the sensor (nullopt: the
    // whole array), starting at kUnknownLightKelvin.
    LensShadingSource(TunedLensShading tuned, const cv::Size& frameSize, std::optional<SensorArea> area);

    const LensShading& table() const { return table_; }
    bool followsLight() const { return tuned_.has_value(); }
    // The table for a light of `kelvin`: remade (and true returned) only when the light moved by
    // more than kStepMired since the table was made; a measured table stays and returns false.
    bool follow(double kelvin);
    static constexpr double kStepMired = 5;

private:
    LensShading table_;
    std::optional<TunedLensShading> tuned_;
    cv::Size frameSize_;
    std::optional<SensorArea> area_;
    double kelvin_ = kUnknownLightKelvin;
};

struct ColourTuning {
    std::string source;                   // the file it was read from
    std::optional<double> blackLevel;     // as a fraction of full scale, when the file gives it
    // By temperature, ascending; empty where the file has none (NoIR modules, whose white
    // balance is grey world: the temperature is then taken as kUnknownLightKelvin).
    std::vector<WhitePoint> whitePoints;
    std::vector<ColourTemperatureMatrix> matrices;  // by temperature, ascending
    // How far (in camera R/G, B/G) an estimated light may lie off the curve on either side
    // (rpi.awb transverse_pos / transverse_neg; lights off the Planckian locus, e.g.
    // fluorescent tubes, lie a little off it).
    double transversePositive = 0, transverseNegative = 0;
    // The white points trace the sensor's measured locus of lights (a tuning file's ct_curve), so
    // estimated lights are kept near it; false where they are only the lights the matrices were
    // calibrated under (a DNG's two), which real lights need not lie between.
    bool whitePointsAreLocus = true;
    // Matrices interpolated linearly in inverse temperature (mired), as the DNG specification
    // does between its two calibrations; else linearly in kelvin, as libcamera's IPA does.
    bool interpolateInMired = false;
    // The file's lens shading (rpi.alsc), when it has one (recordings carry it).
    std::optional<TunedLensShading> lensShading;
    // The sensor's noise at unity gain over full-resolution pixels, of the normalised signal,
    // from rpi.noise (libcamera's profile: sigma = constant + slope sqrt(v) on 16-bit values v,
    // so a = slope^2 / 65536 and b = (constant / 65536)^2); a starting point where nobody has
    // measured the rig (`stereoisp noise`). Not carried by recordings.
    std::optional<NoiseParams> noise;

    // The temperature whose white point is nearest to the light the gains (on camera R, G, B)
    // balance: the gains' (G/R, G/B) projected onto the piecewise-linear white-point curve.
    double colourTemperatureOf(const std::array<double, 3>& whiteBalance) const;
    // Gains moved onto the white-point curve, keeping up to the transverse allowance of their
    // offset from it (G stays as given). Without a curve, the gains as they are.
    std::array<double, 3> constrainedToCurve(const std::array<double, 3>& whiteBalance) const;
    // The matrix at a temperature: linear between the two measured nearest it, the end ones
    // beyond them.
    cv::Matx33d matrixAt(double kelvin) const;
    // The gains (G = 1) that balance a grey under a light on the white-point curve (which must
    // exist), or `across` off it (in camera R/G, B/G, along the curve's left normal).
    std::array<double, 3> whiteBalanceAt(double kelvin, double across = 0) const;
};

// Throws TuningError (without the source: the caller names it) for a tuning that cannot be
// used: no matrices, temperatures not ascending or outside 1000-30000 K, white points not
// positive, matrices singular or non-finite, transverse allowances negative or non-finite.
void validateColourTuning(const ColourTuning& tuning);

// A colour calibration under one light, as a DNG gives it (ColorMatrix1 / 2 with
// CalibrationIlluminant1 / 2, ForwardMatrix1 / 2 where the file has them).
struct IlluminantCalibration {
    double kelvin = 0;        // the light's correlated colour temperature
    double x = 0, y = 0;      // the CIE 1931 xy chromaticity of its white
    cv::Matx33d xyzToCamera;  // CIE XYZ -> camera RGB, not white-balanced (ColorMatrix, calibrations applied)
    // White-balanced reference camera RGB -> CIE XYZ under D50 (the DNG's ForwardMatrix). Phones
    // and Adobe's profiles state it; it is fitted for this direction, where the inverse of
    // ColorMatrix (fitted for the other) is an approximation: preferred when present, as the DNG
    // specification does. Its white point still comes from xyzToCamera.
    std::optional<cv::Matx33d> forwardMatrix;
    // The DNG's AnalogBalance x CameraCalibration (per-unit corrections), already in xyzToCamera.
    cv::Matx33d cameraCalibration = cv::Matx33d::eye();
};

// The light of an EXIF LightSource code (DNG CalibrationIlluminant: 17 standard light A, 21
// D65, 23 D50, 10 cloudy, 14 cool white fluorescent, ...) with xyzToCamera left zero; nullopt
// for 0 (unknown), 255 (other) and codes without a defined light (e.g. 4 flash is taken as D55).
std::optional<IlluminantCalibration> exifLightSource(int code);

// One calibration's white point and white-balanced camera RGB -> linear sRGB matrix (rows
// summing to 1); throws TuningError naming `source` for singular or non-finite matrices.
struct CalibratedColour {
    WhitePoint whitePoint;
    cv::Matx33d cameraToSrgb;
};
CalibratedColour colourOfCalibration(const IlluminantCalibration& calibration, const std::string& source);

// The tuning two or more calibrations imply: under each light, the camera's white point and the
// matrix rendering white-balanced camera RGB to linear sRGB (from the forward matrix and D50 where
// given, else from the inverse colour matrix and the light's white, adapted to D65's by
// Bradford's transform), interpolated in mired; the white points are not a locus. Throws
// TuningError naming `source` for fewer than two calibrations, two of one temperature, or a
// singular or non-finite matrix.
ColourTuning tuningFromCalibrations(std::vector<IlluminantCalibration> calibrations, const std::string& source);

// Reads a libcamera Raspberry Pi tuning file (version 2 JSON: rpi.black_level, rpi.awb's
// ct_curve, rpi.ccm's ccms, rpi.alsc's tables). Throws TuningError naming the file and what is missing or wrong
// (no matrices: a monochrome sensor; a singular or non-finite matrix, temperatures out of order).
ColourTuning readRaspberryPiTuning(const std::string& path);

// The sensors with a tuning file installed (libcamera-ipa's folders), sorted, without ".json".
std::vector<std::string> installedTunings();

// A sensor's name (e.g. "imx219") to the tuning file Debian's libcamera-ipa installs, or a path
// as it is; throws TuningError listing the sensors found when there is no such file.
std::string findTuningFile(const std::string& nameOrPath);

}  // namespace stereoisp
