// Lens shading: measured from flat fields, interpolated over the frame, read and written,
// applied by the linear colour restorer.
#include <cmath>
#include <functional>
#include <fstream>
#include <random>

#include <gtest/gtest.h>

#include "isp/colour.h"
#include "isp/lens_shading.h"
#include "isp/mosaic.h"
#include "isp/noise.h"
#include "isp/restorer.h"
#include "isp/warp.h"
#include "offline/metrics.h"
#include "temp_dir.h"
#include "test_images.h"
#include "vignette.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;

namespace {

const BayerFormat kFormat(BayerFormat::Order::GRBG, 12);

// Captures of a white card at `level` of white in the centre, through the test lens, with the
// noise of a sensor at its base gain (about 5000 electrons at white).
std::vector<cv::Mat> flatFields(cv::Size size, double level, int frames, uint64_t seed = 5) {
    const cv::Mat card = vignetted(cv::Mat(size, CV_32FC1, cv::Scalar(level)), kFormat);
    std::mt19937_64 rng(seed);
    std::vector<cv::Mat> out;
    for (int f = 0; f < frames; ++f) {
        cv::Mat noisy = card.clone();
        addNoise(noisy, {2e-4, 1e-6}, rng);
        out.push_back(noisy);
    }
    return out;
}

LensShading uniformShading(cv::Size image, cv::Size grid, float gain) {
    LensShading shading;
    shading.imageSize = image;
    for (auto& g : shading.gains) g = cv::Mat(grid, CV_32FC1, cv::Scalar(gain));
    return shading;
}

std::string errorOf(const std::function<void()>& f) {
    try {
        f();
    } catch (const std::exception& e) {
        return e.what();
    }
    return "";
}

}  // namespace

TEST(LensShading, AMeasuredTableFlattensTheLensEverywhereCornersIncluded) {
    // A 16x12 table (as libcamera's Raspberry Pi tuning files hold) over 20x20 pixel cells,
    // 16 captures: the noise left in a cell's mean is about a tenth of a per cent.
    const cv::Size size(320, 240);
    const LensShadingFit fit = measureLensShading(flatFields(size, 0.6, 16), kFormat, {16, 12}, 4);
    EXPECT_NEAR(fit.referenceLevel, 0.6, 0.01);
    EXPECT_GT(fit.largestGain, 1.8) << "the corners get about half the light";
    EXPECT_EQ(fit.clampedCells, 0);
    EXPECT_LT(fit.roughness, 0.01);
    const cv::Mat gains = lensShadingGainMap(fit.shading);
    ASSERT_EQ(gains.size(), size);
    // The lens times its correction: equal to the reference cell's level for every colour,
    // every pixel, out to the corners (the outer half cells are extrapolated).
    const double centre[3] = {vignette(0, 159.5, 119.5, size), vignette(1, 159.5, 119.5, size), vignette(2, 159.5, 119.5, size)};
    double worst = 0, uncorrected = 0;
    for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x)
            for (int c = 0; c < 3; ++c) {
                const double lens = vignette(c, x, y, size) / centre[c];
                worst = std::max(worst, std::abs(gains.at<cv::Vec3f>(y, x)[c] * lens - 1));
                uncorrected = std::max(uncorrected, std::abs(lens - 1));
            }
    EXPECT_LT(worst, 0.02) << "uncorrected: " << uncorrected;
    EXPECT_GT(uncorrected, 0.45);
    // Per mosaic sample, the gain of its colour.
    const cv::Mat mosaicGains = lensShadingMosaicGains(fit.shading, kFormat);
    EXPECT_FLOAT_EQ(mosaicGains.at<float>(0, 1), gains.at<cv::Vec3f>(0, 1)[0]);  // GRBG: red at (1, 0)
    EXPECT_FLOAT_EQ(mosaicGains.at<float>(1, 0), gains.at<cv::Vec3f>(1, 0)[2]);  // blue at (0, 1)
    EXPECT_FLOAT_EQ(mosaicGains.at<float>(0, 0), gains.at<cv::Vec3f>(0, 0)[1]);
}

