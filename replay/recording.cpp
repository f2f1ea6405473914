#include "replay/recording.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>

#include <fcntl.h>
#include <unistd.h>
#include <zlib.h>

#include "common/byte_order.h"
#include "isp/mosaic.h"
#include "proto/image_message.h"

namespace fs = std::filesystem;

namespace stereoisp {
namespace {

constexpr char kFileMagic[8] = {'S', 'I', 'S', 'P', 'R', 'A', 'W', '1'};
constexpr char kRecordMagic[4] = {'S', 'R', 'E', 'C'};
constexpr std::size_t kFilePrefix = 16;    // magic + size + crc
constexpr std::size_t kRecordPrefix = 16;  // magic + size + crc(payload) + crc(prefix)
constexpr uint32_t kMaxHeaderSize = 1u << 20;
constexpr uint32_t kMaxPayloadSize = 1u << 30;

uint32_t crc32Of(const void* data, std::size_t size) {
    return static_cast<uint32_t>(::crc32(0L, static_cast<const Bytef*>(data), static_cast<uInt>(size)));
}

std::size_t frameBytes(const SensorInfo& sensor) {
    return static_cast<std::size_t>(sensor.height) * sensor.format.bytesPerLine(sensor.width);
}

// Why a record's content does not fit the header, or "" when it does.
std::string checkRecordContent(const v1::RawPairRecord& record, const SensorInfo& sensor) {
    const std::size_t expected = frameBytes(sensor);
    const std::string size = std::to_string(sensor.width) + "x" + std::to_string(sensor.height);
    if (record.primary().size() != expected)
        return "primary frame holds " + std::to_string(record.primary().size()) + " bytes, expected " +
               std::to_string(expected) + " for " + size + " " + sensor.format.toString();
    if (record.secondary().size() != expected)
        return "secondary frame holds " + std::to_string(record.secondary().size()) + " bytes, expected " +
               std::to_string(expected) + " for " + size + " " + sensor.format.toString();
    if (record.has_truth()) {
        for (const v1::Image* image : {&record.truth().primary_rgb(), &record.truth().disparity()}) {
            if (image->data().empty()) continue;
            if (image->width() != sensor.width || image->height() != sensor.height)
                return "ground truth image is " + std::to_string(image->width()) + "x" +
                       std::to_string(image->height()) + ", expected " + size;
        }
    }
    return {};
}

template <int M, int N>
void putMatrix(const cv::Matx<double, M, N>& m, google::protobuf::RepeatedField<double>& out) {
    for (int i = 0; i < M * N; ++i) out.Add(m.val[i]);
}

template <int M, int N>
cv::Matx<double, M, N> getMatrix(const google::protobuf::RepeatedField<double>& in, const char* what) {
    if (in.size() != M * N)
        throw std::invalid_argument(std::string(what) + " has " + std::to_string(in.size()) + " values, expected " +
                                    std::to_string(M * N));
    cv::Matx<double, M, N> m;
    for (int i = 0; i < M * N; ++i) m.val[i] = in.Get(i);
    return m;
}

// A noise model as the fusion and the networks need it: finite and not negative.
NoiseParams noiseFromMessage(const v1::NoiseParams& in, const std::string& what) {
    const NoiseParams noise{in.a(), in.b()};
    if (!std::isfinite(noise.a) || !std::isfinite(noise.b) || noise.a < 0 || noise.b < 0)
        throw RecordingError(what + ": noise model a=" + std::to_string(noise.a) + " b=" + std::to_string(noise.b) +
                             " is not finite and >= 0");
    return noise;
}

}  // namespace

v1::StereoRigModel rigToMessage(const StereoRig& rig) {
    v1::StereoRigModel message;
    message.set_width(static_cast<uint32_t>(rig.imageSize.width));
    message.set_height(static_cast<uint32_t>(rig.imageSize.height));
    auto camera = [](const CameraGeometry& c, v1::CameraGeometry& out) {
        putMatrix(c.K, *out.mutable_k());
        for (double d : c.distortion) out.add_distortion(d);
        out.set_distortion_model(c.distortionModel);
        putMatrix(c.R, *out.mutable_r());
        putMatrix(c.P, *out.mutable_p());
    };
    camera(rig.primary, *message.mutable_primary());
    camera(rig.secondary, *message.mutable_secondary());
    return message;
}

StereoRig rigFromMessage(const v1::StereoRigModel& message) {
    StereoRig rig;
    rig.imageSize = {static_cast<int>(message.width()), static_cast<int>(message.height())};
    auto camera = [](const v1::CameraGeometry& in, CameraGeometry& c) {
        c.K = getMatrix<3, 3>(in.k(), "camera matrix");
        c.distortion.assign(in.distortion().begin(), in.distortion().end());
        c.distortionModel = in.distortion_model();
        c.R = getMatrix<3, 3>(in.r(), "rectification matrix");
        c.P = getMatrix<3, 4>(in.p(), "projection matrix");
    };
    camera(message.primary(), rig.primary);
    camera(message.secondary(), rig.secondary);
    validateRig(rig);
    return rig;
}

v1::ColourInfo colourToMessage(const ColourMetadata& colour) {
    v1::ColourInfo message;
    message.set_domain("linear");
    for (double g : colour.whiteBalance) message.add_white_balance(g);
    for (double v : colour.cameraToSrgb.val) message.add_camera_to_srgb(v);
    message.set_estimated(colour.estimated);
    return message;
}

std::optional<ColourMetadata> colourFromMessage(const v1::ColourInfo& message) {
    if (message.domain().empty() || message.domain() == "srgb-mosaic") return std::nullopt;
    if (message.domain() != "linear")
        throw std::invalid_argument("unknown colour domain '" + message.domain() + "' (srgb-mosaic or linear)");
    if (message.white_balance_size() != 3) throw std::invalid_argument("white balance needs 3 gains");
    ColourMetadata colour;
    for (int c = 0; c < 3; ++c) {
        colour.whiteBalance[c] = message.white_balance(c);
        if (!(colour.whiteBalance[c] > 0) || !std::isfinite(colour.whiteBalance[c]) || colour.whiteBalance[c] > 1e3)
            throw std::invalid_argument("white-balance gain " + std::to_string(colour.whiteBalance[c]) + " is not in (0, 1000]");
    }
    colour.cameraToSrgb = getMatrix<3, 3>(message.camera_to_srgb(), "colour matrix");
    for (double v : colour.cameraToSrgb.val)
        if (!std::isfinite(v)) throw std::invalid_argument("colour matrix holds a non-finite value");
    if (std::abs(cv::determinant(colour.cameraToSrgb)) < 1e-9) throw std::invalid_argument("colour matrix is singular");
    colour.estimated = message.estimated();
    return colour;
}

v1::LensShadingTable lensShadingToMessage(const LensShading& shading) {
    v1::LensShadingTable message;
    message.set_image_width(static_cast<uint32_t>(shading.imageSize.width));
    message.set_image_height(static_cast<uint32_t>(shading.imageSize.height));
    message.set_grid_width(static_cast<uint32_t>(shading.grid().width));
    message.set_grid_height(static_cast<uint32_t>(shading.grid().height));
    google::protobuf::RepeatedField<float>* tables[3] = {message.mutable_red(), message.mutable_green(),
                                                         message.mutable_blue()};
    for (int c = 0; c < 3; ++c) {
        const cv::Mat gains = shading.gains[c].isContinuous() ? shading.gains[c] : shading.gains[c].clone();
        tables[c]->Add(gains.ptr<float>(), gains.ptr<float>() + gains.total());
    }
    return message;
}

std::optional<LensShading> lensShadingFromMessage(const v1::LensShadingTable& message) {
    if (message.ByteSizeLong() == 0) return std::nullopt;
    const uint32_t cols = message.grid_width(), rows = message.grid_height();
    if (cols < 2 || rows < 2 || cols > 1024 || rows > 1024)
        throw std::invalid_argument("a " + std::to_string(cols) + "x" + std::to_string(rows) +
                                    " grid (2x2 to 1024x1024 cells)");
    if (message.image_width() == 0 || message.image_height() == 0 || message.image_width() > 16384 ||
        message.image_height() > 16384)
        throw std::invalid_argument("an image size of " + std::to_string(message.image_width()) + "x" +
                                    std::to_string(message.image_height()));
    LensShading shading;
    shading.imageSize = {static_cast<int>(message.image_width()), static_cast<int>(message.image_height())};
    const google::protobuf::RepeatedField<float>* tables[3] = {&message.red(), &message.green(), &message.blue()};
    const char* names[3] = {"red", "green", "blue"};
    for (int c = 0; c < 3; ++c) {
        if (static_cast<uint32_t>(tables[c]->size()) != cols * rows)
            throw std::invalid_argument(std::to_string(tables[c]->size()) + " " + names[c] + " gains for " +
                                        std::to_string(cols) + "x" + std::to_string(rows) + " cells");
        shading.gains[c] = cv::Mat(static_cast<int>(rows), static_cast<int>(cols), CV_32FC1);
        std::copy(tables[c]->begin(), tables[c]->end(), shading.gains[c].ptr<float>());
    }
    validateLensShading(shading);
    return shading;
}

v1::SensorAreaInfo sensorAreaToMessage(const SensorArea& area) {
    v1::SensorAreaInfo message;
    message.set_active_width(static_cast<uint32_t>(area.activeArray.width));
    message.set_active_height(static_cast<uint32_t>(area.activeArray.height));
    message.set_crop_x(static_cast<uint32_t>(area.crop.x));
    message.set_crop_y(static_cast<uint32_t>(area.crop.y));
    message.set_crop_width(static_cast<uint32_t>(area.crop.width));
    message.set_crop_height(static_cast<uint32_t>(area.crop.height));
    return message;
}

std::optional<SensorArea> sensorAreaFromMessage(const v1::SensorAreaInfo& message, const cv::Size& frameSize) {
    if (message.ByteSizeLong() == 0) return std::nullopt;
    // Sizes beyond int are refused by validateSensorArea once clamped here.
    auto toInt = [](uint32_t v) { return static_cast<int>(std::min<uint32_t>(v, 1u << 20)); };
    SensorArea area{{toInt(message.active_width()), toInt(message.active_height())},
                    {toInt(message.crop_x()), toInt(message.crop_y()), toInt(message.crop_width()), toInt(message.crop_height())}};
    validateSensorArea(area, frameSize);
    return area;
}

v1::ColourTuningTable colourTuningToMessage(const ColourTuning& tuning) {
    v1::ColourTuningTable message;
    message.set_source(tuning.source);
    for (const WhitePoint& p : tuning.whitePoints) {
        message.add_white_point_kelvin(p.kelvin);
        message.add_white_point_red(p.redRatio);
        message.add_white_point_blue(p.blueRatio);
    }
    for (const ColourTemperatureMatrix& m : tuning.matrices) {
        message.add_matrix_kelvin(m.kelvin);
        for (double v : m.cameraToSrgb.val) message.add_camera_to_srgb(v);
    }
    message.set_transverse_positive(tuning.transversePositive);
    message.set_transverse_negative(tuning.transverseNegative);
    message.set_white_points_are_locus(tuning.whitePointsAreLocus);
    message.set_interpolate_in_mired(tuning.interpolateInMired);
    if (tuning.lensShading) {
        const TunedLensShading& shading = *tuning.lensShading;
        v1::TunedLensShadingTable& table = *message.mutable_lens_shading();
        table.set_grid_width(static_cast<uint32_t>(shading.grid.width));
        table.set_grid_height(static_cast<uint32_t>(shading.grid.height));
        table.mutable_luminance()->Add(shading.luminance.begin(), shading.luminance.end());
        table.set_luminance_strength(shading.luminanceStrength);
        for (const auto& [tables, out] : {std::pair{&shading.red, table.mutable_red()}, std::pair{&shading.blue, table.mutable_blue()}})
            for (const TunedLensShading::ColourTable& t : *tables) {
                v1::ShadingAtLight& light = *out->Add();
                light.set_kelvin(t.kelvin);
                light.mutable_gains()->Add(t.gains.begin(), t.gains.end());
            }
    }
    return message;
}

std::optional<ColourTuning> colourTuningFromMessage(const v1::ColourTuningTable& message) {
    if (message.ByteSizeLong() == 0) return std::nullopt;
    const int points = message.white_point_kelvin_size(), matrices = message.matrix_kelvin_size();
    if (message.white_point_red_size() != points || message.white_point_blue_size() != points)
        throw std::invalid_argument(std::to_string(points) + " white-point temperatures with " +
                                    std::to_string(message.white_point_red_size()) + " red and " +
                                    std::to_string(message.white_point_blue_size()) + " blue ratios");
    if (message.camera_to_srgb_size() != 9 * matrices)
        throw std::invalid_argument(std::to_string(message.camera_to_srgb_size()) + " matrix values for " +
                                    std::to_string(matrices) + " 3x3 matrices");
    ColourTuning tuning;
    tuning.source = message.source();
    for (int i = 0; i < points; ++i)
        tuning.whitePoints.push_back({message.white_point_kelvin(i), message.white_point_red(i), message.white_point_blue(i)});
    for (int i = 0; i < matrices; ++i) {
        ColourTemperatureMatrix m;
        m.kelvin = message.matrix_kelvin(i);
        for (int k = 0; k < 9; ++k) m.cameraToSrgb.val[k] = message.camera_to_srgb(9 * i + k);
        tuning.matrices.push_back(m);
    }
    tuning.transversePositive = message.transverse_positive();
    tuning.transverseNegative = message.transverse_negative();
    tuning.whitePointsAreLocus = message.white_points_are_locus();
    tuning.interpolateInMired = message.interpolate_in_mired();
    if (message.has_lens_shading()) {
        const v1::TunedLensShadingTable& table = message.lens_shading();
        TunedLensShading shading;
        // Sizes beyond int are refused by the validation once clamped here.
        shading.grid = {static_cast<int>(std::min<uint32_t>(table.grid_width(), 1u << 20)),
                        static_cast<int>(std::min<uint32_t>(table.grid_height(), 1u << 20))};
        shading.luminance.assign(table.luminance().begin(), table.luminance().end());
        shading.luminanceStrength = table.luminance_strength();
        for (const auto& [in, tables] : {std::pair{&table.red(), &shading.red}, std::pair{&table.blue(), &shading.blue}})
            for (const v1::ShadingAtLight& light : *in)
                tables->push_back({light.kelvin(), std::vector<float>(light.gains().begin(), light.gains().end())});
        tuning.lensShading = std::move(shading);
    }
    try {
        validateColourTuning(tuning);
    } catch (const TuningError& e) {
        throw std::invalid_argument(e.what());
    }
    return tuning;
}

SensorInfo sensorInfoFromHeader(const v1::RecordingHeader& header, const std::string& file) {
    const auto order = BayerFormat::orderFromString(header.cfa());
    if (!order) throw RecordingError(file + ": unknown CFA order '" + header.cfa() + "' (expected RGGB, BGGR, GRBG or GBRG)");
    if (header.packing() != "none" && !header.packing().empty())
        throw RecordingError(file + ": unsupported sample packing '" + header.packing() + "'");
    SensorInfo sensor;
    sensor.format = BayerFormat(*order, header.bit_depth());
    if (!sensor.format.isValid())
        throw RecordingError(file + ": unsupported bit depth " + std::to_string(header.bit_depth()));
    if (header.width() == 0 || header.height() == 0 || header.width() % 2 || header.height() % 2 ||
        header.width() > 16384 || header.height() > 16384)
        throw RecordingError(file + ": bad sensor size " + std::to_string(header.width()) + "x" +
                             std::to_string(header.height()) + " (must be even, 2..16384)");
    if (header.white_level() <= header.black_level() || header.white_level() >= (1u << header.bit_depth()))
        throw RecordingError(file + ": bad levels black " + std::to_string(header.black_level()) + " white " +
                             std::to_string(header.white_level()) + " for " + std::to_string(header.bit_depth()) +
                             "-bit samples");
    sensor.width = header.width();
    sensor.height = header.height();
    sensor.blackLevel = header.black_level();
    sensor.whiteLevel = header.white_level();
    sensor.noise = noiseFromMessage(header.noise(), file);
    if (header.has_secondary_noise()) sensor.secondaryNoise = noiseFromMessage(header.secondary_noise(), file + ": secondary");
    sensor.maxDisparity = header.calibration().max_disparity();
    if (!std::isfinite(sensor.maxDisparity) || sensor.maxDisparity < 0 || sensor.maxDisparity > 1024)
        throw RecordingError(file + ": disparity hint " + std::to_string(sensor.maxDisparity) +
                             " px is outside 0..1024 (the matcher's largest range)");
    try {
        sensor.colour = colourFromMessage(header.colour());
    } catch (const std::invalid_argument& e) {
        throw RecordingError(file + ": colour: " + e.what());
    }
    try {
        sensor.colourTuning = colourTuningFromMessage(header.colour_tuning());
    } catch (const std::invalid_argument& e) {
        throw RecordingError(file + ": colour tuning: " + e.what());
    }
    if (sensor.colourTuning && !sensor.colour)
        throw RecordingError(file + ": colour tuning: given for sRGB mosaics, which have no sensor colour");
    try {
        sensor.lensShading = lensShadingFromMessage(header.primary_lens_shading());
        sensor.secondaryLensShading = lensShadingFromMessage(header.secondary_lens_shading());
    } catch (const std::invalid_argument& e) {
        throw RecordingError(file + ": lens shading: " + e.what());
    }
    for (const auto* shading : {&sensor.lensShading, &sensor.secondaryLensShading})
        if (*shading && (*shading)->imageSize != cv::Size(static_cast<int>(sensor.width), static_cast<int>(sensor.height)))
            throw RecordingError(file + ": lens shading describes " + std::to_string((*shading)->imageSize.width) + "x" +
                                 std::to_string((*shading)->imageSize.height) + ", the frames are " +
                                 std::to_string(sensor.width) + "x" + std::to_string(sensor.height));
    try {
        sensor.sensorArea = sensorAreaFromMessage(header.primary_sensor_area(),
                                                  {static_cast<int>(sensor.width), static_cast<int>(sensor.height)});
    } catch (const std::invalid_argument& e) {
        throw RecordingError(file + ": " + e.what());
    }
    if (header.calibration().has_rig()) {
        try {
            sensor.rig = rigFromMessage(header.calibration().rig());
        } catch (const std::invalid_argument& e) {
            throw RecordingError(file + ": calibration: " + e.what());
        }
        if (sensor.rig->imageSize != cv::Size(static_cast<int>(sensor.width), static_cast<int>(sensor.height)))
            throw RecordingError(file + ": calibration describes " + std::to_string(sensor.rig->imageSize.width) + "x" +
                                 std::to_string(sensor.rig->imageSize.height) + ", the frames are " +
                                 std::to_string(sensor.width) + "x" + std::to_string(sensor.height));
    }
    return sensor;
}

std::string encodeFileHeader(const v1::RecordingHeader& header) {
    const std::string body = header.SerializeAsString();
    std::string out(kFileMagic, sizeof kFileMagic);
    putU32(out, static_cast<uint32_t>(body.size()));
    putU32(out, crc32Of(body.data(), body.size()));
    return out + body;
}

std::string encodeRecord(const v1::RawPairRecord& record) {
    const std::string payload = record.SerializeAsString();
    std::string out(kRecordMagic, sizeof kRecordMagic);
    putU32(out, static_cast<uint32_t>(payload.size()));
    putU32(out, crc32Of(payload.data(), payload.size()));
    putU32(out, crc32Of(out.data(), 12));
    return out + payload;
}

RecordingWriter::RecordingWriter(const fs::path& path, const v1::RecordingHeader& header)
    : path_(path), sensor_(sensorInfoFromHeader(header, path.string())) {
    fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd_ < 0) throw RecordingError("cannot create recording " + path.string() + ": " + std::strerror(errno));
    writeAll(encodeFileHeader(header), "cannot write the header of recording ");
}

