// Sensor colour tuning from the Raspberry Pi tuning files Debian's libcamera-ipa installs
// (scripts/setup.sh installs the package): white-point curve, matrices per colour temperature,
// and files that cannot be used refused by name.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "isp/colour.h"
#include "isp/colour_tuning.h"
#include "isp/mosaic.h"
#include "isp/restorer.h"
#include "temp_dir.h"

using namespace stereoisp;
using stereoisp::fixtures::TempDir;
using stereoisp::fixtures::writeFile;

namespace {

std::string errorOf(const std::function<void()>& what) {
    try {
        what();
    } catch (const TuningError& e) {
        return e.what();
    }
    return "";
}

std::string write(const TempDir& dir, const std::string& name, const std::string& text) {
    writeFile(dir / name, text);
    return (dir / name).string();
}

const char* const kTwoPointTuning = R"({"version": 2.0, "target": "bcm2835", "algorithms": [
  {"rpi.black_level": {"black_level": 4096}},
  {"rpi.awb": {"ct_curve": [2850.0, 0.8, 0.4, 6500.0, 0.5, 0.7]}},
  {"rpi.ccm": {"ccms": [{"ct": 2850, "ccm": [2.0, -0.5, -0.5, -0.4, 1.8, -0.4, -0.2, -0.8, 2.0]},
                        {"ct": 6500, "ccm": [1.6, -0.4, -0.2, -0.3, 1.6, -0.3, -0.1, -0.5, 1.6]}]}}]})";

}  // namespace

TEST(ColourTuning, ReadsTheShippedImx219Tuning) {
    const std::string path = findTuningFile("imx219");
    ASSERT_TRUE(std::filesystem::exists(path)) << "libcamera-ipa is not installed (scripts/setup.sh installs it)";
    const ColourTuning tuning = readRaspberryPiTuning(path);
    EXPECT_EQ(tuning.source, path);
    ASSERT_TRUE(tuning.blackLevel);
    EXPECT_DOUBLE_EQ(*tuning.blackLevel, 4096.0 / 65536.0);  // 64 in 10 bits
    EXPECT_EQ(tuning.whitePoints.size(), 7u);
    EXPECT_EQ(tuning.matrices.size(), 8u);
    for (const ColourTemperatureMatrix& m : tuning.matrices)
        for (int row = 0; row < 3; ++row)  // white stays white: rows sum to one
            EXPECT_NEAR(m.cameraToSrgb(row, 0) + m.cameraToSrgb(row, 1) + m.cameraToSrgb(row, 2), 1.0, 2e-3) << m.kelvin;
    // A tungsten white point needs more red gain and less blue gain than daylight.
    const auto tungsten = tuning.whiteBalanceAt(2850), daylight = tuning.whiteBalanceAt(6500);
    EXPECT_LT(tungsten[0], daylight[0]);
    EXPECT_GT(tungsten[2], daylight[2]);
}

// rpi.noise: sigma = constant + slope sqrt(v) on 16-bit values, i.e. variance slope^2 x / 65536
// of the normalised signal: 4860 electrons at full scale for an IMX219, 3630 for an OV5647.
TEST(ColourTuning, TheNoiseProfileIsReadAsTheNormalisedSignalsVariance) {
    const ColourTuning imx219 = readRaspberryPiTuning(findTuningFile("imx219"));
    ASSERT_TRUE(imx219.noise);
    EXPECT_NEAR(imx219.noise->a, 3.67 * 3.67 / 65536, 1e-12);
    EXPECT_EQ(imx219.noise->b, 0.0);
    EXPECT_NEAR(1 / readRaspberryPiTuning(findTuningFile("ov5647")).noise->a, 3628, 1);
    // A 2x2-binned mode averages four pixels: a quarter of the variance.
    const NoiseParams binned = noiseOfMode(*imx219.noise, SensorArea{{3280, 2464}, {1008, 760, 1280, 960}}, {640, 480});
    EXPECT_NEAR(binned.a, imx219.noise->a / 4, 1e-15);
    const NoiseParams cropped = noiseOfMode(*imx219.noise, SensorArea{{3280, 2464}, {680, 692, 1920, 1080}}, {1920, 1080});
    EXPECT_EQ(cropped.a, imx219.noise->a) << "a crop read pixel for pixel";
}