TEST(LensShading, FlatFieldsThatCannotBeMeasuredAreRefusedByName) {
    const cv::Size size(160, 120);
    EXPECT_NE(errorOf([&] { measureLensShading(flatFields(size, 1.2, 2), kFormat, {16, 12}, 4); }).find("clipped"),
              std::string::npos);
    EXPECT_NE(errorOf([&] { measureLensShading(flatFields(size, 0.005, 2), kFormat, {16, 12}, 4); }).find("too dark"),
              std::string::npos);
    EXPECT_NE(errorOf([&] { measureLensShading({}, kFormat, {16, 12}, 4); }).find("no flat-field"), std::string::npos);
    auto mixed = flatFields(size, 0.5, 2);
    mixed.push_back(cv::Mat(60, 80, CV_32FC1, cv::Scalar(0.5)));
    EXPECT_NE(errorOf([&] { measureLensShading(mixed, kFormat, {16, 12}, 4); }).find("frame 2 is 80x60"),
              std::string::npos);
    EXPECT_NE(errorOf([&] { measureLensShading(flatFields(size, 0.5, 1), kFormat, {64, 48}, 4); }).find("do not fit"),
              std::string::npos);
    // A picture with structure instead of a flat field: measured, but its table is rough.
    cv::Mat texture = randomTexture(size.width, size.height, 3, 4.0);
    const LensShadingFit textured = measureLensShading({mosaicFromRgb(texture, kFormat)}, kFormat, {16, 12}, 4);
    EXPECT_GT(textured.roughness, 0.03);
    // A table whose corners need more than the cap is clamped, and says so.
    const LensShadingFit capped = measureLensShading(flatFields(size, 0.6, 2), kFormat, {16, 12}, 1.5);
    EXPECT_GT(capped.clampedCells, 0);
    EXPECT_FLOAT_EQ(capped.largestGain, 1.5);
}

TEST(LensShading, TheFileRoundTripsAndBadFilesAreNamed) {
    TempDir dir;
    const cv::Size size(160, 120);
    const LensShading primary = measureLensShading(flatFields(size, 0.6, 4), kFormat, {16, 12}, 4).shading;
    const LensShading secondary = uniformShading(size, {4, 3}, 1.25f);
    const std::string path = (dir / "shading.yml").string();
    writeLensShading(path, primary, secondary, "unit test");
    const LensShading back = readLensShading(path, "primary", size);
    EXPECT_EQ(back.imageSize, size);
    for (int c = 0; c < 3; ++c) EXPECT_EQ(cv::norm(back.gains[c], primary.gains[c], cv::NORM_INF), 0.0);
    EXPECT_FLOAT_EQ(readLensShading(path, "secondary").gains[2].at<float>(2, 3), 1.25f);

    const std::string wrongSize = errorOf([&] { readLensShading(path, "primary", {640, 480}); });
    EXPECT_NE(wrongSize.find(path), std::string::npos);
    EXPECT_NE(wrongSize.find("describes 160x120 frames, the sensor delivers 640x480"), std::string::npos);
    EXPECT_NE(errorOf([&] { readLensShading((dir / "none.yml").string()); }).find("cannot read"), std::string::npos);
    EXPECT_NE(errorOf([&] { readLensShading(path, "third"); }).find("no `third` camera"), std::string::npos);
    std::ofstream(dir / "garbage.yml") << "%YAML:1.0\nprimary: [ 1, 2\n";
    EXPECT_NE(errorOf([&] { readLensShading((dir / "garbage.yml").string()); }).find("garbage.yml"), std::string::npos);
    // A gain that is no gain, and a table that does not match the others.
    LensShading broken = secondary;
    broken.gains[1].at<float>(1, 1) = std::nanf("");
    EXPECT_NE(errorOf([&] { writeLensShading(path, primary, broken, ""); }).find("green gain"), std::string::npos);
    EXPECT_FLOAT_EQ(readLensShading(path, "secondary").gains[1].at<float>(1, 1), 1.25f) << "the old file stays";
    std::ofstream(dir / "huge.yml") << "%YAML:1.0\nprimary:\n  image_width: 160\n  image_height: 120\n"
                                    << "  red: !!opencv-matrix {rows: 2, cols: 2, dt: f, data: [1, 1, 1, 100]}\n"
                                    << "  green: !!opencv-matrix {rows: 2, cols: 2, dt: f, data: [1, 1, 1, 1]}\n"
                                    << "  blue: !!opencv-matrix {rows: 2, cols: 2, dt: f, data: [1, 1, 1, 1]}\n";
    const std::string huge = errorOf([&] { readLensShading((dir / "huge.yml").string()); });
    EXPECT_NE(huge.find("huge.yml"), std::string::npos);
    EXPECT_NE(huge.find("red gain 100"), std::string::npos);
}

