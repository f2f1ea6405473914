#pragma once
// Test data with a known answer for `stereoisp calibrate`: a chessboard seen by both cameras
// of a known rig (lens distortion included) at random poses, rendered by ray casting with 4x
// supersampling, mosaicked with P100 noise and written as a recording.

#include <filesystem>
#include <random>

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "isp/mosaic.h"
#include "offline/synthesis.h"
#include "replay/recorder.h"

namespace stereoisp::fixtures {

struct ChessboardScene {
    cv::Size board{9, 6};  // inner corners
    double square = 0.03;  // metres
    // A printed board instead of the analytic chessboard (e.g. a ChArUco board's draw()):
    // grey CV_32FC1 covering [0, width] x [0, height] metres of the board's coordinates.
    cv::Mat texture;
    double textureWidthM = 0, textureHeightM = 0;
    bool textureYUp = false;  // board y grows towards the image's top row
};

// The ChArUco board of `squares` squares as a scene, oriented as its corners are defined.
inline ChessboardScene charucoScene(const cv::Size& squares, double square, double marker, int dictionary) {
    const auto board = cv::aruco::CharucoBoard::create(squares.width, squares.height, static_cast<float>(square),
                                                       static_cast<float>(marker), cv::aruco::getPredefinedDictionary(dictionary));
    const int ppm = 3000;  // pixels per metre of the printed board
    cv::Mat image;
    board->draw({static_cast<int>(squares.width * square * ppm), static_cast<int>(squares.height * square * ppm)}, image, 0, 1);
    ChessboardScene scene;
    image.convertTo(scene.texture, CV_32F, 0.77 / 255.0, 0.08);
    scene.textureWidthM = squares.width * square;
    scene.textureHeightM = squares.height * square;
    // Which way does the board's y run in its own drawing? Detect corner 0 on the flat print.
    std::vector<std::vector<cv::Point2f>> markers;
    std::vector<int> ids;
    cv::aruco::detectMarkers(image, board->dictionary, markers, ids);
    cv::Mat corners, cornerIds;
    cv::aruco::interpolateCornersCharuco(markers, ids, image, board, corners, cornerIds);
    for (std::size_t i = 0; i < cornerIds.total(); ++i)
        if (cornerIds.at<int>(static_cast<int>(i)) == 0)
            scene.textureYUp = std::abs(corners.at<cv::Point2f>(static_cast<int>(i)).y - board->chessboardCorners[0].y * ppm) > 2;
    scene.square = square;
    return scene;
}

// Normalised ray (x, y, 1) of each supersample of each native pixel of `camera`.
inline std::vector<cv::Point2f> cameraRays(const CameraGeometry& camera, const cv::Size& size) {
    std::vector<cv::Point2f> pixels;
    for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x)
            for (float dy : {-0.25f, 0.25f})
                for (float dx : {-0.25f, 0.25f}) pixels.emplace_back(x + dx, y + dy);
    std::vector<cv::Point2f> rays;
    cv::undistortPoints(pixels, rays, cv::Mat(camera.K), camera.distortion, cv::noArray(), cv::noArray(),
                        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 20, 1e-6));
    return rays;
}