TEST(ColourTuning, TemperatureFromGainsAndMatricesFollowingIt) {
    TempDir dir;
    const ColourTuning tuning = readRaspberryPiTuning(write(dir, "two.json", kTwoPointTuning));
    // The gains of a white point give its temperature back, on and between the points.
    for (double kelvin : {2850.0, 3500.0, 4675.0, 6500.0})
        EXPECT_NEAR(tuning.colourTemperatureOf(tuning.whiteBalanceAt(kelvin)), kelvin, 1.0) << kelvin;
    // Gains off the curve go to the nearest point on it; beyond its ends, to the ends.
    const auto mid = tuning.whiteBalanceAt(4675);
    EXPECT_NEAR(tuning.colourTemperatureOf({mid[0] * 1.02, 1, mid[2] * 1.02}), 4675, 150);
    EXPECT_DOUBLE_EQ(tuning.colourTemperatureOf({1 / 0.95, 1, 1 / 0.25}), 2850);
    EXPECT_DOUBLE_EQ(tuning.colourTemperatureOf({1 / 0.4, 1, 1 / 0.8}), 6500);
    // The exposure gain on green does not change the light.
    EXPECT_NEAR(tuning.colourTemperatureOf({mid[0] * 3, 3, mid[2] * 3}), 4675, 1.0);
    // Matrices: the measured ones at their temperatures, linear between, the ends beyond.
    EXPECT_EQ(tuning.matrixAt(2850), tuning.matrices[0].cameraToSrgb);
    EXPECT_EQ(tuning.matrixAt(2000), tuning.matrices[0].cameraToSrgb);
    EXPECT_EQ(tuning.matrixAt(9000), tuning.matrices[1].cameraToSrgb);
    EXPECT_NEAR(tuning.matrixAt(4675)(0, 0), 1.8, 1e-12);
    EXPECT_NEAR(tuning.matrixAt(4675)(2, 1), -0.65, 1e-12);
}

TEST(ColourTuning, EveryShippedColourSensorLoadsAndMonochromeOnesAreRefusedByName) {
    int curves = 0, withoutCurve = 0, refused = 0;
    std::error_code error;
    for (const auto& entry : std::filesystem::directory_iterator("/usr/share/libcamera/ipa/raspberrypi", error)) {
        const std::string path = entry.path().string();
        const std::string name = entry.path().stem().string();
        if (name.find("mono") != std::string::npos) {
            const std::string why = errorOf([&] { readRaspberryPiTuning(path); });
            EXPECT_EQ(why, path + ": has no rpi.ccm colour matrices (a monochrome sensor?)");
            ++refused;
            continue;
        }
        const ColourTuning tuning = readRaspberryPiTuning(path);
        EXPECT_FALSE(tuning.matrices.empty()) << name;
        if (tuning.whitePoints.empty()) {
            // NoIR modules, imx290, uncalibrated: grey-world white balance, no light to follow.
            EXPECT_EQ(tuning.colourTemperatureOf({2, 1, 1.5}), kUnknownLightKelvin) << name;
            ++withoutCurve;
        } else {
            ++curves;
        }
    }
    EXPECT_GE(curves, 8) << "imx219, imx296, imx378, imx477, imx519, ov5647, ... (libcamera-ipa)";
    EXPECT_GE(withoutCurve, 4);
    EXPECT_EQ(refused, 2) << "imx296_mono, ov9281_mono";
}

// The file's lens shading (rpi.alsc) for the module's own lens: the luminance table at the
// file's strength, red and blue relative to green from the flat-field tables, 1 at the brightest
// cell.
TEST(ColourTuning, TheShippedImx219TuningsLensShadingBrightensTheCornersAtItsStrength) {
    const ColourTuning tuning = readRaspberryPiTuning(findTuningFile("imx219"));
    ASSERT_TRUE(tuning.lensShading);
    const TunedLensShading& alsc = *tuning.lensShading;
    EXPECT_EQ(alsc.grid, cv::Size(16, 12));
    EXPECT_DOUBLE_EQ(alsc.luminanceStrength, 0.7);
    ASSERT_EQ(alsc.red.size(), 3u);
    EXPECT_DOUBLE_EQ(alsc.red.front().kelvin, 3000);
    const LensShading shading = alsc.at(5000, {1640, 1232});
    EXPECT_EQ(shading.imageSize, cv::Size(1640, 1232));
    EXPECT_EQ(shading.grid(), cv::Size(16, 12));
    double greenMin = 0, greenMax = 0;
    cv::minMaxLoc(shading.gains[1], &greenMin, &greenMax);
    const float lutMax = *std::max_element(alsc.luminance.begin(), alsc.luminance.end());
    EXPECT_NEAR(greenMin, 1, 0.01) << "green is 1 at the brightest cell";
    EXPECT_NEAR(greenMax, 1 + (lutMax - 1) * 0.7, 1e-5) << "the luminance table at the file's strength";
    // The corners need more light than the centre, red more than green (the IR filter cuts more
    // red at oblique angles: the flat field's G/R rises towards the edges).
    const float corner = shading.gains[1].at<float>(0, 0), centre = shading.gains[1].at<float>(6, 8);
    EXPECT_GT(corner, 1.8f * centre);
    EXPECT_GT(shading.gains[0].at<float>(6, 0) / shading.gains[1].at<float>(6, 0), 1.15f);
    EXPECT_NO_THROW(validateLensShading(shading));
    // Colour tables follow the light between the measured ones.
    const LensShading warm = alsc.at(3000, {1640, 1232}), cool = alsc.at(6000, {1640, 1232});
    EXPECT_NE(cv::norm(warm.gains[0], cool.gains[0]), 0.0);
}

