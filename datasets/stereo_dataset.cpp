#include "datasets/stereo_dataset.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace fs = std::filesystem;

namespace stereoisp {
namespace {

std::string relativeName(const fs::path& root, const fs::path& dir) {
    std::string name = fs::relative(dir, root).generic_string();
    return name == "." ? dir.filename().string() : name;
}

// FlyingThings3D: frames_cleanpass/<...>/left/NNNN.png with disparity/<...>/left/NNNN.pfm, and
// the sceneflow_sample variant RGB_cleanpass/left/X.png with disparity/left/X.pfm.
void addFlyingThings(const fs::path& root, const fs::path& leftDir, std::vector<StereoSceneFiles>& out) {
    const fs::path rightDir = leftDir.parent_path() / "right";
    if (!fs::is_directory(rightDir)) return;
    std::string left = leftDir.generic_string();
    for (const char* images : {"frames_cleanpass", "RGB_cleanpass", "frames_finalpass"}) {
        const auto at = left.rfind(images);
        if (at == std::string::npos) continue;
        const fs::path dispDir = left.substr(0, at) + "disparity" + left.substr(at + std::strlen(images));
        if (!fs::is_directory(dispDir)) return;
        for (const auto& entry : fs::directory_iterator(leftDir)) {
            if (entry.path().extension() != ".png") continue;
            StereoSceneFiles files;
            files.layout = "flyingthings3d";
            files.left = entry.path();
            files.right = rightDir / entry.path().filename();
            files.disparity = dispDir / entry.path().filename().replace_extension(".pfm");
            if (!fs::exists(files.right) || !fs::exists(files.disparity)) continue;
            files.name = relativeName(root, leftDir.parent_path()) + "/" + entry.path().stem().string();
            out.push_back(files);
        }
        return;
    }
}

// KITTI: image_2 + image_3 + disp_occ_0 (2015) or colored_0 + colored_1 + disp_occ (2012).
void addKitti(const fs::path& root, const fs::path& dir, std::vector<StereoSceneFiles>& out) {
    struct Layout { const char *left, *right, *disp, *name; };
    for (const Layout& layout : {Layout{"image_2", "image_3", "disp_occ_0", "kitti2015"},
                                 Layout{"colored_0", "colored_1", "disp_occ", "kitti2012"}}) {
        if (!fs::is_directory(dir / layout.left) || !fs::is_directory(dir / layout.disp)) continue;
        for (const auto& entry : fs::directory_iterator(dir / layout.disp)) {
            if (entry.path().extension() != ".png") continue;
            StereoSceneFiles files;
            files.layout = layout.name;
            files.left = dir / layout.left / entry.path().filename();
            files.right = dir / layout.right / entry.path().filename();
            files.disparity = entry.path();
            files.encoding = DisparityEncoding::Png256;
            if (!fs::exists(files.left) || !fs::exists(files.right)) continue;
            files.name = relativeName(root, dir) + "/" + entry.path().stem().string();
            out.push_back(files);
        }
    }
}

void search(const fs::path& root, const fs::path& dir, std::vector<StereoSceneFiles>& out, int depth) {
    if (depth > 8) return;
    if (fs::exists(dir / "im0.png") && fs::exists(dir / "im1.png") && fs::exists(dir / "disp0GT.pfm")) {
        out.push_back({relativeName(root, dir), "middlebury2014", dir / "im0.png", dir / "im1.png",
                       dir / "disp0GT.pfm", DisparityEncoding::Pfm});
        return;
    }
    if (fs::exists(dir / "im2.png") && fs::exists(dir / "im6.png") && fs::exists(dir / "disp2.pgm")) {
        out.push_back({relativeName(root, dir), "middlebury2003", dir / "im2.png", dir / "im6.png",
                       dir / "disp2.pgm", DisparityEncoding::PgmQuarter});
        return;
    }
    if (dir.filename() == "left") {
        addFlyingThings(root, dir, out);
        return;
    }
    addKitti(root, dir, out);
    std::vector<fs::path> children;
    for (const auto& entry : fs::directory_iterator(dir))
        if (entry.is_directory()) children.push_back(entry.path());
    std::sort(children.begin(), children.end());
    for (const auto& child : children) search(root, child, out, depth + 1);
}

}  // namespace

std::vector<StereoSceneFiles> findStereoScenes(const fs::path& root) {
    if (!fs::is_directory(root)) throw std::runtime_error("stereo data folder not found: " + root.string());
    std::vector<StereoSceneFiles> scenes;
    search(root, root, scenes, 0);
    if (scenes.empty())
        throw std::runtime_error("no stereo scenes in " + root.string() +
                                 " (expected a Middlebury, KITTI or FlyingThings3D layout)");
    std::sort(scenes.begin(), scenes.end(),
              [](const auto& a, const auto& b) { return a.name < b.name; });
    return scenes;
}

cv::Mat readRgbImage(const fs::path& path) {
    if (!fs::exists(path)) throw std::runtime_error("image not found: " + path.string());
    cv::Mat bgr = cv::imread(path.string(), cv::IMREAD_COLOR);
    if (bgr.empty()) throw std::runtime_error("cannot decode image: " + path.string());
    cv::Mat rgb;
    cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
    rgb.convertTo(rgb, CV_32FC3, 1.0 / 255.0);
    return rgb;
}

cv::Mat readPfm(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw std::runtime_error("cannot open PFM file: " + path.string());
    std::string magic;
    int width = 0, height = 0;
    double scale = 0;
    in >> magic >> width >> height >> scale;
    if ((magic != "Pf" && magic != "PF") || width <= 0 || height <= 0 || scale == 0 || !in)
        throw std::runtime_error("not a PFM file: " + path.string());
    in.get();  // the single whitespace byte before the data
    const int channels = magic == "PF" ? 3 : 1;
    std::vector<float> data(static_cast<std::size_t>(width) * height * channels);
    in.read(reinterpret_cast<char*>(data.data()), static_cast<std::streamsize>(data.size() * sizeof(float)));
    if (!in) throw std::runtime_error("PFM file is truncated: " + path.string());
    if (scale > 0) {  // big-endian data
        for (float& value : data) {
            uint32_t bits;
            std::memcpy(&bits, &value, 4);
            bits = __builtin_bswap32(bits);
            std::memcpy(&value, &bits, 4);
        }
    }
    cv::Mat image(height, width, CV_32FC1);
    for (int y = 0; y < height; ++y) {
        const float* row = data.data() + static_cast<std::size_t>(height - 1 - y) * width * channels;
        float* out = image.ptr<float>(y);
        for (int x = 0; x < width; ++x) out[x] = row[x * channels];
    }
    return image;
}

void writePfm(const fs::path& path, const cv::Mat& image) {
    CV_Assert(image.type() == CV_32FC1);
    std::ofstream out(path, std::ios::binary);
    out << "Pf\n" << image.cols << " " << image.rows << "\n-1\n";
    for (int y = image.rows - 1; y >= 0; --y)
        out.write(reinterpret_cast<const char*>(image.ptr<float>(y)), static_cast<std::streamsize>(image.cols * 4));
    if (!out) throw std::runtime_error("cannot write PFM file: " + path.string());
}

StereoScene loadStereoScene(const StereoSceneFiles& files) {
    StereoScene scene;
    scene.name = files.name;
    scene.left = readRgbImage(files.left);
    scene.right = readRgbImage(files.right);
    if (scene.left.size() != scene.right.size())
        throw std::runtime_error("left and right images differ in size in scene " + files.name);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    switch (files.encoding) {
    case DisparityEncoding::Pfm:
        scene.disparity = readPfm(files.disparity);
        for (auto it = scene.disparity.begin<float>(); it != scene.disparity.end<float>(); ++it)
            if (!std::isfinite(*it) || *it <= 0.f) *it = nan;
        break;
    case DisparityEncoding::PgmQuarter:
    case DisparityEncoding::Png256: {
        cv::Mat raw = cv::imread(files.disparity.string(), cv::IMREAD_UNCHANGED);
        if (raw.empty()) throw std::runtime_error("cannot decode disparity: " + files.disparity.string());
        const double scale = files.encoding == DisparityEncoding::PgmQuarter ? 0.25 : 1.0 / 256.0;
        raw.convertTo(scene.disparity, CV_32F, scale);
        scene.disparity.setTo(nan, raw == 0);
        break;
    }
    }
    if (scene.disparity.size() != scene.left.size())
        throw std::runtime_error("disparity size differs from the image size: " + files.disparity.string());
    return scene;
}

}  // namespace stereoisp
