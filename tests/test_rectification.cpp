// Calibration files (ROS pair, OpenCV YAML / XML) and rectification in the raw domain: a rig
// with distortion, 1.5 degrees of relative rotation and 1 % focal difference, seen through a
// scene whose rectified disparity is known.
#include <random>
#include <regex>

#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "isp/calibration_file.h"
#include "isp/mosaic.h"
#include "isp/rectification.h"
#include "isp/warp.h"
#include "temp_dir.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;

namespace {

// A realistic rig around a rectified model (f 280 px, baseline 0.1 m, the canvas the sensor's size).
StereoRig realisticRig(const cv::Size& size) {
    RealisticRigOptions options;
    options.size = size;
    options.focal = 280;
    options.margin = 0;
    return stereoisp::realisticRig(options);
}

// A textured rectified pair whose disparity is `d` everywhere: right(x) = left(x + d).
void rectifiedPair(const cv::Size& size, float d, cv::Mat& left, cv::Mat& right) {
    cv::Mat noise(size.height / 6, (size.width + 64) / 6, CV_32FC3);
    cv::RNG rng(3);
    rng.fill(noise, cv::RNG::UNIFORM, 0.1, 0.9);
    cv::Mat wide;
    cv::resize(noise, wide, {size.width + 64, size.height}, 0, 0, cv::INTER_CUBIC);
    left = wide(cv::Rect(32, 0, size.width, size.height)).clone();
    // right(x) = wide(x + 32 + d): the left pixel x matches right pixel x - d.
    cv::Mat mapX(size, CV_32FC1), mapY(size, CV_32FC1);
    for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x) {
            mapX.at<float>(y, x) = static_cast<float>(x) + 32.f + d;
            mapY.at<float>(y, x) = static_cast<float>(y);
        }
    cv::remap(wide, right, mapX, mapY, cv::INTER_CUBIC, cv::BORDER_REFLECT);
}

double rmsOver(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
    cv::Mat diff = a - b;
    return std::sqrt(cv::mean(diff.mul(diff), mask)[0]);
}

}  // namespace

TEST(Calibration, OpenCvAndRosFilesRoundTrip) {
    TempDir dir;
    const StereoRig rig = realisticRig({320, 240});
    for (const char* name : {"rig.yaml", "rig.xml"}) {
        writeOpenCvCalibration(rig, (dir / name).string());
        const StereoRig back = readCalibration((dir / name).string(), {320, 240});
        EXPECT_LT(cv::norm(back.primary.K - rig.primary.K), 1e-9) << name;
        EXPECT_LT(cv::norm(back.secondary.P - rig.secondary.P), 1e-9) << name;
        EXPECT_LT(cv::norm(back.secondary.R - rig.secondary.R), 1e-9) << name;
        EXPECT_EQ(back.primary.distortion, rig.primary.distortion) << name;
        EXPECT_NEAR(back.baseline(), 0.1, 1e-12);
    }
    writeRosCalibration(rig, (dir / "left.yaml").string(), (dir / "right.yaml").string());
    const StereoRig ros = readCalibration((dir / "left.yaml").string() + "," + (dir / "right.yaml").string());
    EXPECT_EQ(ros.imageSize, cv::Size(320, 240));
    EXPECT_LT(cv::norm(ros.secondary.K - rig.secondary.K), 1e-9);
    EXPECT_LT(cv::norm(ros.primary.R - rig.primary.R), 1e-9);
    EXPECT_EQ(ros.secondary.distortionModel, "plumb_bob");
    EXPECT_NEAR(ros.focal(), 280, 1e-9);
}