TEST(LensShading, TheLinearColourRestorerCorrectsTheCornersAndSaysSo) {
    const cv::Size size(96, 72);
    cv::Mat camera(size, CV_32FC3);
    for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x)
            camera.at<cv::Vec3f>(y, x) = {0.2f + 0.5f * x / size.width, 0.3f + 0.4f * y / size.height, 0.45f};
    const cv::Mat scene = mosaicFromRgb(camera, kFormat);
    const cv::Mat throughLens = vignetted(scene, kFormat);
    const NoiseParams noNoise{0, 0};
    ColourMetadata colour;
    auto plain = makeLinearColourRestorer(makeBilinearRestorer(), std::nullopt, colour);
    const cv::Mat truth = plain->restore({scene, nullptr, kFormat, noNoise});
    EXPECT_FALSE(plain->colourUsed()->lensShading);

    const LensShading shading = measureLensShading(flatFields(size, 0.6, 4), kFormat, {12, 9}, 4).shading;
    ColourStageOptions stages;
    stages.lensShading = shading;
    auto corrected = makeLinearColourRestorer(makeBilinearRestorer(), std::nullopt, colour, stages);
    const cv::Mat shaded = plain->restore({throughLens, nullptr, kFormat, noNoise});
    const cv::Mat flattened = corrected->restore({throughLens, nullptr, kFormat, noNoise});
    EXPECT_TRUE(corrected->colourUsed()->lensShading);
    // Every pixel counts (no border): the corners are where the lens shows.
    const cv::Mat reference = toRgb8(truth);
    EXPECT_GT(psnr8(flattened, reference, 0), psnr8(shaded, reference, 0) + 10);
    EXPECT_GT(psnr8(flattened, reference, 0), 38);

    const cv::Mat small(48, 64, CV_32FC1, cv::Scalar(0.3));
    EXPECT_NE(errorOf([&] { corrected->restore({small, nullptr, kFormat, noNoise}); }).find("a frame is 64x48"),
              std::string::npos);
}

// Two lenses alike still shade one point of the scene differently: the secondary sees it a
// disparity away, where vignetting changes fastest (16 % at this frame's right edge). Brought to
// the primary's shading, the warped secondary equals the primary sample for sample (no noise),
// and its noise scale says what the ratio did to its shot and read noise.
TEST(LensShading, TheWarpedSecondaryIsBroughtToThePrimaryLensesShading) {
    const int d = 16;
    const cv::Mat scene = randomTexture(192, 128, 41);
    const cv::Mat primary = vignetted(mosaicFromRgb(scene, kFormat), kFormat);
    const cv::Mat secondary = vignetted(mosaicFromRgb(shiftedRight(scene, d), kFormat), kFormat);
    cv::Mat gains;
    cv::divide(1.0, vignetted(cv::Mat(scene.size(), CV_32FC1, cv::Scalar(1.f)), kFormat), gains);
    const Disparity disparity{cv::Mat(scene.size(), CV_32FC1, cv::Scalar(static_cast<float>(d))),
                              cv::Mat(scene.size(), CV_8UC1, cv::Scalar(255)), {}};
    WarpedView warped = warpToPrimary(secondary, disparity, kFormat);
    auto worstRelativeError = [&](const WarpedView& view) {
        double worst = 0;
        for (int y = 0; y < primary.rows; ++y)
            for (int x = 0; x < primary.cols; ++x)
                if (view.valid.at<uint8_t>(y, x))
                    worst = std::max(worst, std::abs(view.mosaic.at<float>(y, x) / primary.at<float>(y, x) - 1.0));
        return worst;
    };
    EXPECT_GT(worstRelativeError(warped), 0.12);
    const NoiseParams noise{1e-3, 1e-5};
    EXPECT_EQ(cv::norm(shadedLikePrimary(warped, gains, noise).mosaic, warped.mosaic, cv::NORM_INF), 0.0)
        << "without the secondary lens's gains the view stays as it is";

    warped.sourceGains = warpToPrimary(gains, disparity, kFormat).mosaic;
    const WarpedView shaded = shadedLikePrimary(warped, gains, noise);
    EXPECT_LT(worstRelativeError(shaded), 1e-5);
    EXPECT_TRUE(shaded.sourceGains.empty());
    EXPECT_EQ(cv::norm(shaded.valid, warped.valid, cv::NORM_INF), 0.0);
    // At the right edge the secondary saw the point nearer its centre: brighter, scaled down,
    // its read noise more so than its shot noise.
    const int y = 64, x = 190;
    const double r = warped.sourceGains.at<float>(y, x) / gains.at<float>(y, x);
    const double level = shaded.mosaic.at<float>(y, x);
    EXPECT_LT(r, 0.9);
    EXPECT_NEAR(shaded.noiseScale.at<float>(y, x),
                warped.noiseScale.at<float>(y, x) * (r * noise.a * level + r * r * noise.b) / (noise.a * level + noise.b), 1e-5);
    // Where the warp has no sample (the secondary's frame ends d pixels in) nothing changes.
    EXPECT_EQ(shaded.mosaic.at<float>(y, 3), 0.f);
    EXPECT_EQ(shaded.noiseScale.at<float>(y, 3), warped.noiseScale.at<float>(y, 3));
}