// An IMX219's 1080p mode reads the middle 1920x1080 of its 3280x2464 array: the tuning's table,
// made for the whole array, must be mapped onto it, or its frames' edges get the lens corners'
// gains (about twice what they need).
TEST(ColourTuning, TheTuningsLensShadingFollowsACroppedMode) {
    const ColourTuning tuning = readRaspberryPiTuning(findTuningFile("imx219"));
    const TunedLensShading& alsc = *tuning.lensShading;
    const SensorArea mode1080p{{3280, 2464}, {680, 692, 1920, 1080}};
    const LensShading whole = alsc.at(5000, {1920, 1080});  // as if the frames were the whole array
    const LensShading cropped = alsc.at(5000, {1920, 1080}, mode1080p);
    double wholeMax = 0, croppedMax = 0;
    cv::minMaxLoc(whole.gains[1], nullptr, &wholeMax);
    cv::minMaxLoc(cropped.gains[1], nullptr, &croppedMax);
    EXPECT_GT(wholeMax, 1.8);
    EXPECT_LT(croppedMax, 1 + 0.5 * (wholeMax - 1)) << "the middle of the lens falls off far less";
    // Mapped: the crop's corner is the whole table's gain at that point of the array.
    const cv::Mat wholeMap = lensShadingGainMap(alsc.at(5000, {3280, 2464}));
    const float atCropCorner = wholeMap.at<cv::Vec3f>(692, 680)[1];
    EXPECT_NEAR(lensShadingGainMap(cropped).at<cv::Vec3f>(0, 0)[1], atCropCorner, 0.02 * atCropCorner);
    // A mode reading the whole array, binned: the table as it was.
    const LensShading binned = alsc.at(5000, {1640, 1232}, SensorArea{{3280, 2464}, {0, 0, 3280, 2464}});
    EXPECT_EQ(cv::norm(binned.gains[0], alsc.at(5000, {1640, 1232}).gains[0], cv::NORM_INF), 0.0);
}

// The tuning's colour shading was measured per light; the restorer follows each frame's light
// (the one its white balance implies), as libcamera's ALSC follows its AWB: a grey card under
// tungsten, shaded as the tuning says the lens shades tungsten light, comes out grey to the
// corners; the 5000 K tables alone leave the corners tinted.
TEST(ColourTuning, TheTuningsColourShadingFollowsTheLight) {
    const ColourTuning tuning = readRaspberryPiTuning(findTuningFile("imx219"));
    const TunedLensShading& alsc = *tuning.lensShading;
    const cv::Size frame(320, 240);
    LensShadingSource source(alsc, frame, std::nullopt);
    EXPECT_TRUE(source.followsLight());
    EXPECT_FALSE(source.follow(5020)) << "within 5 mired of 5000 K: the table stays";
    ASSERT_TRUE(source.follow(3000));
    EXPECT_EQ(cv::norm(source.table().gains[0], alsc.at(3000, frame).gains[0], cv::NORM_INF), 0.0);
    LensShadingSource measured(alsc.at(3000, frame));
    EXPECT_FALSE(measured.follow(6000)) << "a measured table does not change";

    const double kelvin = 3000;
    const std::array<double, 3> wb = tuning.whiteBalanceAt(kelvin);
    const cv::Mat gains = lensShadingGainMap(alsc.at(kelvin, frame));
    cv::Mat camera(frame, CV_32FC3);
    for (int y = 0; y < frame.height; ++y)
        for (int x = 0; x < frame.width; ++x)
            for (int c = 0; c < 3; ++c)
                camera.at<cv::Vec3f>(y, x)[c] = static_cast<float>(0.3 / wb[c] / gains.at<cv::Vec3f>(y, x)[c]);
    const BayerFormat format(BayerFormat::Order::RGGB, 10);
    const cv::Mat mosaic = mosaicFromRgb(camera, format);
    ColourMetadata colour;
    colour.whiteBalance = wb;
    auto restoreWith = [&](LensShadingSource shading) {
        ColourStageOptions stages;
        stages.lensShading = shading;
        stages.tuning = tuning;
        auto restorer = makeLinearColourRestorer(makeBilinearRestorer(), std::nullopt, colour, stages);
        return restorer->restore({mosaic, nullptr, format, {}});
    };
    // Red against green near a corner (clear of the demosaic's border) and at the centre.
    auto cornerTint = [](const cv::Mat& rgb) {
        const cv::Vec3f corner = rgb.at<cv::Vec3f>(4, 4), centre = rgb.at<cv::Vec3f>(rgb.rows / 2, rgb.cols / 2);
        return std::abs(std::log((corner[0] / corner[1]) / (centre[0] / centre[1]))) +
               std::abs(std::log((corner[2] / corner[1]) / (centre[2] / centre[1])));
    };
    const double following = cornerTint(restoreWith(LensShadingSource(alsc, frame, std::nullopt)));
    const double at5000 = cornerTint(restoreWith(LensShadingSource(alsc.at(kUnknownLightKelvin, frame))));
    EXPECT_LT(following, 0.01) << following;
    EXPECT_GT(at5000, 3 * following) << "following " << following << ", the 5000 K tables " << at5000;
}

