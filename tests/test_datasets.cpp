// Reads the real data under ../shared/data (STEREOISP_DATA_DIR), as PROTOCOL.md lays it out.
#include <cmath>

#include <gtest/gtest.h>

#include "datasets/stereo_dataset.h"
#include "recording_fixture.h"

using namespace stereoisp;

namespace {
const std::filesystem::path kData = STEREOISP_DATA_DIR;
}

TEST(StereoDataset, FindsMiddlebury2014Scenes) {
    const auto scenes = findStereoScenes(kData / "stereo/middlebury2014q");
    ASSERT_EQ(scenes.size(), 9u);
    EXPECT_EQ(scenes[0].name, "ArtL");
    EXPECT_EQ(scenes[0].layout, "middlebury2014");
    const StereoScene scene = loadStereoScene(scenes[0]);
    EXPECT_EQ(scene.left.size(), cv::Size(347, 277));
    EXPECT_EQ(scene.left.type(), CV_32FC3);
    int known = 0;
    double maxDisparity = 0;
    for (auto it = scene.disparity.begin<float>(); it != scene.disparity.end<float>(); ++it)
        if (std::isfinite(*it)) {
            ++known;
            maxDisparity = std::max(maxDisparity, static_cast<double>(*it));
        }
    EXPECT_GT(known, 0.85 * scene.disparity.total());
    // calib.txt says vmax = 58 for ArtL quarter resolution.
    EXPECT_GT(maxDisparity, 50);
    EXPECT_LT(maxDisparity, 70);
}

TEST(StereoDataset, FindsMiddlebury2003AndFlyingThings) {
    const auto cones = findStereoScenes(kData / "stereo/middlebury2003");
    ASSERT_EQ(cones.size(), 1u);
    EXPECT_EQ(cones[0].encoding, DisparityEncoding::PgmQuarter);
    const StereoScene scene = loadStereoScene(cones[0]);
    EXPECT_EQ(scene.left.size(), cv::Size(450, 375));
    const auto things = findStereoScenes(kData / "stereo/flyingthings3d");
    EXPECT_EQ(things.size(), 5u);  // 4 frames + the sceneflow sample
    const auto test = findStereoScenes(kData / "stereo/flyingthings3d/frames_cleanpass/TEST");
    EXPECT_EQ(test.size(), 2u);
    EXPECT_EQ(loadStereoScene(test[0]).disparity.size(), cv::Size(960, 540));
}

TEST(StereoDataset, WarpingTheRightViewByGroundTruthMatchesTheLeft) {
    // The data README's check, repeated through our reader: it validates the PFM row order.
    const StereoScene scene = loadStereoScene(findStereoScenes(kData / "stereo/middlebury2014q/ArtL")[0]);
    // Mean colour error of left(x) against right(x - d), with the disparity rows as read or
    // upside down (a PFM read in the wrong row order), and against no warp at all.
    auto meanError = [&](bool flipRows, bool warp) {
        double error = 0;
        long n = 0;
        for (int y = 0; y < scene.left.rows; ++y)
            for (int x = 0; x < scene.left.cols; ++x) {
                const float d = scene.disparity.at<float>(flipRows ? scene.left.rows - 1 - y : y, x);
                const int xr = warp ? static_cast<int>(std::lround(x - d)) : x;
                if (!std::isfinite(d) || x - d < 0) continue;
                error += cv::norm(scene.left.at<cv::Vec3f>(y, x) - scene.right.at<cv::Vec3f>(y, xr));
                ++n;
            }
        return error / static_cast<double>(n);
    };
    const double warped = meanError(false, true);
    EXPECT_LT(warped, 0.6 * meanError(false, false));  // measured 0.52 on ArtL
    EXPECT_LT(warped, 0.8 * meanError(true, true));    // measured 0.69
}

TEST(StereoDataset, PfmRoundTrip) {
    fixtures::TempDir dir;
    cv::Mat image(3, 4, CV_32FC1);
    for (int i = 0; i < 12; ++i) image.at<float>(i / 4, i % 4) = static_cast<float>(i) * 1.5f;
    writePfm(dir / "a.pfm", image);
    EXPECT_EQ(cv::norm(readPfm(dir / "a.pfm"), image, cv::NORM_INF), 0.0);
    fixtures::writeFile(dir / "b.pfm", "Pf\n4 3\n-1\nshort");
    EXPECT_THROW(readPfm(dir / "b.pfm"), std::runtime_error);
}

TEST(StereoDataset, EmptyOrMissingFoldersAreNamed) {
    fixtures::TempDir dir;
    try {
        findStereoScenes(dir.path());
        FAIL();
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find("no stereo scenes in"), std::string::npos);
    }
    EXPECT_THROW(findStereoScenes(dir / "missing"), std::runtime_error);
}