TEST(Calibration, StereoCalibrationWithoutRectificationIsRectifiedByOpenCv) {
    TempDir dir;
    const StereoRig rig = realisticRig({320, 240});
    writeFile(dir / "m.yaml", [&] {
        cv::FileStorage out("", cv::FileStorage::WRITE | cv::FileStorage::MEMORY | cv::FileStorage::FORMAT_YAML);
        out << "M1" << cv::Mat(rig.primary.K) << "D1" << cv::Mat(rig.primary.distortion) << "M2"
            << cv::Mat(rig.secondary.K) << "D2" << cv::Mat(rig.secondary.distortion) << "R" << cv::Mat(*rig.R) << "T"
            << cv::Mat(*rig.T);
        return out.releaseAndGetString();
    }());
    const StereoRig derived = readCalibration((dir / "m.yaml").string(), {320, 240});
    EXPECT_NEAR(derived.baseline(), 0.1, 1e-6);
    // A point in front of the rig lands on the same rectified row in both cameras.
    const cv::Vec3d point(0.05, -0.03, 2.0);
    auto row = [&](const CameraGeometry& c, const cv::Vec3d& inCamera) {
        std::vector<cv::Point3d> object{cv::Point3d(inCamera)};
        std::vector<cv::Point2d> image, rectified;
        cv::projectPoints(object, cv::Vec3d(), cv::Vec3d(), cv::Mat(c.K), c.distortion, image);
        cv::undistortPoints(image, rectified, cv::Mat(c.K), c.distortion, cv::Mat(c.R), cv::Mat(c.P));
        return rectified[0].y;
    };
    const cv::Vec3d inSecondary = *rig.R * point + *rig.T;
    EXPECT_NEAR(row(derived.primary, point), row(derived.secondary, inSecondary), 0.01);
}

TEST(Calibration, BadFilesAreNamedWithTheProblem) {
    TempDir dir;
    const StereoRig rig = realisticRig({320, 240});
    auto error = [&](const std::string& spec, cv::Size size = {}) {
        try {
            readCalibration(spec, size);
        } catch (const CalibrationError& e) {
            return std::string(e.what());
        }
        return std::string();
    };
    writeOpenCvCalibration(rig, (dir / "rig.yaml").string());
    EXPECT_NE(error((dir / "rig.yaml").string(), {640, 480}).find("calibrated for 320x240, the sensor delivers 640x480"),
              std::string::npos);
    EXPECT_NE(error((dir / "missing.yaml").string()).find("cannot read calibration"), std::string::npos);
    writeRosCalibration(rig, (dir / "l.yaml").string(), (dir / "r.yaml").string());
    EXPECT_NE(error((dir / "l.yaml").string()).find("give LEFT.yaml,RIGHT.yaml"), std::string::npos);
    std::string text = readFile(dir / "l.yaml");
    writeFile(dir / "fish.yaml", std::regex_replace(text, std::regex("plumb_bob"), "equidistant"));
    EXPECT_NE(error((dir / "fish.yaml").string() + "," + (dir / "r.yaml").string()).find("unknown distortion model 'equidistant'"),
              std::string::npos);
    writeFile(dir / "nan.yaml", std::regex_replace(text, std::regex("data: \\[280"), "data: [.nan"));
    EXPECT_NE(error((dir / "nan.yaml").string() + "," + (dir / "r.yaml").string()).find("non-finite"), std::string::npos);
    writeFile(dir / "zero.yaml", "M1: [0,0,0, 0,0,0, 0,0,1]\nM2: [1,0,0, 0,1,0, 0,0,1]\nD1: [0,0,0,0,0]\nD2: [0,0,0,0,0]\n"
                                 "R: [1,0,0, 0,1,0, 0,0,1]\nT: [-0.1, 0, 0]\nimage_width: 320\nimage_height: 240\n");
    EXPECT_NE(error((dir / "zero.yaml").string()).find("fx, fy > 0"), std::string::npos);
    // Found by fuzz_calibration: a size whose area overflows int.
    writeFile(dir / "huge.yaml", "image_width: 2147483647\nimage_height: 480\nM1: [1,0,0, 0,1,0, 0,0,1]\n");
    EXPECT_NE(error((dir / "huge.yaml").string(), {640, 480}).find("image size 2147483647x480 is not a sensor's"),
              std::string::npos);
    // And a long fuzz run (session 9): each side in range, their product past int.
    writeFile(dir / "wide.yaml", "image_width: 64040\nimage_height: 41801\nM1: [1,0,0, 0,1,0, 0,0,1]\n");
    EXPECT_NE(error((dir / "wide.yaml").string(), {640, 480}).find("image size 64040x41801 is not a sensor's"),
              std::string::npos);
    writeFile(dir / "junk.yaml", "this: [is not\n");
    EXPECT_NE(error((dir / "junk.yaml").string()).find("junk.yaml"), std::string::npos);
}