TEST(ColourTuning, FilesThatCannotBeUsedAreRefusedByFileAndProblem) {
    TempDir dir;
    auto refused = [&](const std::string& name, const std::string& text) {
        const std::string path = write(dir, name, text);
        const std::string why = errorOf([&] { readRaspberryPiTuning(path); });
        EXPECT_EQ(why.rfind(path + ": ", 0), 0u) << why;
        return why;
    };
    EXPECT_NE(refused("broken.json", "{\"algorithms\": [").find("JSON"), std::string::npos);
    EXPECT_NE(refused("old.json", R"({"rpi.awb": {}})").find("\"algorithms\""), std::string::npos);
    std::string text = kTwoPointTuning;
    EXPECT_NE(refused("singular.json", std::string(text).replace(text.find("2.0, -0.5, -0.5"), 15, "1.0, 1.0, 1.0,"))
                  .find("singular"),
              std::string::npos);
    EXPECT_NE(refused("order.json", std::string(text).replace(text.find("6500.0"), 6, "2000.0")).find("ascend"),
              std::string::npos);
    EXPECT_NE(refused("nan.json", std::string(text).replace(text.find("0.8,"), 3, "NaN")).find("JSON"), std::string::npos);
    EXPECT_NE(refused("text.json", std::string(text).replace(text.find("0.8,"), 3, "\"x\"")).find("ct_curve is not a number"),
              std::string::npos);
    EXPECT_NE(refused("one.json", std::string(text).replace(text.find(", 6500.0, 0.5, 0.7"), 18, "")).find("two or more"),
              std::string::npos);
    // A lens-shading table of the wrong size, and one with an impossible gain.
    // (the tuning's last "]}" closes the algorithms and the file)
    const std::string alsc = std::string(text).replace(text.rfind("]}"), 2, R"(, {"rpi.alsc": {"luminance_lut": [1.0, 2.0]}}]})");
    EXPECT_NE(refused("alsc.json", alsc).find("rpi.alsc luminance_lut must have 192 values"), std::string::npos);
    std::string lut = "1.0";
    for (int i = 1; i < 192; ++i) lut += i == 100 ? ", 40.0" : ", 1.5";
    const std::string huge = std::string(text).replace(text.rfind("]}"), 2, R"(, {"rpi.alsc": {"luminance_lut": [)" + lut + "]}}]}");
    EXPECT_NE(refused("huge.json", huge).find("impossible gain"), std::string::npos);
    EXPECT_FALSE(readRaspberryPiTuning(write(dir, "plain.json", text)).lensShading) << "no rpi.alsc: no table";
    EXPECT_FALSE(readRaspberryPiTuning(write(dir, "plain.json", text)).noise) << "no rpi.noise: no profile";
    const std::string noisy = std::string(text).replace(text.rfind("]}"), 2, R"(, {"rpi.noise": {"reference_slope": -3}}]})");
    EXPECT_NE(refused("noise.json", noisy).find("rpi.noise reference_slope"), std::string::npos);
    EXPECT_NE(errorOf([&] { readRaspberryPiTuning((dir / "none.json").string()); }).find("no such tuning file"),
              std::string::npos);
    const std::string unknown = errorOf([] { findTuningFile("imx999"); });
    EXPECT_NE(unknown.find("no tuning file for sensor 'imx999'"), std::string::npos) << unknown;
    EXPECT_NE(unknown.find("imx219"), std::string::npos) << "lists what is installed: " << unknown;
    EXPECT_EQ(findTuningFile("./mine.json"), "./mine.json");
    const std::vector<std::string> installed = installedTunings();
    EXPECT_NE(std::find(installed.begin(), installed.end(), "imx219"), installed.end());
    EXPECT_TRUE(std::is_sorted(installed.begin(), installed.end()));
}