RecordingWriter::~RecordingWriter() {
    if (fd_ >= 0) ::close(fd_);
}

void RecordingWriter::writeAll(const std::string& bytes, const std::string& what) {
    std::size_t done = 0;
    while (done < bytes.size()) {
        const ssize_t written = ::write(fd_, bytes.data() + done, bytes.size() - done);
        if (written < 0 && errno == EINTR) continue;
        if (written <= 0) {
            const int error = written < 0 ? errno : ENOSPC;
            // Cut the partial record off so the file ends on a whole record where possible.
            if (::ftruncate(fd_, static_cast<off_t>(bytes_)) == 0) ::lseek(fd_, static_cast<off_t>(bytes_), SEEK_SET);
            throw RecordingError(what + path_.string() + ": " + std::strerror(error));
        }
        done += static_cast<std::size_t>(written);
    }
    bytes_ += bytes.size();
}

void RecordingWriter::append(const v1::RawPairRecord& record) {
    const std::string why = checkRecordContent(record, sensor_);
    if (!why.empty()) throw RecordingError(path_.string() + ": refusing record " + std::to_string(records_) + ": " + why);
    writeAll(encodeRecord(record), "cannot append to recording ");
    ++records_;
}

RecordingReader::RecordingReader(const fs::path& path) : path_(path) {
    std::error_code ec;
    if (!fs::exists(path, ec)) throw RecordingError("recording not found: " + path.string());
    if (fs::is_directory(path, ec)) throw RecordingError("recording is a folder, not a file: " + path.string());
    in_.open(path, std::ios::binary);
    if (!in_) throw RecordingError("cannot open recording " + path.string() + ": " + std::strerror(errno));
    fileSize_ = fs::file_size(path, ec);

    const std::string prefix = readBytes(0, std::min<uint64_t>(kFilePrefix, fileSize_));
    if (prefix.size() < sizeof kFileMagic || std::memcmp(prefix.data(), kFileMagic, sizeof kFileMagic) != 0)
        throw RecordingError(path.string() + ": not a stereoisp recording (bad magic)");
    if (prefix.size() < kFilePrefix) throw RecordingError(path.string() + ": file header is truncated");
    const uint32_t headerSize = getU32(prefix.data() + 8);
    if (headerSize > kMaxHeaderSize || kFilePrefix + headerSize > fileSize_)
        throw RecordingError(path.string() + ": file header is truncated or its size field is corrupt");
    const std::string body = readBytes(kFilePrefix, headerSize);
    if (crc32Of(body.data(), body.size()) != getU32(prefix.data() + 12))
        throw RecordingError(path.string() + ": file header is corrupt (checksum mismatch)");
    if (!header_.ParseFromString(body)) throw RecordingError(path.string() + ": file header cannot be decoded");
    sensor_ = sensorInfoFromHeader(header_, path.string());
    scan(kFilePrefix + headerSize);
}