TEST(Rectification, ComposedWarpBringsTheSecondaryOntoThePrimarysNativeGrid) {
    const cv::Size size(320, 240);
    const StereoRig rig = realisticRig(size);
    const float d = 12.0f;
    cv::Mat left, right;
    rectifiedPair(size, d, left, right);
    cv::Mat insideLeft, insideRight;
    const cv::Mat nativeLeft = nativeFromRectified(left, rig, 0, false, &insideLeft);
    const cv::Mat nativeRight = nativeFromRectified(right, rig, 1, false, &insideRight);
    const BayerFormat format(BayerFormat::Order::RGGB, 16);
    const cv::Mat primary = mosaicFromRgb(nativeLeft, format), secondary = mosaicFromRgb(nativeRight, format);
    const StereoRectifier rectifier(rig);

    Disparity truth{cv::Mat(size, CV_32FC1, cv::Scalar(d)), cv::Mat(size, CV_8UC1, cv::Scalar(255)), {}};
    const WarpedView warped = warpThroughRectification(secondary, truth, rectifier, format);
    // Compare where both synthesised views hold scene content (not the black beyond their data).
    cv::Mat secondarySees;
    insideRight.convertTo(secondarySees, CV_32F, 1.0 / 255);
    const WarpedView seenBySecondary = warpThroughRectification(secondarySees, truth, rectifier, format);
    const cv::Mat compare = warped.valid & insideLeft & (seenBySecondary.mosaic > 0.999f);
    ASSERT_GT(cv::countNonZero(compare), size.area() * 0.7);
    const double rectifiedRms = rmsOver(warped.mosaic, primary, compare);
    // Without rectification (the pair taken as rectified) the rows do not meet.
    const WarpedView naive = warpToPrimary(secondary, truth, format);
    const double naiveRms = rmsOver(naive.mosaic, primary, naive.valid & insideLeft);
    // The yardstick: a rectified pair at a half-pixel disparity, warped by the plain row warp;
    // what remains there is the per-plane interpolation error alone.
    cv::Mat halfLeft, halfRight;
    rectifiedPair(size, d + 0.5f, halfLeft, halfRight);
    const Disparity half{cv::Mat(size, CV_32FC1, cv::Scalar(d + 0.5f)), truth.valid, {}};
    const WarpedView reference = warpToPrimary(mosaicFromRgb(halfRight, format), half, format);
    const double interpolationRms = rmsOver(reference.mosaic, mosaicFromRgb(halfLeft, format), reference.valid);
    // Three interpolations stand between the two here (each native view synthesised from its
    // rectified image, then the warp), one in the yardstick.
    EXPECT_LT(rectifiedRms, 3.0 * interpolationRms) << "interpolation error " << interpolationRms;

    // The geometry itself is exact: a primary pixel's match, taken back into the secondary's
    // rectified frame, lies d to the left of the primary pixel's rectified position.
    cv::Mat valid, measuredMap;
    const cv::Mat coordinates = rectifier.secondaryCoordinates(truth, valid, measuredMap);
    std::vector<cv::Point2f> secondaryNative, primaryRectified, back;
    for (int y = 8; y < size.height - 8; y += 16)
        for (int x = 8; x < size.width - 8; x += 16) {
            const cv::Point2f c = coordinates.at<cv::Point2f>(y, x);
            if (c.x < 0 || c.y < 0 || c.x > size.width - 1 || c.y > size.height - 1) continue;  // not seen by the secondary
            secondaryNative.push_back(c);
            primaryRectified.push_back(rectifier.primaryToRectified().at<cv::Point2f>(y, x));
        }
    const CameraGeometry& s = rectifier.rig().secondary;  // the rectifier's frame
    cv::undistortPoints(secondaryNative, back, cv::Mat(s.K), s.distortion, cv::Mat(s.R), cv::Mat(s.P), cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 1e-6));
    ASSERT_GT(back.size(), 200u);
    double worst = 0;
    for (std::size_t i = 0; i < back.size(); ++i)
        worst = std::max(worst, cv::norm(back[i] - (primaryRectified[i] - cv::Point2f(d, 0))));
    EXPECT_LT(worst, 0.05) << "pixels";
    EXPECT_GT(naiveRms, 4 * rectifiedRms);

    // The matcher on the rectified binned views finds the disparity in the rectified frame.
    SgbmOptions options;
    options.maxDisparity = 32;
    auto matcher = makeSgbmRawMatcher(options);
    const NoiseParams clean;
    const Disparity estimate = matcher->match({primary, secondary, format, clean, &rectifier});
    const Disparity seen = rectifier.toPrimaryNative(estimate);
    cv::Mat measured = seen.measuredMask() & insideLeft;
    std::vector<float> values;
    for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x)
            if (measured.at<uint8_t>(y, x)) values.push_back(seen.values.at<float>(y, x));
    ASSERT_GT(values.size(), size.area() * 0.5);
    std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
    EXPECT_NEAR(values[values.size() / 2], d, 0.5);
}