namespace {

// Linear camera RGB of a smooth scene under a light of `kelvin` as the tuned sensor sees it
// (before white balance): the sRGB scene through the inverse of the sensor's matrix there,
// divided by the gains that balance that light.
cv::Mat sensorView(const ColourTuning& tuning, double kelvin, const cv::Mat& linearSrgb) {
    const cv::Matx33d rgbToCamera = tuning.matrixAt(kelvin).inv();
    cv::Mat camera;
    cv::transform(linearSrgb, camera, cv::Matx33f(rgbToCamera));
    const auto gains = tuning.whiteBalanceAt(kelvin);
    cv::multiply(camera, cv::Scalar(1 / gains[0], 1 / gains[1], 1 / gains[2]), camera);
    return cv::max(camera, 0.0);
}

cv::Mat smoothScene() {
    cv::Mat rgb(48, 64, CV_32FC3);
    for (int y = 0; y < rgb.rows; ++y)
        for (int x = 0; x < rgb.cols; ++x)
            rgb.at<cv::Vec3f>(y, x) = {0.1f + 0.5f * x / rgb.cols, 0.15f + 0.4f * y / rgb.rows, 0.3f + 0.2f * std::sin(0.1f * (x + y))};
    return rgb;
}

double meanAbsoluteDifference(const cv::Mat& a, const cv::Mat& b) {
    cv::Mat diff;
    cv::absdiff(a, b, diff);
    const cv::Scalar m = cv::mean(diff);
    return (m[0] + m[1] + m[2]) / 3;
}

}  // namespace

TEST(ColourTuning, TheRestorerRendersATungstenSceneWithTheTungstenMatrix) {
    const ColourTuning tuning = readRaspberryPiTuning(findTuningFile("imx219"));
    const BayerFormat format(BayerFormat::Order::RGGB, 10);
    const cv::Mat scene = smoothScene();
    const double kelvin = 2900;
    const cv::Mat mosaic = mosaicFromRgb(sensorView(tuning, kelvin, scene), format);
    ColourMetadata colour;
    colour.whiteBalance = tuning.whiteBalanceAt(kelvin);  // e.g. a DNG's as-shot neutral
    colour.cameraToSrgb = tuning.matrixAt(6500);          // one daylight matrix: what a plain matrix gives
    auto plain = makeLinearColourRestorer(makeBilinearRestorer(), std::nullopt, colour);
    ColourStageOptions tunedStages;
    tunedStages.tuning = tuning;
    auto tuned = makeLinearColourRestorer(makeBilinearRestorer(), std::nullopt, colour, tunedStages);
    const cv::Mat withDaylight = plain->restore({mosaic, nullptr, format, {}});
    const cv::Mat withTuning = tuned->restore({mosaic, nullptr, format, {}});
    ASSERT_TRUE(tuned->colourUsed());
    EXPECT_NEAR(tuned->colourUsed()->colourTemperature, kelvin, 30);
    EXPECT_EQ(tuned->colourUsed()->cameraToSrgb, tuning.matrixAt(tuned->colourUsed()->colourTemperature));
    EXPECT_EQ(plain->colourUsed()->colourTemperature, 0.0);
    // The truth: the scene itself through the display tone (demosaicking the smooth scene costs
    // little next to the wrong matrix).
    const cv::Mat truth = cameraToDisplay(scene, cv::Matx33d::eye());
    const double tunedError = meanAbsoluteDifference(withTuning, truth), daylightError = meanAbsoluteDifference(withDaylight, truth);
    EXPECT_LT(tunedError, 0.01);
    EXPECT_GT(daylightError, 3 * tunedError) << "tuned " << tunedError << ", daylight matrix " << daylightError;
}