std::string RecordingReader::readBytes(uint64_t offset, std::size_t size) {
    std::string bytes(size, '\0');
    in_.clear();
    in_.seekg(static_cast<std::streamoff>(offset));
    in_.read(bytes.data(), static_cast<std::streamsize>(size));
    bytes.resize(static_cast<std::size_t>(std::max<std::streamsize>(in_.gcount(), 0)));
    return bytes;
}

bool RecordingReader::parseRecordAt(uint64_t offset, std::string& payload, uint32_t& size, std::string& why) {
    const std::string prefix = readBytes(offset, kRecordPrefix);
    if (prefix.size() < kRecordPrefix) {
        why = "torn tail: " + std::to_string(prefix.size()) + " bytes of a record header";
        return false;
    }
    if (std::memcmp(prefix.data(), kRecordMagic, 4) != 0 || crc32Of(prefix.data(), 12) != getU32(prefix.data() + 12)) {
        why = "corrupt record header";
        return false;
    }
    size = getU32(prefix.data() + 4);
    if (size > kMaxPayloadSize) {
        why = "corrupt record header";
        return false;
    }
    // Never allocate what the file cannot hold: a size field that points past the end is a
    // cut-off last record, or a corrupt header with intact records after it (scan decides).
    const uint64_t present = fileSize_ - std::min(fileSize_, offset + kRecordPrefix);
    if (size > present) {
        why = "record cut off, " + std::to_string(present) + " of " + std::to_string(size) + " payload bytes present";
        return false;
    }
    payload = readBytes(offset + kRecordPrefix, size);
    if (crc32Of(payload.data(), payload.size()) != getU32(prefix.data() + 8)) {
        why = "record checksum mismatch (corrupt data)";
        return false;
    }
    return true;
}