// Where a rectified binned view repeats its camera's edge (the corners a rotation and the lens
// distortion leave uncovered), binnedCoverage says so, and the matcher measures no disparity from
// or into such pixels (on the val rig at P10 the default matcher's EPE of measured pixels fell
// from 5.92 to 5.31 px with that; NOTES.md, session 27).
TEST(Rectification, NoDisparityIsMeasuredFromOrIntoWhatTheRectifiedViewsOnlyRepeat) {
    const cv::Size size(320, 240);
    RealisticRigOptions rigOptions;
    rigOptions.size = size;
    rigOptions.focal = 280;
    rigOptions.margin = 0;
    const StereoRectifier rectifier(stereoisp::realisticRig(rigOptions));
    const cv::Size binned(size.width / 2, size.height / 2);
    const cv::Mat &primary = rectifier.binnedCoverage(0), &secondary = rectifier.binnedCoverage(1);
    ASSERT_EQ(primary.size(), binned);
    ASSERT_EQ(primary.type(), CV_8UC1);
    const double primaryShare = cv::countNonZero(primary) / static_cast<double>(binned.area());
    const double secondaryShare = cv::countNonZero(secondary) / static_cast<double>(binned.area());
    EXPECT_GT(primaryShare, 0.7);
    EXPECT_GT(secondaryShare, 0.7);
    EXPECT_LT(secondaryShare, 1.0) << "this rig leaves some of the secondary's rectified frame uncovered";
    EXPECT_EQ(primary.at<uint8_t>(binned.height / 2, binned.width / 2), 255);

    cv::Mat left, right;
    rectifiedPair(size, 6.f, left, right);
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const cv::Mat primaryMosaic = mosaicFromRgb(left, format), secondaryMosaic = mosaicFromRgb(right, format);
    SgbmOptions options;
    options.maxDisparity = 32;
    options.fillHoles = false;
    options.medianPasses = 0;
    const Disparity estimate =
        makeSgbmRawMatcher(options)->match({primaryMosaic, secondaryMosaic, format, NoiseParams{}, &rectifier});
    int measuredOutside = 0, measured = 0;
    for (int y = 0; y < estimate.values.rows; ++y)
        for (int x = 0; x < estimate.values.cols; ++x) {
            if (!estimate.measuredMask().at<uint8_t>(y, x)) continue;
            ++measured;
            // Within a pixel: the sub-pixel step after the refusal may move a match by half a pixel.
            const int u = x / 2, v = y / 2;
            const float source = u - estimate.values.at<float>(y, x) / 2;
            const int nearer = static_cast<int>(std::ceil(source)), farther = static_cast<int>(std::floor(source));
            const bool covered = (nearer >= 0 && nearer < binned.width && secondary.at<uint8_t>(v, nearer)) ||
                                 (farther >= 0 && secondary.at<uint8_t>(v, farther));
            measuredOutside += !primary.at<uint8_t>(v, u) || !covered;
        }
    EXPECT_GT(measured, size.area() / 3);
    EXPECT_EQ(measuredOutside, 0);
}
