#include "isp/calibration_file.h"

#include <cctype>
#include <cstdint>
#include <fstream>
#include <sstream>

#include <opencv2/calib3d.hpp>

namespace stereoisp {
namespace {

std::string slurp(const std::string& file) {
    std::ifstream in(file, std::ios::binary);
    if (!in) throw CalibrationError("cannot read calibration " + file);
    std::ostringstream text;
    text << in.rdbuf();
    return text.str();
}

void checkYamlShape(const std::string& text, const std::string& file) {
    std::istringstream in(text);
    std::string line;
    int number = 0, depth = 0;
    auto refuse = [&](const std::string& why) {
        throw CalibrationError(file + " line " + std::to_string(number) + ": " + why + " (not a calibration file)");
    };
    while (std::getline(in, line)) {
        ++number;
        if (!line.empty() && line.back() == '\r') line.pop_back();
        const auto begin = line.find_first_not_of(" \t");
        if (begin == std::string::npos || line[begin] == '#') continue;
        const std::string body = line.substr(begin);
        if (number == 1 && body.rfind("%YAML", 0) == 0) {
            if (body != "%YAML:1.0" && body != "%YAML 1.0" && body != "%YAML:1.2" && body != "%YAML 1.2")
                refuse("malformed %YAML directive");
            continue;
        }
        if (body == "---" || body == "...") continue;
        std::string values = body;
        if (depth == 0) {
            const auto colon = body.find(':');
            if (colon == std::string::npos || colon == 0) refuse("expected 'key: value'");
            for (std::size_t i = 0; i < colon; ++i)
                if (!std::isalnum(static_cast<unsigned char>(body[i])) && body[i] != '_') refuse("bad key");
            values = body.substr(colon + 1);
        } else if (values.find_first_not_of("0123456789+-.eE, \t[]") != std::string::npos) {
            refuse("a sequence holds something other than numbers");
        }
        for (char c : values) {
            if (c == '[') ++depth;
            if (c == ']' && --depth < 0) refuse("']' without '['");
            if (c == '{' || c == '}' || c == '&' || c == '*' || c == '|' || c == '>' || (static_cast<unsigned char>(c) < 32 && c != '\t'))
                refuse("YAML this reader does not take");
        }
        if (depth > 1) refuse("nested sequences");
    }
    if (depth != 0) refuse("unterminated '['");
}

// cv::FileStorage wants a %YAML directive that ROS files do not carry.
cv::FileStorage openStorage(const std::string& file) {
    std::string text = slurp(file);
    // Calibration files are ASCII text; OpenCV's parsers get nothing else (fuzz_calibration).
    for (unsigned char c : text)
        if (c >= 0x7f || (c < 0x20 && c != '\n' && c != '\r' && c != '\t'))
            throw CalibrationError(file + ": holds bytes that are not text (not a calibration file)");
    const auto start = text.find_first_not_of(" \t\r\n");
    const bool xml = start != std::string::npos &&
                     (text.compare(start, 5, "<?xml") == 0 || text.compare(start, 16, "<opencv_storage>") == 0);
    if (!xml && text.rfind("%YAML", 0) != 0) text = "%YAML:1.0\n---\n" + text;
    // OpenCV 4.6's YAML parser loops for ever on some malformed files (fuzz_calibration found
    // "%YAML:1.0ws: 3" and "---YAML:1.0"), so only the shape calibration files have reaches
    // it: a directive line, document markers, "key: value" lines and numeric flow-sequence
    // continuations.
    if (!xml) checkYamlShape(text, file);
    try {
        cv::FileStorage storage(text, cv::FileStorage::READ | cv::FileStorage::MEMORY |
                                          (xml ? cv::FileStorage::FORMAT_XML : cv::FileStorage::FORMAT_YAML));
        if (!storage.isOpened()) throw CalibrationError(file + ": not a YAML or XML calibration file");
        return storage;
    } catch (const cv::Exception& e) {
        throw CalibrationError(file + ": cannot be parsed (" + e.err + ")");
    }
}

std::vector<double> numbers(const cv::FileNode& node, const std::string& file, const std::string& key) {
    if (node.empty()) throw CalibrationError(file + ": missing '" + key + "'");
    std::vector<double> values;
    try {
        if (node.isMap() && !node["data"].empty()) node["data"] >> values;  // ROS: {rows, cols, data}
        else if (node.isSeq()) node >> values;
        else {
            // OpenCV: !!opencv-matrix. Its size first: OpenCV would allocate whatever it says
            // (found by fuzz_calibration: rows x cols of 48 GB).
            const long rows = node["rows"].empty() ? -1 : static_cast<int>(node["rows"]);
            const long cols = node["cols"].empty() ? -1 : static_cast<int>(node["cols"]);
            if (rows < 1 || cols < 1 || rows * cols > 64)
                throw CalibrationError(file + ": '" + key + "' is a " + std::to_string(rows) + "x" + std::to_string(cols) +
                                       " matrix; a calibration's are at most 64 values");
            cv::Mat m;
            node >> m;
            if (m.empty()) throw CalibrationError(file + ": '" + key + "' is not a matrix");
            m.convertTo(m, CV_64F);
            values.assign(m.begin<double>(), m.end<double>());
        }
    } catch (const cv::Exception& e) {
        throw CalibrationError(file + ": '" + key + "' cannot be read (" + e.err + ")");
    }
    for (double v : values)
        if (!std::isfinite(v)) throw CalibrationError(file + ": '" + key + "' holds a non-finite value");
    return values;
}

template <int M, int N>
cv::Matx<double, M, N> matrix(const cv::FileNode& node, const std::string& file, const std::string& key) {
    const std::vector<double> values = numbers(node, file, key);
    if (values.size() != static_cast<std::size_t>(M * N))
        throw CalibrationError(file + ": '" + key + "' has " + std::to_string(values.size()) + " values, expected " +
                               std::to_string(M) + "x" + std::to_string(N));
    cv::Matx<double, M, N> out;
    for (int i = 0; i < M * N; ++i) out.val[i] = values[i];
    return out;
}

constexpr int64_t kMaxCalibratedPixels = int64_t{1} << 28;

cv::Size sizeOf(const cv::FileStorage& storage, const std::string& file) {
    const int width = storage["image_width"].empty() ? 0 : static_cast<int>(storage["image_width"]);
    const int height = storage["image_height"].empty() ? 0 : static_cast<int>(storage["image_height"]);
    // The pixel count too: OpenCV computes it in int (cv::Size::area), 64040 x 41801 overflowed.
    if (width < 0 || height < 0 || width > 65536 || height > 65536 ||
        static_cast<int64_t>(width) * height > kMaxCalibratedPixels)
        throw CalibrationError(file + ": image size " + std::to_string(width) + "x" + std::to_string(height) +
                               " is not a sensor's (1..65536 a side, at most 2^28 pixels)");
    return {width, height};
}

cv::Size agreeOnSize(const cv::Size& fromFile, const cv::Size& sensor, const std::string& file) {
    const bool fileHasSize = fromFile.width > 0 && fromFile.height > 0;
    if (fileHasSize && sensor.width > 0 && sensor.height > 0 && fromFile != sensor)
        throw CalibrationError(file + ": calibrated for " + std::to_string(fromFile.width) + "x" +
                               std::to_string(fromFile.height) + ", the sensor delivers " + std::to_string(sensor.width) +
                               "x" + std::to_string(sensor.height));
    const cv::Size size = fileHasSize ? fromFile : sensor;
    if (size.width <= 0 || size.height <= 0) throw CalibrationError(file + ": no image size (image_width, image_height) and no sensor to take it from");
    return size;
}

CameraGeometry rosCamera(const std::string& file, const cv::Size& sensor, cv::Size& size) {
    cv::FileStorage storage = openStorage(file);
    size = agreeOnSize(sizeOf(storage, file), sensor, file);
    CameraGeometry camera;
    camera.K = matrix<3, 3>(storage["camera_matrix"], file, "camera_matrix");
    camera.distortionModel = storage["distortion_model"].empty() ? "plumb_bob" : std::string(storage["distortion_model"]);
    camera.distortion = numbers(storage["distortion_coefficients"], file, "distortion_coefficients");
    camera.R = matrix<3, 3>(storage["rectification_matrix"], file, "rectification_matrix");
    camera.P = matrix<3, 4>(storage["projection_matrix"], file, "projection_matrix");
    return camera;
}

void validated(const StereoRig& rig, const std::string& spec) {
    try {
        validateRig(rig);
    } catch (const std::invalid_argument& e) {
        throw CalibrationError(spec + ": " + e.what());
    }
}

void writeMatrix(cv::FileStorage& out, const std::string& key, const cv::Mat& m) { out << key << m; }

}  // namespace

StereoRig readCalibration(const std::string& spec, const cv::Size& sensorSize) {
    const auto comma = spec.find(',');
    StereoRig rig;
    if (comma != std::string::npos) {
        const std::string left = spec.substr(0, comma), right = spec.substr(comma + 1);
        cv::Size leftSize, rightSize;
        rig.primary = rosCamera(left, sensorSize, leftSize);
        rig.secondary = rosCamera(right, sensorSize, rightSize);
        if (leftSize != rightSize) throw CalibrationError(spec + ": the two cameras are calibrated for different sizes");
        rig.imageSize = leftSize;
        validated(rig, spec);
        return rig;
    }
    cv::FileStorage storage = openStorage(spec);
    if (storage["M1"].empty() && !storage["camera_matrix"].empty())
        throw CalibrationError(spec + ": a ROS camera_info file describes one camera; give LEFT.yaml,RIGHT.yaml");
    const cv::Size size = agreeOnSize(sizeOf(storage, spec), sensorSize, spec);
    const auto K1 = matrix<3, 3>(storage["M1"], spec, "M1");
    const auto K2 = matrix<3, 3>(storage["M2"], spec, "M2");
    const auto D1 = numbers(storage["D1"], spec, "D1");
    const auto D2 = numbers(storage["D2"], spec, "D2");
    const auto R = matrix<3, 3>(storage["R"], spec, "R");
    const auto T = matrix<3, 1>(storage["T"], spec, "T");
    if (!storage["R1"].empty() && !storage["P1"].empty()) {
        rig.imageSize = size;
        rig.primary = {K1, D1, D1.size() == 8 ? "rational_polynomial" : "plumb_bob", matrix<3, 3>(storage["R1"], spec, "R1"),
                       matrix<3, 4>(storage["P1"], spec, "P1")};
        rig.secondary = {K2, D2, D2.size() == 8 ? "rational_polynomial" : "plumb_bob", matrix<3, 3>(storage["R2"], spec, "R2"),
                         matrix<3, 4>(storage["P2"], spec, "P2")};
        rig.R = R;
        rig.T = cv::Vec3d(T.val);
        validated(rig, spec);
        return rig;
    }
    try {
        return rigFromStereoCalibration(size, K1, D1, K2, D2, R, cv::Vec3d(T.val));
    } catch (const std::invalid_argument& e) {
        throw CalibrationError(spec + ": " + e.what());
    } catch (const cv::Exception& e) {
        throw CalibrationError(spec + ": rectification failed (" + e.err + ")");
    }
}

void writeOpenCvCalibration(const StereoRig& rig, const std::string& file) {
    const bool xml = file.size() > 4 && file.substr(file.size() - 4) == ".xml";
    cv::FileStorage out(file, cv::FileStorage::WRITE | (xml ? cv::FileStorage::FORMAT_XML : cv::FileStorage::FORMAT_YAML));
    if (!out.isOpened()) throw CalibrationError("cannot write calibration " + file);
    out << "image_width" << rig.imageSize.width << "image_height" << rig.imageSize.height;
    writeMatrix(out, "M1", cv::Mat(rig.primary.K));
    writeMatrix(out, "D1", cv::Mat(rig.primary.distortion).t());
    writeMatrix(out, "M2", cv::Mat(rig.secondary.K));
    writeMatrix(out, "D2", cv::Mat(rig.secondary.distortion).t());
    if (rig.R) writeMatrix(out, "R", cv::Mat(*rig.R));
    if (rig.T) writeMatrix(out, "T", cv::Mat(*rig.T));
    writeMatrix(out, "R1", cv::Mat(rig.primary.R));
    writeMatrix(out, "R2", cv::Mat(rig.secondary.R));
    writeMatrix(out, "P1", cv::Mat(rig.primary.P));
    writeMatrix(out, "P2", cv::Mat(rig.secondary.P));
}

void writeRosCalibration(const StereoRig& rig, const std::string& left, const std::string& right) {
    auto list = [](const double* values, int n) {
        std::ostringstream text;
        text.precision(17);
        text << "[";
        for (int i = 0; i < n; ++i) text << (i ? ", " : "") << values[i];
        return text.str() + "]";
    };
    auto write = [&](const CameraGeometry& camera, const std::string& file, const char* name) {
        std::ofstream out(file);
        if (!out) throw CalibrationError("cannot write calibration " + file);
        out << "image_width: " << rig.imageSize.width << "\nimage_height: " << rig.imageSize.height
            << "\ncamera_name: " << name << "\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: " << list(camera.K.val, 9)
            << "\ndistortion_model: " << camera.distortionModel << "\ndistortion_coefficients:\n  rows: 1\n  cols: "
            << camera.distortion.size() << "\n  data: "
            << list(camera.distortion.data(), static_cast<int>(camera.distortion.size()))
            << "\nrectification_matrix:\n  rows: 3\n  cols: 3\n  data: " << list(camera.R.val, 9)
            << "\nprojection_matrix:\n  rows: 3\n  cols: 4\n  data: " << list(camera.P.val, 12) << "\n";
        if (!out) throw CalibrationError("cannot write calibration " + file);
    };
    write(rig.primary, left, "left");
    write(rig.secondary, right, "right");
}

}  // namespace stereoisp