void RecordingReader::scan(uint64_t start) {
    uint64_t pos = start;
    std::string payload;
    while (pos < fileSize_) {
        uint32_t size = 0;
        std::string why;
        if (parseRecordAt(pos, payload, size, why)) {
            v1::RawPairRecord record;
            if (!record.ParseFromString(payload)) why = "record cannot be decoded";
            else why = checkRecordContent(record, sensor_);
            if (why.empty()) {
                records_.push_back({pos + kRecordPrefix, size, crc32Of(payload.data(), payload.size()),
                                    record.primary_time().monotonic_ns()});
                pos += kRecordPrefix + size;
                continue;
            }
            // The frame is intact but unusable: skip exactly this record.
            damage_.push_back({pos, kRecordPrefix + size, "record " + std::to_string(records_.size()) + ": " + why});
            pos += kRecordPrefix + size;
            continue;
        }
        if (why.rfind("torn tail", 0) == 0) {
            damage_.push_back({pos, fileSize_ - pos, why});
            return;
        }
        const bool cutOff = why.rfind("record cut off", 0) == 0;
        // Resynchronise on the next record whose header checks out.
        uint64_t next = pos + 1;
        const std::size_t chunk = 1 << 16;
        bool found = false;
        while (next + kRecordPrefix <= fileSize_ && !found) {
            const std::string window = readBytes(next, chunk + 3);
            for (std::size_t i = 0; i + 4 <= window.size(); ++i) {
                if (std::memcmp(window.data() + i, kRecordMagic, 4) != 0) continue;
                const std::string prefix = readBytes(next + i, kRecordPrefix);
                if (prefix.size() == kRecordPrefix && crc32Of(prefix.data(), 12) == getU32(prefix.data() + 12)) {
                    next += i;
                    found = true;
                    break;
                }
            }
            if (!found) next += chunk;
        }
        if (!found) next = fileSize_;
        if (!found && cutOff) {  // nothing after it: the writer was stopped mid-record
            damage_.push_back({pos, fileSize_ - pos, "torn tail: " + why});
            return;
        }
        damage_.push_back({pos, next - pos, "after record " + std::to_string(records_.size()) + ": " + why});
        pos = next;
    }
}

