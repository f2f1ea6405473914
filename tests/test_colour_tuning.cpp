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
    auto plain = makeLinearColourRestorer(makeBilinearRestorer(), false, colour, std::nullopt);
    auto tuned = makeLinearColourRestorer(makeBilinearRestorer(), false, colour, std::nullopt, std::nullopt, tuning);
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