TEST(ColourTuning, EstimatedGainsAreKeptNearTheWhitePointCurve) {
    const ColourTuning tuning = readRaspberryPiTuning(findTuningFile("imx219"));
    ASSERT_GT(tuning.transversePositive, 0);
    const auto onCurve = tuning.whiteBalanceAt(4000);
    // Far off the curve (a green cast): pulled back to within the transverse allowance.
    const std::array<double, 3> off = tuning.whiteBalanceAt(4000, 0.3);
    const auto kept = tuning.constrainedToCurve(off);
    const auto back = tuning.whiteBalanceAt(tuning.colourTemperatureOf(kept));
    const double across = std::hypot(1 / kept[0] - 1 / back[0], 1 / kept[2] - 1 / back[2]);
    EXPECT_LE(across, std::max(tuning.transversePositive, tuning.transverseNegative) + 1e-6);
    EXPECT_NEAR(tuning.colourTemperatureOf(kept), 4000, 150);
    // On the curve and within the allowance: unchanged; green's gain (the exposure) stays.
    const auto same = tuning.constrainedToCurve({onCurve[0] * 2, 2, onCurve[2] * 2});
    EXPECT_NEAR(same[0], onCurve[0] * 2, 1e-9);
    EXPECT_NEAR(same[2], onCurve[2] * 2, 1e-9);
    EXPECT_DOUBLE_EQ(same[1], 2);
    const auto slightly = tuning.whiteBalanceAt(4000, tuning.transversePositive / 2);
    const auto keptSlightly = tuning.constrainedToCurve(slightly);
    EXPECT_NEAR(keptSlightly[0], slightly[0], 1e-6);
    EXPECT_NEAR(keptSlightly[2], slightly[2], 1e-6);
}

namespace {

// sRGB (D65) <-> CIE XYZ and Bradford's cone space: the standard constants, independent of the
// code under test.
const cv::Matx33d kSrgbToXyz(0.4124564, 0.3575761, 0.1804375, 0.2126729, 0.7151522, 0.0721750, 0.0193339, 0.1191920,
                             0.9503041);
const cv::Matx33d kBradfordCones(0.8951, 0.2664, -0.1614, -0.7502, 1.7135, 0.0367, 0.0389, -0.0685, 1.0296);

cv::Vec3d xyzOfWhite(double x, double y) { return {x / y, 1, (1 - x - y) / y}; }

// A camera calibrated as a phone's DNG states it: XYZ -> camera under light A and under D65
// (two different sensor responses, as real calibrations are).
IlluminantCalibration calibrationUnder(int exifCode, const cv::Matx33d& rgbToCamera) {
    IlluminantCalibration c = *exifLightSource(exifCode);
    c.xyzToCamera = rgbToCamera * kSrgbToXyz.inv();
    return c;
}
const cv::Matx33d kCameraA(0.70, 0.25, 0.05, 0.15, 0.75, 0.10, 0.05, 0.30, 0.65);
const cv::Matx33d kCameraD65(0.65, 0.28, 0.07, 0.12, 0.78, 0.10, 0.04, 0.26, 0.70);

}  // namespace