// Board pose in a camera's frame: X = R [u v 0] + t.
inline cv::Mat renderBoard(const std::vector<cv::Point2f>& rays, const cv::Size& size, const cv::Matx33d& R,
                           const cv::Vec3d& t, const ChessboardScene& scene) {
    const cv::Vec3d normal(R(0, 2), R(1, 2), R(2, 2));
    const double sq = scene.square;
    // Inner corners at 0 .. (cols - 1) sq: cols + 1 squares from -sq to cols sq, a white margin round them.
    const double maxU = scene.board.width * sq, maxV = scene.board.height * sq;
    cv::Mat grey(size, CV_32FC1);
    std::size_t i = 0;
    for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x) {
            float sum = 0;
            for (int s = 0; s < 4; ++s, ++i) {
                const cv::Vec3d dir(rays[i].x, rays[i].y, 1.0);
                const double along = normal.dot(t) / normal.dot(dir);
                const cv::Vec3d onBoard = R.t() * (along * dir - t);
                const double u = onBoard[0], v = onBoard[1];
                float value = 0.3f;  // the room
                if (!scene.texture.empty()) {
                    const double w = scene.textureWidthM, h = scene.textureHeightM;
                    if (u >= -sq && v >= -sq && u <= w + sq && v <= h + sq) value = 0.85f;  // white margin
                    if (u >= 0 && v >= 0 && u < w && v < h) {
                        const int px = static_cast<int>(u / w * scene.texture.cols);
                        const int row = static_cast<int>(v / h * scene.texture.rows);
                        value = scene.texture.at<float>(scene.textureYUp ? scene.texture.rows - 1 - row : row, px);
                    }
                } else {
                    if (u >= -2 * sq && v >= -2 * sq && u <= maxU + sq && v <= maxV + sq) value = 0.85f;  // white margin
                    if (u >= -sq && v >= -sq && u < maxU && v < maxV)
                        value = ((static_cast<int>(std::floor(u / sq)) + static_cast<int>(std::floor(v / sq))) & 1) ? 0.85f : 0.08f;
                }
                sum += value;
            }
            grey.at<float>(y, x) = sum / 4;
        }
    cv::Mat rgb;
    cv::cvtColor(grey, rgb, cv::COLOR_GRAY2RGB);
    return rgb;
}

inline void writeChessboardRecording(const std::filesystem::path& path, const StereoRig& rig, int poses, uint32_t seed,
                                     const ChessboardScene& scene = {}) {
    const cv::Size size = rig.imageSize;
    const auto leftRays = cameraRays(rig.primary, size), rightRays = cameraRays(rig.secondary, size);
    SensorInfo sensor;
    sensor.width = static_cast<unsigned>(size.width);
    sensor.height = static_cast<unsigned>(size.height);
    sensor.format = BayerFormat(BayerFormat::Order::RGGB, 12);
    sensor.blackLevel = 256;
    sensor.whiteLevel = 4095;
    RecorderOptions options;
    options.path = path;
    options.provenance = "chessboard rendered through a known rig (tests/chessboard_recording.h)";
    std::unique_ptr<PairRecorder> recorder;
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> unit(-1, 1), depth(0.75, 1.2);
    const cv::Vec3d centre = scene.texture.empty()
                                 ? cv::Vec3d((scene.board.width - 1) * scene.square / 2, (scene.board.height - 1) * scene.square / 2, 0)
                                 : cv::Vec3d(scene.textureWidthM / 2, scene.textureHeightM / 2, 0);
    for (int p = 0; p < poses; ++p) {
        cv::Mat rotation;
        cv::Rodrigues(cv::Vec3d(0.45 * unit(rng), 0.45 * unit(rng), 0.2 * unit(rng)), rotation);
        const cv::Matx33d Rb(rotation);
        const double z = depth(rng);
        // Anywhere both cameras see it: the secondary sits at +x.
        const cv::Vec3d where(0.05 + 0.14 * z * unit(rng), 0.1 * z * unit(rng), z);
        const cv::Vec3d tb = where - Rb * centre;
        const cv::Mat left = renderBoard(leftRays, size, Rb, tb, scene);
        const cv::Mat right = renderBoard(rightRays, size, *rig.R * Rb, *rig.R * tb + *rig.T, scene);
        std::mt19937_64 noiseRng(seed + static_cast<uint64_t>(p));
        const NoisyRawPair raw = synthesiseRawPair(left, right, sensor.format, *NoiseCondition::parse("P100"), noiseRng);
        if (!recorder) {
            sensor.noise = raw.noise;
            recorder = std::make_unique<PairRecorder>(sensor, options);
        }
        RawPair pair;
        pair.sequence = static_cast<uint64_t>(p);
        pair.primary.samples = quantiseMosaic(raw.primary, sensor.blackLevel, sensor.whiteLevel, 12);
        pair.secondary.samples = quantiseMosaic(raw.secondary, sensor.blackLevel, sensor.whiteLevel, 12);
        pair.primary.captured.monotonicNs = pair.secondary.captured.monotonicNs = p * 100000000LL;
        recorder->append(pair);
    }
}

}  // namespace stereoisp::fixtures
