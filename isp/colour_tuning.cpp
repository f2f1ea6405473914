#include "isp/colour_tuning.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>

namespace stereoisp {
namespace {

namespace fs = std::filesystem;

// Where libcamera installs the Raspberry Pi tuning files: Debian 12's 0.0.3, then the layout
// of later releases (VC4 boards), each under /usr and /usr/local.
const char* const kTuningDirs[] = {
    "/usr/share/libcamera/ipa/raspberrypi",
    "/usr/share/libcamera/ipa/rpi/vc4",
    "/usr/local/share/libcamera/ipa/raspberrypi",
    "/usr/local/share/libcamera/ipa/rpi/vc4",
};

double interpolate(double x, double x0, double x1, double y0, double y1) {
    return x1 == x0 ? y0 : y0 + (y1 - y0) * (x - x0) / (x1 - x0);
}

// Where `kelvin` lies between two temperatures (0 at lo, 1 at hi), linearly in kelvin or in
// mired (1 / K), and its inverse.
double temperatureFraction(double kelvin, double lo, double hi, bool mired) {
    return mired ? interpolate(1 / kelvin, 1 / lo, 1 / hi, 0, 1) : interpolate(kelvin, lo, hi, 0, 1);
}
double temperatureAt(double fraction, double lo, double hi, bool mired) {
    return mired ? 1 / (1 / lo + fraction * (1 / hi - 1 / lo)) : lo + fraction * (hi - lo);
}

struct CurvePoint {
    double kelvin = 0;
    double r = 0, b = 0;            // the nearest point on the curve
    double tangentR = 1, tangentB = 0;  // the curve's direction there (unit)
};

// The white-point curve's nearest point to the light (r, b) = (G/R, G/B) of the gains; its
// temperature linear in kelvin along a segment, or in mired.
CurvePoint nearestOnCurve(const std::vector<WhitePoint>& curve, double r, double b, bool mired = false) {
    double best = std::numeric_limits<double>::infinity();
    CurvePoint out;
    for (std::size_t i = 0; i + 1 < curve.size(); ++i) {
        const WhitePoint& p = curve[i];
        const WhitePoint& q = curve[i + 1];
        const double dr = q.redRatio - p.redRatio, db = q.blueRatio - p.blueRatio;
        const double length2 = dr * dr + db * db;
        const double t = length2 > 0 ? std::clamp(((r - p.redRatio) * dr + (b - p.blueRatio) * db) / length2, 0.0, 1.0) : 0;
        const double cr = p.redRatio + t * dr, cb = p.blueRatio + t * db;
        const double distance2 = (cr - r) * (cr - r) + (cb - b) * (cb - b);
        if (distance2 < best) {
            best = distance2;
            const double length = std::sqrt(length2);
            out = {temperatureAt(t, p.kelvin, q.kelvin, mired), cr, cb, length > 0 ? dr / length : 1,
                   length > 0 ? db / length : 0};
        }
    }
    return out;
}

// CIE XYZ (Y = 1) of a white of chromaticity (x, y).
cv::Vec3d whiteXyz(double x, double y) { return {x / y, 1, (1 - x - y) / y}; }

// Linear sRGB (D65) from CIE XYZ (IEC 61966-2-1).
const cv::Matx33d kXyzToSrgb(3.2404542, -1.5371385, -0.4985314, -0.9692660, 1.8760108, 0.0415560, 0.0556434,
                             -0.2040259, 1.0572252);
// Bradford's cone response matrix, for adapting one white to another.
const cv::Matx33d kBradford(0.8951, 0.2664, -0.1614, -0.7502, 1.7135, 0.0367, 0.0389, -0.0685, 1.0296);
constexpr double kD65x = 0.31271, kD65y = 0.32902;
constexpr double kD50x = 0.34567, kD50y = 0.35850;  // the profile connection space's white (DNG ForwardMatrix)

cv::Matx33d bradfordToD65(double x, double y) {
    const cv::Vec3d from = kBradford * whiteXyz(x, y), to = kBradford * whiteXyz(kD65x, kD65y);
    const cv::Matx33d scale = cv::Matx33d::diag({to[0] / from[0], to[1] / from[1], to[2] / from[2]});
    return kBradford.inv() * scale * kBradford;
}

}  // namespace

LensShading TunedLensShading::at(double kelvin, const cv::Size& imageSize) const {
    // The colour table at a temperature: linear between measured ones, the end ones beyond.
    auto colourAt = [&](const std::vector<ColourTable>& tables) {
        std::vector<float> out(static_cast<std::size_t>(grid.area()), 1.0f);
        if (tables.empty()) return out;
        std::size_t hi = 0;
        while (hi < tables.size() && tables[hi].kelvin < kelvin) ++hi;
        const ColourTable& upper = tables[std::min(hi, tables.size() - 1)];
        const ColourTable& lower = tables[hi == 0 ? 0 : hi - 1];
        const double t = upper.kelvin == lower.kelvin ? 0 : std::clamp((kelvin - lower.kelvin) / (upper.kelvin - lower.kelvin), 0.0, 1.0);
        for (std::size_t i = 0; i < out.size(); ++i)
            out[i] = static_cast<float>(lower.gains[i] + t * (upper.gains[i] - lower.gains[i]));
        return out;
    };
    // libcamera's Raspberry Pi ALSC applies the luminance table at a strength: 1 + (lut - 1) x s.
    std::vector<float> applied(luminance.size());
    for (std::size_t i = 0; i < luminance.size(); ++i)
        applied[i] = static_cast<float>(1 + (luminance[i] - 1) * luminanceStrength);
    const std::size_t brightest = static_cast<std::size_t>(std::min_element(applied.begin(), applied.end()) - applied.begin());
    const std::vector<float> redGains = colourAt(red), blueGains = colourAt(blue);
    LensShading shading;
    shading.imageSize = imageSize;
    const std::vector<float>* colour[3] = {&redGains, nullptr, &blueGains};
    for (int c = 0; c < 3; ++c) {
        shading.gains[c] = cv::Mat(grid, CV_32FC1);
        float* out = shading.gains[c].ptr<float>();
        const float reference = colour[c] ? (*colour[c])[brightest] : 1.0f;
        for (std::size_t i = 0; i < applied.size(); ++i)
            out[i] = applied[i] * (colour[c] ? (*colour[c])[i] / reference : 1.0f);
    }
    validateLensShading(shading);
    return shading;
}

LensShading TunedLensShading::at(double kelvin, const cv::Size& frameSize, const std::optional<SensorArea>& area) const {
    if (!area || area->coversWholeArray()) return at(kelvin, frameSize);
    return lensShadingOverArea(at(kelvin, area->activeArray), *area, frameSize);
}

LensShadingSource::LensShadingSource(TunedLensShading tuned, const cv::Size& frameSize, std::optional<SensorArea> area)
    : table_(tuned.at(kUnknownLightKelvin, frameSize, area)), tuned_(std::move(tuned)), frameSize_(frameSize),
      area_(std::move(area)) {}

bool LensShadingSource::follow(double kelvin) {
    if (!tuned_ || !(kelvin > 0) || std::abs(1e6 / kelvin - 1e6 / kelvin_) <= kStepMired) return false;
    table_ = tuned_->at(kelvin, frameSize_, area_);
    kelvin_ = kelvin;
    return true;
}

void validateTunedLensShading(const TunedLensShading& shading) {
    constexpr int kLargestGrid = 64;
    if (!(shading.grid.width >= 1 && shading.grid.height >= 1 && shading.grid.width <= kLargestGrid &&
          shading.grid.height <= kLargestGrid))
        throw TuningError("lens shading: a grid of " + std::to_string(shading.grid.width) + "x" +
                          std::to_string(shading.grid.height) + " cells (1 to 64 a side)");
    const std::size_t cells = static_cast<std::size_t>(shading.grid.area());
    const std::string grid = std::to_string(shading.grid.width) + "x" + std::to_string(shading.grid.height) + " cells";
    auto checkTable = [&](const std::vector<float>& gains, const std::string& what) {
        if (gains.size() != cells)
            throw TuningError("lens shading: " + std::to_string(gains.size()) + " " + what + " gains for " + grid);
        for (float gain : gains)
            if (!(gain > 1 / kMaxLensShadingGain && gain < kMaxLensShadingGain))
                throw TuningError("lens shading: the " + what + " table holds an impossible gain (" + std::to_string(gain) + ")");
    };
    checkTable(shading.luminance, "luminance");
    if (!(shading.luminanceStrength >= 0 && shading.luminanceStrength <= 1))
        throw TuningError("lens shading: a luminance strength outside 0..1");
    for (const auto& [tables, what] : {std::pair{&shading.red, "red"}, std::pair{&shading.blue, "blue"}}) {
        double previous = 0;
        for (const TunedLensShading::ColourTable& table : *tables) {
            if (!(table.kelvin > 1000 && table.kelvin < 30000 && table.kelvin > previous))
                throw TuningError(std::string("lens shading: ") + what + " tables' temperatures must ascend within 1000-30000 K");
            checkTable(table.gains, what);
            previous = table.kelvin;
        }
    }
}

void validateColourTuning(const ColourTuning& tuning) {
    auto kelvinText = [](double k) { return std::to_string(static_cast<long>(std::lround(k))) + " K"; };
    auto checkTemperature = [&](double kelvin, double previous, const char* what) {
        if (!(kelvin > 1000 && kelvin < 30000)) throw TuningError(std::string(what) + " at an impossible temperature");
        if (kelvin <= previous) throw TuningError(std::string(what) + " temperatures must ascend (" + kelvinText(kelvin) + ")");
    };
    if (tuning.matrices.empty()) throw TuningError("no colour matrices");
    double previous = 0;
    for (const WhitePoint& p : tuning.whitePoints) {
        checkTemperature(p.kelvin, previous, "white point");
        if (!(p.redRatio > 0 && p.blueRatio > 0 && std::isfinite(p.redRatio) && std::isfinite(p.blueRatio)))
            throw TuningError("the white point at " + kelvinText(p.kelvin) + " is not positive and finite");
        previous = p.kelvin;
    }
    if (tuning.whitePoints.size() == 1) throw TuningError("a white-point curve needs two or more points");
    previous = 0;
    for (const ColourTemperatureMatrix& m : tuning.matrices) {
        checkTemperature(m.kelvin, previous, "colour matrix");
        for (double v : m.cameraToSrgb.val)
            if (!std::isfinite(v)) throw TuningError("the colour matrix at " + kelvinText(m.kelvin) + " holds a non-finite value");
        if (std::abs(cv::determinant(m.cameraToSrgb)) < 1e-6)
            throw TuningError("the colour matrix at " + kelvinText(m.kelvin) + " is singular");
        previous = m.kelvin;
    }
    for (double t : {tuning.transversePositive, tuning.transverseNegative})
        if (!(t >= 0 && std::isfinite(t))) throw TuningError("a transverse allowance is negative or not finite");
    if (tuning.lensShading) validateTunedLensShading(*tuning.lensShading);
}

std::optional<IlluminantCalibration> exifLightSource(int code) {
    // CIE chromaticities of the standard lights, the fluorescent ones as CIE F1-F8; the
    // weather codes as the DNG SDK reads them (fine weather D55, cloudy D65, shade D75).
    struct Light {
        int code;
        double kelvin, x, y;
    };
    static constexpr Light kLights[] = {
        {1, 5503, 0.33242, 0.34743},   // daylight: D55
        {2, 4230, 0.37208, 0.37529},   // fluorescent: F2 (cool white)
        {3, 2856, 0.44757, 0.40745},   // tungsten: A
        {4, 5503, 0.33242, 0.34743},   // flash: D55
        {9, 5503, 0.33242, 0.34743},   // fine weather: D55
        {10, 6504, 0.31271, 0.32902},  // cloudy: D65
        {11, 7504, 0.29902, 0.31485},  // shade: D75
        {12, 6430, 0.31310, 0.33727},  // daylight fluorescent: F1
        {13, 5000, 0.34588, 0.35875},  // day white fluorescent: F8
        {14, 4230, 0.37208, 0.37529},  // cool white fluorescent: F2
        {15, 3450, 0.40910, 0.39430},  // white fluorescent: F3
        {17, 2856, 0.44757, 0.40745},  // standard light A
        {18, 4874, 0.34842, 0.35161},  // standard light B
        {19, 6774, 0.31006, 0.31616},  // standard light C
        {20, 5503, 0.33242, 0.34743},  // D55
        {21, 6504, 0.31271, 0.32902},  // D65
        {22, 7504, 0.29902, 0.31485},  // D75
        {23, 5003, 0.34567, 0.35850},  // D50
        {24, 3200, 0.42329, 0.39910},  // ISO studio tungsten
    };
    for (const Light& light : kLights)
        if (light.code == code) {
            IlluminantCalibration calibration;
            calibration.kelvin = light.kelvin;
            calibration.x = light.x;
            calibration.y = light.y;
            calibration.xyzToCamera = cv::Matx33d::zeros();
            return calibration;
        }
    return std::nullopt;
}

CalibratedColour colourOfCalibration(const IlluminantCalibration& c, const std::string& source) {
    auto fail = [&](const std::string& why) { return TuningError(source + ": " + why); };
    const std::string light = std::to_string(static_cast<int>(std::lround(c.kelvin))) + " K";
    for (double v : c.xyzToCamera.val)
        if (!std::isfinite(v)) throw fail("the colour matrix for " + light + " holds a non-finite value");
    if (!(c.y > 0) || std::abs(cv::determinant(c.xyzToCamera)) < 1e-12)
        throw fail("the colour matrix for " + light + " is singular");
    // The camera's response to the light's white: its white point, and the gains balancing it.
    const cv::Vec3d white = whiteXyz(c.x, c.y);
    const cv::Vec3d neutral = c.xyzToCamera * white;
    if (!(neutral[0] > 0 && neutral[1] > 0 && neutral[2] > 0))
        throw fail("the colour matrix for " + light + " gives a white a non-positive camera response");
    const cv::Vec3d balanced = neutral / neutral[1];
    // White-balanced camera RGB -> the light's XYZ -> adapted to D65 -> linear sRGB.
    cv::Matx33d matrix = kXyzToSrgb * bradfordToD65(c.x, c.y) * c.xyzToCamera.inv() * cv::Matx33d::diag(balanced);
    if (c.forwardMatrix) {
        const cv::Matx33d& forward = *c.forwardMatrix;
        for (double v : forward.val)
            if (!std::isfinite(v)) throw fail("the forward matrix for " + light + " holds a non-finite value");
        if (std::abs(cv::determinant(forward)) < 1e-12 || std::abs(cv::determinant(c.cameraCalibration)) < 1e-12)
            throw fail("the forward matrix for " + light + " is singular");
        // DNG: camera -> XYZ(D50) = ForwardMatrix x D x CameraCalibration^-1, D balancing the
        // reference neutral; our input is already balanced (camera / white point).
        const cv::Matx33d toReference = c.cameraCalibration.inv();
        const cv::Vec3d reference = toReference * balanced;
        if (!(reference[0] > 0 && reference[1] > 0 && reference[2] > 0))
            throw fail("the camera calibration for " + light + " gives a white a non-positive response");
        matrix = kXyzToSrgb * bradfordToD65(kD50x, kD50y) * forward *
                 cv::Matx33d::diag({1 / reference[0], 1 / reference[1], 1 / reference[2]}) * toReference *
                 cv::Matx33d::diag(balanced);
    }
    // Rows scaled to sum to 1, so that balanced white stays white (they do up to rounding).
    for (int i = 0; i < 3; ++i) {
        const double sum = matrix(i, 0) + matrix(i, 1) + matrix(i, 2);
        if (!(std::abs(sum) > 1e-9)) throw fail("the colour matrix for " + light + " renders white as black");
        for (int j = 0; j < 3; ++j) matrix(i, j) /= sum;
    }
    return {{c.kelvin, balanced[0], balanced[2]}, matrix};
}

ColourTuning tuningFromCalibrations(std::vector<IlluminantCalibration> calibrations, const std::string& source) {
    auto fail = [&](const std::string& why) { return TuningError(source + ": " + why); };
    if (calibrations.size() < 2) throw fail("two or more colour calibrations are needed for a tuning");
    std::sort(calibrations.begin(), calibrations.end(),
              [](const IlluminantCalibration& a, const IlluminantCalibration& b) { return a.kelvin < b.kelvin; });
    ColourTuning tuning;
    tuning.source = source;
    tuning.whitePointsAreLocus = false;
    tuning.interpolateInMired = true;
    for (const IlluminantCalibration& c : calibrations) {
        const CalibratedColour colour = colourOfCalibration(c, source);
        if (!tuning.whitePoints.empty() && c.kelvin <= tuning.whitePoints.back().kelvin)
            throw fail("two colour calibrations are for the same light (" +
                       std::to_string(static_cast<int>(std::lround(c.kelvin))) + " K)");
        tuning.whitePoints.push_back(colour.whitePoint);
        tuning.matrices.push_back({c.kelvin, colour.cameraToSrgb});
    }
    return tuning;
}

double ColourTuning::colourTemperatureOf(const std::array<double, 3>& wb) const {
    if (whitePoints.size() < 2) return kUnknownLightKelvin;
    if (!(wb[0] > 0 && wb[1] > 0 && wb[2] > 0)) return whitePoints.front().kelvin;
    return nearestOnCurve(whitePoints, wb[1] / wb[0], wb[1] / wb[2], interpolateInMired).kelvin;
}

std::array<double, 3> ColourTuning::constrainedToCurve(const std::array<double, 3>& wb) const {
    if (!whitePointsAreLocus || whitePoints.size() < 2 || !(wb[0] > 0 && wb[1] > 0 && wb[2] > 0)) return wb;
    const double r = wb[1] / wb[0], b = wb[1] / wb[2];
    const CurvePoint c = nearestOnCurve(whitePoints, r, b);
    // The signed offset across the curve (its normal: the tangent turned a quarter left).
    const double normalR = -c.tangentB, normalB = c.tangentR;
    const double across = (r - c.r) * normalR + (b - c.b) * normalB;
    const double kept = std::clamp(across, -transverseNegative, transversePositive);
    const double nr = c.r + kept * normalR, nb = c.b + kept * normalB;
    if (!(nr > 0 && nb > 0)) return {wb[1] / c.r, wb[1], wb[1] / c.b};
    return {wb[1] / nr, wb[1], wb[1] / nb};
}

cv::Matx33d ColourTuning::matrixAt(double kelvin) const {
    if (matrices.empty()) throw std::logic_error("colour tuning without matrices");
    if (kelvin <= matrices.front().kelvin) return matrices.front().cameraToSrgb;
    if (kelvin >= matrices.back().kelvin) return matrices.back().cameraToSrgb;
    std::size_t i = 1;
    while (matrices[i].kelvin < kelvin) ++i;
    const ColourTemperatureMatrix& lo = matrices[i - 1];
    const ColourTemperatureMatrix& hi = matrices[i];
    const double t = temperatureFraction(kelvin, lo.kelvin, hi.kelvin, interpolateInMired);
    return lo.cameraToSrgb * (1 - t) + hi.cameraToSrgb * t;
}

std::array<double, 3> ColourTuning::whiteBalanceAt(double kelvin, double across) const {
    if (whitePoints.size() < 2) throw std::logic_error("colour tuning without a white-point curve");
    const double k = std::clamp(kelvin, whitePoints.front().kelvin, whitePoints.back().kelvin);
    std::size_t i = 1;
    while (i + 1 < whitePoints.size() && whitePoints[i].kelvin < k) ++i;
    const WhitePoint& lo = whitePoints[i - 1];
    const WhitePoint& hi = whitePoints[i];
    const double t = temperatureFraction(k, lo.kelvin, hi.kelvin, interpolateInMired);
    double r = lo.redRatio + t * (hi.redRatio - lo.redRatio);
    double b = lo.blueRatio + t * (hi.blueRatio - lo.blueRatio);
    if (across != 0) {
        const double dr = hi.redRatio - lo.redRatio, db = hi.blueRatio - lo.blueRatio;
        const double length = std::hypot(dr, db);
        if (length > 0) r += across * -db / length, b += across * dr / length;
    }
    return {1 / r, 1, 1 / b};
}

ColourTuning readRaspberryPiTuning(const std::string& path) {
    auto fail = [&](const std::string& why) { return TuningError(path + ": " + why); };
    std::error_code error;
    if (!fs::is_regular_file(path, error)) throw fail("no such tuning file");
    cv::FileStorage file;
    try {
        file.open(path, cv::FileStorage::READ | cv::FileStorage::FORMAT_JSON);
    } catch (const cv::Exception& e) {
        throw fail(std::string("not a readable JSON tuning file (") + e.err + ")");
    }
    if (!file.isOpened()) throw fail("cannot be read as JSON");
    const cv::FileNode algorithms = file["algorithms"];
    if (!algorithms.isSeq())
        throw fail("has no \"algorithms\" list (a libcamera Raspberry Pi tuning file of version 2 is expected)");
    ColourTuning tuning;
    tuning.source = path;
    auto number = [&](const cv::FileNode& node, const std::string& what) {
        if (!node.isReal() && !node.isInt()) throw fail(what + " is not a number");
        const double value = node.real();
        if (!std::isfinite(value)) throw fail(what + " is not finite");
        return value;
    };
    for (const cv::FileNode& algorithm : algorithms) {
        if (const cv::FileNode black = algorithm["rpi.black_level"]; black.isMap() && !black["black_level"].empty()) {
            const double level = number(black["black_level"], "rpi.black_level black_level");
            if (level < 0 || level >= 65535) throw fail("rpi.black_level black_level must be within 0..65535");
            tuning.blackLevel = level / 65536.0;  // the files count in 16 bits
        }
        if (const cv::FileNode noise = algorithm["rpi.noise"]; noise.isMap() && !noise["reference_slope"].empty()) {
            const double slope = number(noise["reference_slope"], "rpi.noise reference_slope");
            const double constant =
                noise["reference_constant"].empty() ? 0 : number(noise["reference_constant"], "rpi.noise reference_constant");
            if (slope < 0 || slope > 256 || constant < 0 || constant > 65535)
                throw fail("rpi.noise reference_slope / reference_constant must be a sensor's noise (0..256, 0..65535)");
            if (slope > 0 || constant > 0) tuning.noise = NoiseParams{slope * slope / 65536.0, std::pow(constant / 65536.0, 2)};
        }
        if (const cv::FileNode awb = algorithm["rpi.awb"]; awb.isMap() && !awb["ct_curve"].empty()) {
            if (!awb["transverse_pos"].empty()) tuning.transversePositive = std::abs(number(awb["transverse_pos"], "transverse_pos"));
            if (!awb["transverse_neg"].empty()) tuning.transverseNegative = std::abs(number(awb["transverse_neg"], "transverse_neg"));
            const cv::FileNode curve = awb["ct_curve"];
            if (!curve.isSeq() || curve.size() % 3 != 0) throw fail("rpi.awb ct_curve must be triples (ct, r, b)");
            for (std::size_t i = 0; i < curve.size(); i += 3) {
                WhitePoint p{number(curve[static_cast<int>(i)], "ct_curve"), number(curve[static_cast<int>(i + 1)], "ct_curve"),
                             number(curve[static_cast<int>(i + 2)], "ct_curve")};
                if (!(p.kelvin > 1000 && p.kelvin < 30000 && p.redRatio > 0 && p.blueRatio > 0))
                    throw fail("rpi.awb ct_curve has an impossible point (" + std::to_string(p.kelvin) + " K)");
                if (!tuning.whitePoints.empty() && p.kelvin <= tuning.whitePoints.back().kelvin)
                    throw fail("rpi.awb ct_curve temperatures must ascend");
                tuning.whitePoints.push_back(p);
            }
        }
        if (const cv::FileNode ccm = algorithm["rpi.ccm"]; ccm.isMap()) {
            const cv::FileNode list = ccm["ccms"];
            if (!list.isSeq()) throw fail("rpi.ccm has no ccms list");
            for (const cv::FileNode& entry : list) {
                const cv::FileNode values = entry["ccm"];
                if (!values.isSeq() || values.size() != 9) throw fail("an rpi.ccm matrix must have 9 values");
                ColourTemperatureMatrix m;
                m.kelvin = number(entry["ct"], "rpi.ccm ct");
                for (int k = 0; k < 9; ++k) m.cameraToSrgb.val[k] = number(values[k], "rpi.ccm value");
                if (std::abs(cv::determinant(m.cameraToSrgb)) < 1e-6)
                    throw fail("the rpi.ccm matrix at " + std::to_string(m.kelvin) + " K is singular");
                if (!tuning.matrices.empty() && m.kelvin <= tuning.matrices.back().kelvin)
                    throw fail("rpi.ccm temperatures must ascend");
                tuning.matrices.push_back(m);
            }
        }
        if (const cv::FileNode alsc = algorithm["rpi.alsc"]; alsc.isMap() && !alsc["luminance_lut"].empty()) {
            TunedLensShading shading;
            shading.grid = {16, 12};  // the Raspberry Pi ISP's ALSC grid
            auto table = [&](const cv::FileNode& node, const std::string& what) {
                if (!node.isSeq() || node.size() != static_cast<std::size_t>(shading.grid.area()))
                    throw fail("rpi.alsc " + what + " must have " + std::to_string(shading.grid.area()) + " values");
                std::vector<float> gains;
                for (const cv::FileNode& value : node) gains.push_back(static_cast<float>(number(value, "rpi.alsc " + what)));
                return gains;
            };
            shading.luminance = table(alsc["luminance_lut"], "luminance_lut");
            if (!alsc["luminance_strength"].empty())
                shading.luminanceStrength = std::clamp(number(alsc["luminance_strength"], "luminance_strength"), 0.0, 1.0);
            for (const auto& [key, list] : {std::pair{"calibrations_Cr", &shading.red}, std::pair{"calibrations_Cb", &shading.blue}}) {
                const cv::FileNode calibrations = alsc[key];
                if (calibrations.empty()) continue;
                if (!calibrations.isSeq()) throw fail(std::string("rpi.alsc ") + key + " is not a list");
                for (const cv::FileNode& entry : calibrations)
                    list->push_back({number(entry["ct"], std::string("rpi.alsc ") + key + " ct"),
                                     table(entry["table"], std::string(key) + " table")});
            }
            // Gains and temperatures checked as a recording's tables are.
            try {
                validateTunedLensShading(shading);
            } catch (const TuningError& e) {
                throw fail(std::string("rpi.alsc: ") + e.what());
            }
            tuning.lensShading = std::move(shading);
        }
    }
    if (tuning.matrices.empty()) throw fail("has no rpi.ccm colour matrices (a monochrome sensor?)");
    if (tuning.whitePoints.size() == 1) throw fail("rpi.awb ct_curve needs two or more points");
    return tuning;
}

std::vector<std::string> installedTunings() {
    std::vector<std::string> found;
    std::error_code error;
    for (const char* dir : kTuningDirs)
        for (fs::directory_iterator it(dir, error), end; !error && it != end; it.increment(error))
            if (it->path().extension() == ".json") found.push_back(it->path().stem().string());
    std::sort(found.begin(), found.end());
    found.erase(std::unique(found.begin(), found.end()), found.end());
    return found;
}

std::string findTuningFile(const std::string& nameOrPath) {
    const bool isPath = nameOrPath.find('/') != std::string::npos ||
                        (nameOrPath.size() > 5 && nameOrPath.substr(nameOrPath.size() - 5) == ".json");
    if (isPath) return nameOrPath;
    std::error_code error;
    for (const char* dir : kTuningDirs) {
        const fs::path candidate = fs::path(dir) / (nameOrPath + ".json");
        if (fs::is_regular_file(candidate, error)) return candidate.string();
    }
    std::string list;
    for (const std::string& name : installedTunings()) list += (list.empty() ? "" : ", ") + name;
    throw TuningError("no tuning file for sensor '" + nameOrPath + "' (" +
                      (list.empty() ? std::string("none installed: apt-get install libcamera-ipa, or give a file's path")
                                    : "installed: " + list) +
                      ")");
}

}  // namespace stereoisp