// The linear colour restorer does it for a fused view when it has both lenses' tables: the same
// picture as fusing a view already brought to the primary's shading.
TEST(LensShading, TheColourRestorerBringsAFusedViewToThePrimarysShading) {
    const int d = 8;
    const cv::Mat scene = randomTexture(96, 72, 43);
    const cv::Mat primary = vignetted(mosaicFromRgb(scene, kFormat), kFormat);
    const cv::Mat secondary = vignetted(mosaicFromRgb(shiftedRight(scene, d), kFormat), kFormat);
    const LensShading shading = measureLensShading(flatFields(scene.size(), 0.6, 4), kFormat, {12, 9}, 4).shading;
    const cv::Mat gains = lensShadingMosaicGains(shading, kFormat);
    const Disparity disparity{cv::Mat(scene.size(), CV_32FC1, cv::Scalar(static_cast<float>(d))),
                              cv::Mat(scene.size(), CV_8UC1, cv::Scalar(255)), {}};
    WarpedView warped = warpToPrimary(secondary, disparity, kFormat);
    const NoiseParams noise{1e-4, 1e-6};
    ColourStageOptions primaryOnly;
    primaryOnly.lensShading = shading;
    ColourStageOptions both = primaryOnly;
    both.secondaryLensShading = shading;
    auto withBoth = makeLinearColourRestorer(makeFusedBilinearRestorer(), FusionOptions{}, ColourMetadata{}, both);
    auto withPrimary = makeLinearColourRestorer(makeFusedBilinearRestorer(), FusionOptions{}, ColourMetadata{}, primaryOnly);
    ASSERT_TRUE(withBoth->secondaryLensShading());
    EXPECT_FALSE(withPrimary->secondaryLensShading());
    const cv::Mat asWarped = withBoth->restore({primary, &warped, kFormat, noise});
    EXPECT_FALSE(withBoth->colourUsed()->secondaryLensShading) << "no secondary gains came with the view";
    warped.sourceGains = warpToPrimary(gains, disparity, kFormat).mosaic;
    const cv::Mat reshaded = withBoth->restore({primary, &warped, kFormat, noise});
    EXPECT_TRUE(withBoth->colourUsed()->secondaryLensShading) << "published as FrameInfo.colour.secondary_lens_shading";
    const WarpedView byHand = shadedLikePrimary(warped, gains, noise);
    const cv::Mat expected = withPrimary->restore({primary, &byHand, kFormat, noise});
    EXPECT_EQ(cv::norm(reshaded, expected, cv::NORM_INF), 0.0);
    EXPECT_GT(cv::norm(reshaded, asWarped, cv::NORM_INF), 0.0) << "the gains changed nothing";
    // A one-view restorer has no use for the secondary's lens.
    EXPECT_FALSE(makeLinearColourRestorer(makeBilinearRestorer(), std::nullopt, ColourMetadata{}, both)->secondaryLensShading());
    ColourStageOptions otherSize = both;
    otherSize.secondaryLensShading->imageSize = {48, 36};
    EXPECT_NE(errorOf([&] { makeLinearColourRestorer(makeFusedBilinearRestorer(), FusionOptions{}, ColourMetadata{}, otherSize); })
                  .find("the secondary lens's shading table is for 48x36 frames, the primary's for 96x72"),
              std::string::npos);
}