v1::RawPairRecord RecordingReader::readRecord(std::size_t i) {
    if (i >= records_.size()) throw std::out_of_range("record index out of range");
    const std::string payload = readBytes(records_[i].offset, records_[i].size);
    v1::RawPairRecord record;
    if (payload.size() != records_[i].size || crc32Of(payload.data(), payload.size()) != records_[i].crc ||
        !record.ParseFromString(payload))
        throw RecordingError(path_.string() + ": record " + std::to_string(i) + " changed on disk while reading");
    return record;
}

RawPair RecordingReader::read(std::size_t i) {
    const v1::RawPairRecord record = readRecord(i);
    RawPair pair;
    pair.sequence = record.index();
    pair.scene = record.scene();
    auto unpack = [&](const std::string& bytes) {
        return unpackSamples(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(), sensor_.width,
                             sensor_.height, sensor_.format);
    };
    pair.primary.samples = unpack(record.primary());
    pair.secondary.samples = unpack(record.secondary());
    pair.primary.captured = {record.primary_time().monotonic_ns(), record.primary_time().wall_ns()};
    pair.secondary.captured = {record.secondary_time().monotonic_ns(), record.secondary_time().wall_ns()};
    auto meta = [](const v1::FrameMeta& in, RawFrame& frame) {
        frame.sensorSequence = in.sensor_sequence();
        frame.controls = {in.exposure_us(), in.analogue_gain()};
    };
    meta(record.primary_meta(), pair.primary);
    meta(record.secondary_meta(), pair.secondary);
    const std::string where = path_.string() + ": record " + std::to_string(i);
    if (record.has_noise()) pair.noise = noiseFromMessage(record.noise(), where);
    if (record.has_secondary_noise()) pair.secondaryNoise = noiseFromMessage(record.secondary_noise(), where + ": secondary");
    if (record.has_truth() && !record.truth().primary_rgb().data().empty()) {
        // A damaged reference costs the scoring, never the pair.
        try {
            PairTruth truth;
            truth.primaryRgb = decodeImage(record.truth().primary_rgb());
            if (!record.truth().disparity().data().empty()) truth.disparity = decodeImage(record.truth().disparity());
            pair.truth = std::move(truth);
        } catch (const std::invalid_argument& e) {
            ++truthDropped_;
        }
    }
    return pair;
}

std::string RecordingReader::damageSummary() const {
    std::string text;
    for (const auto& damage : damage_)
        text += path_.string() + ": at byte " + std::to_string(damage.offset) + " (" + std::to_string(damage.length) +
                " bytes): " + damage.what + "\n";
    return text;
}

}  // namespace stereoisp