TEST(ColourTuning, ADngsTwoCalibrationsRenderColoursUnderEachLightAndFollowTheLightBetween) {
    EXPECT_DOUBLE_EQ(exifLightSource(17)->kelvin, 2856);
    EXPECT_DOUBLE_EQ(exifLightSource(21)->kelvin, 6504);
    EXPECT_DOUBLE_EQ(exifLightSource(23)->kelvin, 5003);
    EXPECT_FALSE(exifLightSource(0)) << "unknown";
    EXPECT_FALSE(exifLightSource(255)) << "other";
    const IlluminantCalibration a = calibrationUnder(17, kCameraA), d65 = calibrationUnder(21, kCameraD65);
    const ColourTuning tuning = tuningFromCalibrations({d65, a}, "phone.dng");
    ASSERT_EQ(tuning.matrices.size(), 2u);
    EXPECT_DOUBLE_EQ(tuning.matrices.front().kelvin, 2856) << "sorted by temperature";
    EXPECT_FALSE(tuning.whitePointsAreLocus);

    // Under D65 no adaptation: the matrix is the classic inverse of the row-normalised
    // camera-from-sRGB matrix (dcraw's and LibRaw's rgb_cam).
    cv::Matx33d cameraFromSrgb = d65.xyzToCamera * kSrgbToXyz;
    for (int i = 0; i < 3; ++i) {
        const double sum = cameraFromSrgb(i, 0) + cameraFromSrgb(i, 1) + cameraFromSrgb(i, 2);
        for (int j = 0; j < 3; ++j) cameraFromSrgb(i, j) /= sum;
    }
    EXPECT_LT(cv::norm(tuning.matrixAt(6504) - cameraFromSrgb.inv()), 1e-3) << "(D65's xy to 5 digits)";

    // Under A: a colour whose D65-adapted appearance is `shown` reaches the camera as the
    // A-lit colour's XYZ (Bradford back from D65 to A) through the A calibration; balanced with
    // the gains of A's white point and rendered, it comes out as `shown`, up to one exposure
    // factor for all colours (the camera's green response to A's white).
    const cv::Vec3d coneA = kBradfordCones * xyzOfWhite(a.x, a.y), coneD65 = kBradfordCones * xyzOfWhite(0.31271, 0.32902);
    const cv::Matx33d d65ToA =
        kBradfordCones.inv() * cv::Matx33d::diag({coneA[0] / coneD65[0], coneA[1] / coneD65[1], coneA[2] / coneD65[2]}) *
        kBradfordCones;
    const std::array<double, 3> gains = tuning.whiteBalanceAt(2856);
    EXPECT_NEAR(tuning.colourTemperatureOf(gains), 2856, 1e-6);
    auto render = [&](const cv::Vec3d& shown) {
        const cv::Vec3d camera = a.xyzToCamera * (d65ToA * (kSrgbToXyz * shown));
        return cv::Vec3d(tuning.matrixAt(2856) * cv::Vec3d(camera[0] * gains[0], camera[1] * gains[1], camera[2] * gains[2]));
    };
    const double exposure = render({0.5, 0.5, 0.5})[1] / 0.5;
    for (const cv::Vec3d& shown : {cv::Vec3d(0.5, 0.5, 0.5), cv::Vec3d(0.6, 0.2, 0.1), cv::Vec3d(0.1, 0.3, 0.5)}) {
        const cv::Vec3d rendered = render(shown) / exposure;
        EXPECT_LT(cv::norm(rendered - shown), 5e-4) << shown << " came out " << rendered;  // D65 to 5 digits
    }
    // With the daylight matrix instead (what one matrix gives), the colours are off.
    const cv::Vec3d camera = a.xyzToCamera * (d65ToA * (kSrgbToXyz * cv::Vec3d(0.6, 0.2, 0.1)));
    const cv::Vec3d daylight = tuning.matrixAt(6504) * cv::Vec3d(camera[0] * gains[0], camera[1] * gains[1], camera[2] * gains[2]);
    EXPECT_GT(cv::norm(daylight / exposure - cv::Vec3d(0.6, 0.2, 0.1)), 0.01);
    // Between the lights: linear in mired, as the DNG specification interpolates.
    const double between = 1 / (0.5 / 2856 + 0.5 / 6504);
    EXPECT_LT(cv::norm(tuning.matrixAt(between) - 0.5 * (tuning.matrixAt(2856) + tuning.matrixAt(6504))), 1e-9);
    EXPECT_NEAR(tuning.colourTemperatureOf(tuning.whiteBalanceAt(between)), between, 1e-6);
    // Two calibration lights are not a locus: estimates are not pulled towards their line.
    const std::array<double, 3> greenish{1.5, 1, 1.9};
    EXPECT_EQ(tuning.constrainedToCurve(greenish), greenish);
    validateColourTuning(tuning);
}

