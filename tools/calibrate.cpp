#include "tools/calibrate.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <stdexcept>

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "isp/calibration_file.h"
#include "isp/demosaic.h"
#include "isp/mosaic.h"
#include "replay/recording.h"

namespace stereoisp {
namespace {

// The view as the board detector wants it: demosaicked, grey, 8-bit, gamma-lifted so a dim
// recording still has contrast.
cv::Mat greyView(const RawFrame& frame, const SensorInfo& sensor) {
    const cv::Mat mosaic = normaliseSamples(frame.samples, sensor.width, sensor.height, sensor.blackLevel, sensor.whiteLevel);
    cv::Mat rgb = demosaicBilinear(mosaic, sensor.format), grey, lifted;
    cv::cvtColor(rgb, grey, cv::COLOR_RGB2GRAY);
    cv::max(grey, 0.0, grey);
    cv::pow(grey, 1.0 / 2.2, lifted);
    cv::Mat out;
    lifted.convertTo(out, CV_8U, 255.0);
    return out;
}

// One view's detection: corners in the image and the board points they are.
struct Detection {
    std::vector<cv::Point2f> image;
    std::vector<int> ids;  // ChArUco corner ids; chessboard: 0 .. n - 1
};

bool findChessboard(const cv::Mat& grey, const cv::Size& board, Detection& found) {
    if (!cv::findChessboardCorners(grey, board, found.image,
                                   cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_FAST_CHECK))
        return false;
    cv::cornerSubPix(grey, found.image, {5, 5}, {-1, -1},
                     cv::TermCriteria(cv::TermCriteria::EPS | cv::TermCriteria::COUNT, 50, 0.01));
    found.ids.resize(found.image.size());
    for (std::size_t i = 0; i < found.ids.size(); ++i) found.ids[i] = static_cast<int>(i);
    return true;
}

bool findCharuco(const cv::Mat& grey, const cv::Ptr<cv::aruco::CharucoBoard>& board, Detection& found) {
    std::vector<std::vector<cv::Point2f>> markers;
    std::vector<int> markerIds;
    cv::aruco::detectMarkers(grey, board->dictionary, markers, markerIds);
    if (markerIds.size() < 4) return false;
    cv::Mat corners, ids;
    cv::aruco::interpolateCornersCharuco(markers, markerIds, grey, board, corners, ids);
    if (ids.total() < 6) return false;
    found.image.assign(corners.begin<cv::Point2f>(), corners.end<cv::Point2f>());
    found.ids.assign(ids.begin<int>(), ids.end<int>());
    return true;
}

double coverageOf(const std::vector<std::vector<cv::Point2f>>& views, const cv::Size& size) {
    constexpr int kCols = 6, kRows = 4;
    bool touched[kRows][kCols] = {};
    for (const auto& corners : views)
        for (const auto& c : corners) {
            const int col = std::clamp(static_cast<int>(c.x * kCols / size.width), 0, kCols - 1);
            const int row = std::clamp(static_cast<int>(c.y * kRows / size.height), 0, kRows - 1);
            touched[row][col] = true;
        }
    int n = 0;
    for (auto& row : touched)
        for (bool t : row) n += t;
    return static_cast<double>(n) / (kCols * kRows);
}

}  // namespace

int arucoDictionary(const std::string& name) {
    static const std::pair<const char*, int> kNames[] = {
        {"DICT_4X4_50", cv::aruco::DICT_4X4_50},     {"DICT_4X4_100", cv::aruco::DICT_4X4_100},
        {"DICT_4X4_250", cv::aruco::DICT_4X4_250},   {"DICT_5X5_50", cv::aruco::DICT_5X5_50},
        {"DICT_5X5_100", cv::aruco::DICT_5X5_100},   {"DICT_5X5_250", cv::aruco::DICT_5X5_250},
        {"DICT_6X6_50", cv::aruco::DICT_6X6_50},     {"DICT_6X6_100", cv::aruco::DICT_6X6_100},
        {"DICT_6X6_250", cv::aruco::DICT_6X6_250},   {"DICT_ARUCO_ORIGINAL", cv::aruco::DICT_ARUCO_ORIGINAL}};
    for (const auto& [text, id] : kNames)
        if (name == text) return id;
    return -1;
}

CalibrationReport calibrateRig(const CalibrateOptions& options) {
    RecordingReader reader(options.recording);
    const SensorInfo& sensor = reader.sensor();
    const cv::Size size(static_cast<int>(sensor.width), static_cast<int>(sensor.height));
    const bool charuco = options.charuco.area() > 0;
    cv::Ptr<cv::aruco::CharucoBoard> charucoBoard;
    std::vector<cv::Point3f> board;  // board point of each id
    std::string boardName;
    if (charuco) {
        const int dictionary = arucoDictionary(options.dictionary);
        if (dictionary < 0) throw std::runtime_error("unknown ArUco dictionary '" + options.dictionary + "'");
        charucoBoard = cv::aruco::CharucoBoard::create(options.charuco.width, options.charuco.height,
                                                       static_cast<float>(options.squareM), static_cast<float>(options.markerM),
                                                       cv::aruco::getPredefinedDictionary(dictionary));
        board = charucoBoard->chessboardCorners;
        boardName = std::to_string(options.charuco.width) + "x" + std::to_string(options.charuco.height) + " ChArUco";
    } else {
        for (int r = 0; r < options.board.height; ++r)
            for (int c = 0; c < options.board.width; ++c)
                board.emplace_back(static_cast<float>(c * options.squareM), static_cast<float>(r * options.squareM), 0.f);
        boardName = std::to_string(options.board.width) + "x" + std::to_string(options.board.height);
    }
    auto find = [&](const cv::Mat& grey, Detection& found) {
        return charuco ? findCharuco(grey, charucoBoard, found) : findChessboard(grey, options.board, found);
    };

    CalibrationReport report;
    // Per used view: the board points both cameras saw, and where each saw them.
    std::vector<std::vector<cv::Point3f>> objects;
    std::vector<std::vector<cv::Point2f>> left, right;
    std::vector<int> records;
    for (std::size_t i = 0; i < reader.size(); ++i) {
        const RawPair pair = reader.read(i);
        ++report.searched;
        Detection l, r;
        const cv::Mat greyLeft = greyView(pair.primary, sensor), greyRight = greyView(pair.secondary, sensor);
        const bool foundLeft = find(greyLeft, l);
        const bool foundRight = foundLeft && find(greyRight, r);
        if (!options.dump.empty()) {
            std::filesystem::create_directories(options.dump);
            for (int camera = 0; camera < 2; ++camera) {
                cv::Mat colour;
                cv::cvtColor(camera ? greyRight : greyLeft, colour, cv::COLOR_GRAY2BGR);
                const Detection& d = camera ? r : l;
                for (const auto& p : d.image) cv::circle(colour, p, 3, {0, 0, 255}, 1, cv::LINE_AA);
                char name[64];
                std::snprintf(name, sizeof name, "view_%04zu_%s.png", i, camera ? "secondary" : "primary");
                cv::imwrite((std::filesystem::path(options.dump) / name).string(), colour);
            }
        }
        if (!foundLeft || !foundRight) continue;
        // The corners both cameras found (all of them for a chessboard).
        std::vector<cv::Point3f> object;
        std::vector<cv::Point2f> inLeft, inRight;
        for (std::size_t a = 0; a < l.ids.size(); ++a)
            for (std::size_t b = 0; b < r.ids.size(); ++b)
                if (l.ids[a] == r.ids[b]) {
                    object.push_back(board.at(static_cast<std::size_t>(l.ids[a])));
                    inLeft.push_back(l.image[a]);
                    inRight.push_back(r.image[b]);
                }
        if (object.size() < 6) continue;
        objects.push_back(object);
        left.push_back(inLeft);
        right.push_back(inRight);
        records.push_back(static_cast<int>(i));
    }
    report.found = static_cast<int>(left.size());
    if (report.found < options.minViews)
        throw std::runtime_error(options.recording + ": the " + boardName + " board was found in both views of " +
                                 std::to_string(report.found) + " of " + std::to_string(report.searched) +
                                 " record(s); at least " + std::to_string(options.minViews) + " are needed");

    const int flags = cv::CALIB_FIX_K3;
    auto calibrate = [&](const std::vector<int>& use, std::vector<double>& errors) {
        std::vector<std::vector<cv::Point3f>> object;
        std::vector<std::vector<cv::Point2f>> l, r;
        for (int k : use) object.push_back(objects[k]), l.push_back(left[k]), r.push_back(right[k]);
        cv::Mat K1, D1, K2, D2, R, T, E, F, perView;
        cv::calibrateCamera(object, l, size, K1, D1, cv::noArray(), cv::noArray(), flags);
        cv::calibrateCamera(object, r, size, K2, D2, cv::noArray(), cv::noArray(), flags);
        const double rms = cv::stereoCalibrate(object, l, r, K1, D1, K2, D2, size, R, T, E, F, perView,
                                               flags | cv::CALIB_USE_INTRINSIC_GUESS,
                                               cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-7));
        errors.clear();
        for (int v = 0; v < perView.rows; ++v)
            errors.push_back(std::sqrt(0.5 * (perView.at<double>(v, 0) * perView.at<double>(v, 0) +
                                              perView.at<double>(v, 1) * perView.at<double>(v, 1))));
        report.rig = rigFromStereoCalibration(size, cv::Matx33d(K1), D1, cv::Matx33d(K2), D2, cv::Matx33d(R), cv::Vec3d(T));
        return rms;
    };
    std::vector<int> use(left.size());
    for (std::size_t k = 0; k < use.size(); ++k) use[k] = static_cast<int>(k);
    std::vector<double> errors;
    report.rms = calibrate(use, errors);
    // Views far worse than the rest (motion blur, a misdetected corner) pull the fit: drop them once.
    std::vector<double> sorted = errors;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double limit = options.outlierFactor * sorted[sorted.size() / 2];
    std::vector<int> kept;
    for (std::size_t k = 0; k < use.size(); ++k) {
        if (errors[k] > limit) report.dropped.push_back(records[use[k]]);
        else kept.push_back(use[k]);
    }
    if (!report.dropped.empty() && static_cast<int>(kept.size()) >= options.minViews) {
        report.rms = calibrate(kept, errors);
    } else {
        kept = use;
        report.dropped.clear();
    }
    for (int k : kept) report.views.push_back(records[k]);
    report.viewErrors = errors;
    std::vector<std::vector<cv::Point2f>> usedLeft, usedRight;
    for (int k : kept) usedLeft.push_back(left[k]), usedRight.push_back(right[k]);
    report.coverage[0] = coverageOf(usedLeft, size);
    report.coverage[1] = coverageOf(usedRight, size);
    writeOpenCvCalibration(report.rig, options.out);
    if (!options.ros.empty()) {
        const auto comma = options.ros.find(',');
        writeRosCalibration(report.rig, options.ros.substr(0, comma), options.ros.substr(comma + 1));
    }
    return report;
}

}  // namespace stereoisp
