#pragma once
// Readers for the stereo data layouts of PROTOCOL.md ("Dataset layouts the tools must read"),
// so the tools take any folder laid out like a public set.

#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace stereoisp {

enum class DisparityEncoding {
    Pfm,         // float32 PFM, non-finite = unknown (Middlebury 2014, ETH3D, FlyingThings)
    PgmQuarter,  // 8-bit, value / 4, 0 = unknown (Middlebury 2003)
    Png256,      // uint16, value / 256, 0 = unknown (KITTI)
};

struct StereoSceneFiles {
    std::string name;  // relative to the folder searched, e.g. "ArtL" or "TEST/A/0000/0006"
    std::string layout;
    std::filesystem::path left, right, disparity;
    DisparityEncoding encoding = DisparityEncoding::Pfm;
};

struct StereoScene {
    std::string name;
    cv::Mat left;       // CV_32FC3, RGB order, [0, 1]
    cv::Mat right;
    cv::Mat disparity;  // CV_32FC1, left view, NaN where unknown
};

// Finds every scene under `root` (itself a scene, or a folder of scenes, nested any depth),
// sorted by name. Throws std::runtime_error naming the folder when it holds none.
std::vector<StereoSceneFiles> findStereoScenes(const std::filesystem::path& root);

// Throws std::runtime_error naming the file that is missing, unreadable or of the wrong size.
StereoScene loadStereoScene(const StereoSceneFiles& files);

// PFM (Pf / PF), rows stored bottom-to-top; a colour PFM yields its first channel.
cv::Mat readPfm(const std::filesystem::path& path);
void writePfm(const std::filesystem::path& path, const cv::Mat& image);

// 8-bit RGB image file -> CV_32FC3 RGB order [0, 1].
cv::Mat readRgbImage(const std::filesystem::path& path);

}  // namespace stereoisp