// A DNG's ColorMatrix is fitted for XYZ -> camera; inverted it only approximates the way back.
// Its ForwardMatrix (white-balanced camera -> XYZ D50) is fitted for that way: with both, the
// forward one renders the colours, the colour matrix still gives the white point.
TEST(ColourTuning, ADngsForwardMatricesArePreferredToItsInvertedColourMatrices) {
    const cv::Vec3d d50 = xyzOfWhite(0.34567, 0.35850);
    auto adaptTo = [](const cv::Vec3d& from, const cv::Vec3d& to) {
        const cv::Vec3d f = kBradfordCones * from, t = kBradfordCones * to;
        return cv::Matx33d(kBradfordCones.inv() * cv::Matx33d::diag({t[0] / f[0], t[1] / f[1], t[2] / f[2]}) * kBradfordCones);
    };
    const IlluminantCalibration exact = calibrationUnder(17, kCameraA);  // the camera as it is, under A
    const cv::Vec3d whiteA = xyzOfWhite(exact.x, exact.y);
    cv::Vec3d neutral = exact.xyzToCamera * whiteA;
    neutral /= neutral[1];
    // The file's colour matrix: off the camera's, but right for A's white (so the white point holds).
    const cv::Matx31d u(0.05, -0.03, 0.02);
    const cv::Matx13d v(whiteA[1], -whiteA[0], 0);
    IlluminantCalibration file = exact;
    file.xyzToCamera = exact.xyzToCamera + u * v;
    // Its forward matrix: balanced camera -> A's XYZ -> D50, exactly.
    file.forwardMatrix = adaptTo(whiteA, d50) * exact.xyzToCamera.inv() * cv::Matx33d::diag(neutral);
    IlluminantCalibration colourMatrixOnly = file;
    colourMatrixOnly.forwardMatrix.reset();
    const CalibratedColour forward = colourOfCalibration(file, "phone.dng");
    const CalibratedColour inverted = colourOfCalibration(colourMatrixOnly, "phone.dng");
    EXPECT_NEAR(forward.whitePoint.redRatio, neutral[0], 1e-9) << "the white point from the colour matrix";
    EXPECT_NEAR(forward.whitePoint.blueRatio, neutral[2], 1e-9);
    const cv::Vec3d gains(1 / neutral[0], 1, 1 / neutral[2]);
    const cv::Matx33d d65ToA = adaptTo(xyzOfWhite(0.31271, 0.32902), whiteA);
    auto render = [&](const cv::Matx33d& matrix, const cv::Vec3d& shown) {
        const cv::Vec3d camera = exact.xyzToCamera * (d65ToA * (kSrgbToXyz * shown));
        return cv::Vec3d(matrix * cv::Vec3d(camera[0] * gains[0], camera[1] * gains[1], camera[2] * gains[2]));
    };
    const double exposure = render(forward.cameraToSrgb, {0.5, 0.5, 0.5})[1] / 0.5;
    double forwardError = 0, invertedError = 0;
    for (const cv::Vec3d& shown : {cv::Vec3d(0.6, 0.2, 0.1), cv::Vec3d(0.1, 0.3, 0.5), cv::Vec3d(0.2, 0.5, 0.2)}) {
        forwardError = std::max(forwardError, cv::norm(render(forward.cameraToSrgb, shown) / exposure - shown));
        invertedError = std::max(invertedError, cv::norm(render(inverted.cameraToSrgb, shown) / exposure - shown));
    }
    EXPECT_LT(forwardError, 1e-3);
    EXPECT_GT(invertedError, 0.01) << "the inverted colour matrix misses the colours";
    // A tuning of two such calibrations takes the forward matrices too.
    IlluminantCalibration d65 = calibrationUnder(21, kCameraD65);
    const ColourTuning tuning = tuningFromCalibrations({file, d65}, "phone.dng");
    EXPECT_EQ(tuning.matrixAt(2856), forward.cameraToSrgb);
    IlluminantCalibration singular = file;
    singular.forwardMatrix = cv::Matx33d(1, 1, 1, 1, 1, 1, 0, 0, 1);
    EXPECT_NE(errorOf([&] { colourOfCalibration(singular, "x.dng"); }).find("x.dng: the forward matrix for 2856 K is singular"),
              std::string::npos);
}

TEST(ColourTuning, CalibrationsThatCannotMakeATuningAreNamed) {
    const IlluminantCalibration a = calibrationUnder(17, kCameraA), d65 = calibrationUnder(21, kCameraD65);
    auto error = [](std::vector<IlluminantCalibration> c) { return errorOf([&] { tuningFromCalibrations(c, "x.dng"); }); };
    EXPECT_NE(error({a}).find("x.dng: two or more colour calibrations"), std::string::npos);
    EXPECT_NE(error({a, a}).find("x.dng: two colour calibrations are for the same light (2856 K)"), std::string::npos);
    IlluminantCalibration singular = d65;
    singular.xyzToCamera = cv::Matx33d(1, 1, 1, 1, 1, 1, 0, 0, 1);
    EXPECT_NE(error({a, singular}).find("the colour matrix for 6504 K is singular"), std::string::npos);
    IlluminantCalibration nan = d65;
    nan.xyzToCamera(1, 1) = std::nan("");
    EXPECT_NE(error({a, nan}).find("non-finite"), std::string::npos);
    // And a tuning carried by a recording is checked as a file's would be.
    ColourTuning tuning = tuningFromCalibrations({a, d65}, "x.dng");
    tuning.matrices[1].kelvin = 2000;
    EXPECT_NE(errorOf([&] { validateColourTuning(tuning); }).find("temperatures must ascend"), std::string::npos);
}