// A table over the whole sensor, mapped onto a cropped mode's frames: each frame's cell gets
// the whole table's gain where it lies on the sensor (a 640x480 mode reading the middle
// 1280x960 of a 3280x2464 array sees the middle of the lens, not its corners).
TEST(LensShading, AWholeSensorTableMapsOntoACroppedMode) {
    const cv::Size array(3280, 2464), grid(16, 12);
    // A vignette in the array's fractions: 1 in the middle, 3 in the corners.
    auto vignette = [](double u, double v) { return 1 + 4 * ((u - 0.5) * (u - 0.5) + (v - 0.5) * (v - 0.5)); };
    LensShading whole;
    whole.imageSize = array;
    for (int c = 0; c < 3; ++c) {
        whole.gains[c] = cv::Mat(grid, CV_32FC1);
        for (int i = 0; i < grid.height; ++i)
            for (int j = 0; j < grid.width; ++j)
                whole.gains[c].at<float>(i, j) = static_cast<float>((1 + 0.1 * c) * vignette((j + 0.5) / grid.width, (i + 0.5) / grid.height));
    }
    const SensorArea area{array, {1008, 760, 1280, 960}};
    const cv::Size frame(640, 480);
    const LensShading mapped = lensShadingOverArea(whole, area, frame);
    EXPECT_EQ(mapped.imageSize, frame);
    ASSERT_EQ(mapped.grid(), grid);
    // Each cell is the whole table's gain (as its full-resolution map has it) where the cell's
    // centre lies on the array, and so within the table's own interpolation error (about 0.01
    // for this steep vignette on 16x12 cells) of the vignette there.
    const cv::Mat wholeMap = lensShadingGainMap(whole);
    double worstAgainstMap = 0, worstAgainstVignette = 0;
    for (int c = 0; c < 3; ++c)
        for (int i = 0; i < grid.height; ++i)
            for (int j = 0; j < grid.width; ++j) {
                const cv::Point2d onArray = area.arrayFraction({(j + 0.5) * 40, (i + 0.5) * 40}, frame);
                const int x = static_cast<int>(std::floor(onArray.x * array.width)), y = static_cast<int>(std::floor(onArray.y * array.height));
                const double gain = mapped.gains[c].at<float>(i, j);
                worstAgainstMap = std::max(worstAgainstMap, std::abs(gain - wholeMap.at<cv::Vec3f>(y, x)[c]));
                worstAgainstVignette = std::max(worstAgainstVignette, std::abs(gain - (1 + 0.1 * c) * vignette(onArray.x, onArray.y)));
            }
    EXPECT_LT(worstAgainstMap, 1e-3);
    EXPECT_LT(worstAgainstVignette, 0.02);
    // The frame's corner pixel: the crop's corner of the lens, far from the lens's own corner.
    const cv::Vec3f corner = lensShadingGainMap(mapped).at<cv::Vec3f>(0, 0);
    const cv::Point2d cropCorner = area.arrayFraction({0.5, 0.5}, frame);
    EXPECT_NEAR(corner[1], 1.1 * vignette(cropCorner.x, cropCorner.y), 0.03);
    EXPECT_LT(corner[1], 1.5) << "the unmapped table puts " << lensShadingGainMap(whole).at<cv::Vec3f>(0, 0)[1]
                              << " there";
    // The whole array at a binned size: the same table.
    const LensShading binned = lensShadingOverArea(whole, SensorArea{array, {{0, 0}, array}}, {1640, 1232});
    EXPECT_LT(cv::norm(binned.gains[2], whole.gains[2], cv::NORM_INF), 1e-4);

    EXPECT_THROW(lensShadingOverArea(whole, SensorArea{array, {3000, 760, 1280, 960}}, frame), std::invalid_argument);
    EXPECT_THROW(lensShadingOverArea(whole, area, {1920, 1080}), std::invalid_argument) << "frames bigger than the crop";
}
