#include "replay/raw_still.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <type_traits>
#include <fstream>
#include <memory>

#include <libraw/libraw.h>

#include "common/isolated_call.h"
#include "replay/dng_tags.h"

namespace stereoisp {
namespace {

// A RawStill as bytes, from the decoding child to the caller: the tag 'S', fixed fields, then
// the camera name and the samples, each after its length. Both ends are this program. (The
// child's other answer is 'D' and why the bytes are damaged.)
constexpr char kStillTag = 'S', kDamagedTag = 'D';

class Encoder {
public:
    explicit Encoder(char tag) : bytes_(1, tag) {}
    template <typename T>
    void put(const T& value) {
        static_assert(std::is_trivially_copyable_v<T>);
        bytes_.append(reinterpret_cast<const char*>(&value), sizeof value);
    }
    void putBytes(const void* data, std::size_t size) {
        put(static_cast<uint64_t>(size));
        bytes_.append(static_cast<const char*>(data), size);
    }
    std::string take() { return std::move(bytes_); }

private:
    std::string bytes_;
};

class Decoder {
public:
    Decoder(const std::string& bytes, const std::string& name) : bytes_(bytes), name_(name) {}
    template <typename T>
    T get() {
        T value;
        std::memcpy(&value, take(sizeof value), sizeof value);
        return value;
    }
    const char* getBytes(std::size_t& size) {
        size = static_cast<std::size_t>(get<uint64_t>());
        return take(size);
    }
    void expectEnd() const {
        if (at_ != bytes_.size()) fail();
    }
    [[noreturn]] void fail() const { throw RawStillError(name_ + ": the decoding process returned a damaged result"); }

private:
    const char* take(std::size_t size) {
        if (size > bytes_.size() - at_) fail();
        const char* p = bytes_.data() + at_;
        at_ += size;
        return p;
    }
    const std::string& bytes_;
    const std::string& name_;
    std::size_t at_ = 0;
};

std::string encode(const RawStill& still) {
    Encoder out(kStillTag);
    out.put(still.width);
    out.put(still.height);
    out.put(still.format.order());
    out.put(still.format.bitDepth());
    out.put(still.blackLevel);
    out.put(still.whiteLevel);
    out.put(still.colour.whiteBalance);
    out.put(still.colour.cameraToSrgb);
    out.put(still.hasColourMatrix);
    out.put(still.exposureUs);
    out.put(still.iso);
    out.putBytes(still.camera.data(), still.camera.size());
    out.putBytes(still.samples.data(), still.samples.size() * sizeof(uint16_t));
    out.put(still.calibrations.size());
    for (const IlluminantCalibration& c : still.calibrations) {
        out.put(c.kelvin);
        out.put(c.x);
        out.put(c.y);
        out.put(c.xyzToCamera);
        out.put(c.cameraCalibration);
        out.put(c.forwardMatrix.has_value());
        if (c.forwardMatrix) out.put(*c.forwardMatrix);
    }
    out.putBytes(still.calibrationNote.data(), still.calibrationNote.size());
    out.put(still.gainMaps);
    out.putBytes(still.lensShadingNote.data(), still.lensShadingNote.size());
    out.put(still.lensShading.has_value());
    if (still.lensShading) {
        out.put(still.lensShading->grid().width);
        out.put(still.lensShading->grid().height);
        for (const cv::Mat& gains : still.lensShading->gains) out.putBytes(gains.ptr<float>(), gains.total() * sizeof(float));
    }
    out.put(still.noiseProfile.has_value());
    if (still.noiseProfile) {
        out.put(still.noiseProfile->a);
        out.put(still.noiseProfile->b);
    }
    out.putBytes(still.noiseNote.data(), still.noiseNote.size());
    return out.take();
}

RawStill decode(const std::string& bytes, const std::string& name) {
    Decoder in(bytes, name);
    if (in.get<char>() != kStillTag) in.fail();
    RawStill still;
    still.width = in.get<unsigned>();
    still.height = in.get<unsigned>();
    const auto order = in.get<BayerFormat::Order>();
    const auto bits = in.get<unsigned>();
    still.format = BayerFormat(order, bits);
    still.blackLevel = in.get<unsigned>();
    still.whiteLevel = in.get<unsigned>();
    still.colour.whiteBalance = in.get<std::array<double, 3>>();
    still.colour.cameraToSrgb = in.get<cv::Matx33d>();
    still.hasColourMatrix = in.get<bool>();
    still.exposureUs = in.get<double>();
    still.iso = in.get<double>();
    std::size_t size = 0;
    const char* camera = in.getBytes(size);
    still.camera.assign(camera, size);
    const char* samples = in.getBytes(size);
    if (size != static_cast<std::size_t>(still.width) * still.height * sizeof(uint16_t)) in.fail();
    still.samples.resize(size / sizeof(uint16_t));
    std::memcpy(still.samples.data(), samples, size);
    const auto calibrations = in.get<std::size_t>();
    if (calibrations > 2) in.fail();
    for (std::size_t i = 0; i < calibrations; ++i) {
        IlluminantCalibration c;
        c.kelvin = in.get<double>();
        c.x = in.get<double>();
        c.y = in.get<double>();
        c.xyzToCamera = in.get<cv::Matx33d>();
        c.cameraCalibration = in.get<cv::Matx33d>();
        if (in.get<bool>()) c.forwardMatrix = in.get<cv::Matx33d>();
        still.calibrations.push_back(c);
    }
    const char* calibrationNote = in.getBytes(size);
    still.calibrationNote.assign(calibrationNote, size);
    still.gainMaps = in.get<int>();
    const char* note = in.getBytes(size);
    still.lensShadingNote.assign(note, size);
    if (in.get<bool>()) {
        LensShading shading;
        shading.imageSize = {static_cast<int>(still.width), static_cast<int>(still.height)};
        const int cols = in.get<int>(), rows = in.get<int>();
        if (cols < 2 || rows < 2 || cols > 4096 || rows > 4096) in.fail();
        for (cv::Mat& gains : shading.gains) {
            const char* values = in.getBytes(size);
            if (size != static_cast<std::size_t>(cols) * rows * sizeof(float)) in.fail();
            gains = cv::Mat(rows, cols, CV_32FC1);
            std::memcpy(gains.ptr<float>(), values, size);
        }
        still.lensShading = std::move(shading);
    }
    if (in.get<bool>()) {
        NoiseParams noise;
        noise.a = in.get<double>();
        noise.b = in.get<double>();
        still.noiseProfile = noise;
    }
    const char* noiseNote = in.getBytes(size);
    still.noiseNote.assign(noiseNote, size);
    in.expectEnd();
    return still;
}

std::string trimmed(const char* text) {
    std::string s(text);
    while (!s.empty() && s.back() == ' ') s.pop_back();
    return s;
}

}  // namespace

RawStill readRawStill(const std::filesystem::path& file) {
    const std::string name = file.string();
    std::error_code ec;
    if (!std::filesystem::is_regular_file(file, ec)) throw RawStillError(name + ": not found or not a regular file");
    const auto size = std::filesystem::file_size(file, ec);
    if (ec) throw RawStillError(name + ": cannot be read (" + ec.message() + ")");
    if (size > kMaxRawFileBytes)
        throw RawStillError(name + ": " + std::to_string(size >> 20) + " MiB is larger than any raw still (limit " +
                            std::to_string(kMaxRawFileBytes >> 20) + " MiB)");
    std::vector<char> bytes(static_cast<std::size_t>(size));
    std::ifstream in(file, std::ios::binary);
    if (!in.read(bytes.data(), static_cast<std::streamsize>(bytes.size())))
        throw RawStillError(name + ": cannot be read");
    return readRawStill(bytes.data(), bytes.size(), name);
}

RawStill readRawStill(const void* bytes, std::size_t size, const std::string& name) {
    // A DamagedRawStill in the child comes back tagged, so that it stays one; any other refusal
    // comes back as IsolatedCallError::Kind::Refused.
    auto decodeTagged = [&]() -> std::string {
        try {
            return encode(decodeRawStillInProcess(bytes, size, name));
        } catch (const DamagedRawStill& e) {
            return kDamagedTag + std::string(e.what());
        }
    };
    try {
        const std::string answer = runIsolated(decodeTagged, kRawDecodeLimit);
        if (!answer.empty() && answer[0] == kDamagedTag) throw DamagedRawStill(answer.substr(1));
        return decode(answer, name);
    } catch (const IsolatedCallError& e) {
        if (e.kind() == IsolatedCallError::Kind::Refused) throw RawStillError(e.what());
        if (e.kind() == IsolatedCallError::Kind::Failed) throw RawStillError(name + ": cannot be decoded here: " + e.what());
        throw DamagedRawStill(name + ": LibRaw " + e.what() + " while decoding it (a damaged file, or one that trips a "
                            "defect of this LibRaw)");
    }
}

RawStill decodeRawStillInProcess(const void* bytes, std::size_t size, const std::string& name) {
    auto fail = [&](const std::string& why) { return RawStillError(name + ": " + why); };
    // LibRaw's object is large (hundreds of KiB): on the heap, owned here.
    auto raw = std::make_unique<LibRaw>();
    raw->imgdata.params.max_raw_memory_mb = kMaxRawMemoryMb;
    // LibRaw reads from the buffer without writing to it.
    if (const int rc = raw->open_buffer(const_cast<void*>(bytes), size); rc != LIBRAW_SUCCESS)
        throw DamagedRawStill(name + ": cannot be read as a raw image (" + libraw_strerror(rc) + ")");
    // The header's size is believed only as far as the file could hold it: LibRaw allocates
    // the raw image by it before decoding a byte (a damaged header: gigabytes for a few bytes).
    const uint64_t rawSamples = uint64_t{raw->imgdata.sizes.raw_width} * raw->imgdata.sizes.raw_height;
    if (rawSamples > kMaxSamplesPerFileByte * size)
        throw DamagedRawStill(name + ": its header claims " + std::to_string(raw->imgdata.sizes.raw_width) + "x" +
                   std::to_string(raw->imgdata.sizes.raw_height) + " samples, more than " + std::to_string(size) +
                   " bytes can hold (truncated or damaged)");
    if (const int rc = raw->unpack(); rc != LIBRAW_SUCCESS)
        throw DamagedRawStill(name + ": raw data cannot be decoded (" + libraw_strerror(rc) + ")");
    const auto& d = raw->imgdata;
    if (!d.rawdata.raw_image || d.idata.filters == 0)
        throw fail("holds no Bayer mosaic (a demosaicked, linear or multi-channel image)");
    if (d.idata.filters < 1000) throw fail("has a non-Bayer colour filter array (e.g. X-Trans); only 2x2 Bayer is supported");
    if (d.idata.colors != 3) throw fail("is not an RGB sensor (" + std::to_string(d.idata.colors) + " colours)");

    RawStill still;
    still.width = d.sizes.width & ~1u;
    still.height = d.sizes.height & ~1u;
    if (still.width < 16 || still.height < 16 || d.sizes.left_margin + still.width > d.sizes.raw_width ||
        d.sizes.top_margin + still.height > d.sizes.raw_height)
        throw fail("has an unusable image area (" + std::to_string(d.sizes.width) + "x" + std::to_string(d.sizes.height) + ")");
    // Colour of each 2x2 position: LibRaw numbers R 0, G 1, B 2, second G 3.
    int colours[2][2];
    for (int y = 0; y < 2; ++y)
        for (int x = 0; x < 2; ++x) {
            const int c = raw->COLOR(y, x);
            colours[y][x] = c == 3 ? 1 : c;
        }
    using Order = BayerFormat::Order;
    std::optional<Order> order;
    const int r = colours[0][0] * 1000 + colours[0][1] * 100 + colours[1][0] * 10 + colours[1][1];
    if (r == 112) order = Order::RGGB;
    else if (r == 2110) order = Order::BGGR;
    else if (r == 1021) order = Order::GRBG;
    else if (r == 1201) order = Order::GBRG;
    if (!order) throw fail("has a CFA pattern that is not one of RGGB, BGGR, GRBG, GBRG");

    const unsigned white = static_cast<unsigned>(d.color.maximum);
    if (white == 0 || white > 65535) throw fail("has no usable white level");
    int bits = 8;
    while (bits < 16 && (1u << bits) - 1 < white) ++bits;
    still.format = BayerFormat(*order, bits);
    still.whiteLevel = white;

    // Black per sample: the common level, per colour, and a repeating pattern (DNG BlackLevel
    // with BlackLevelRepeatDim).
    const unsigned* cblack = d.color.cblack;
    const unsigned patternH = cblack[4], patternW = cblack[5];
    auto blackAt = [&](unsigned y, unsigned x) {
        unsigned b = d.color.black + cblack[raw->COLOR(static_cast<int>(y), static_cast<int>(x))];
        if (patternH > 0 && patternW > 0 && patternH * patternW <= 4096)
            b += cblack[6 + (y % patternH) * patternW + x % patternW];
        return b;
    };
    unsigned lowest = 65535;
    for (unsigned y = 0; y < std::min(still.height, 64u); ++y)
        for (unsigned x = 0; x < std::min(still.width, 64u); ++x) lowest = std::min(lowest, blackAt(y, x));
    if (lowest >= white) throw fail("has a black level (" + std::to_string(lowest) + ") at or above its white level");
    still.blackLevel = lowest;
    still.samples.resize(static_cast<std::size_t>(still.width) * still.height);
    const std::size_t pitch = d.sizes.raw_pitch / 2;
    for (unsigned y = 0; y < still.height; ++y) {
        const uint16_t* row = d.rawdata.raw_image + (y + d.sizes.top_margin) * pitch + d.sizes.left_margin;
        uint16_t* out = still.samples.data() + static_cast<std::size_t>(y) * still.width;
        for (unsigned x = 0; x < still.width; ++x) {
            const unsigned excess = blackAt(y, x) - lowest;
            out[x] = static_cast<uint16_t>(std::min<unsigned>(white, row[x] > excess ? row[x] - excess : 0));
        }
    }

    // As-shot white balance: LibRaw's camera multipliers (from AsShotNeutral in a DNG).
    const float* mul = d.color.cam_mul;
    if (mul[0] > 0 && mul[1] > 0 && mul[2] > 0 && std::isfinite(mul[0]) && std::isfinite(mul[2]))
        still.colour.whiteBalance = {mul[0] / mul[1], 1.0, mul[2] / mul[1]};
    // rgb_cam: white-balanced camera RGB -> linear sRGB, rows summing to 1 (from the file's
    // colour matrices); LibRaw leaves the identity where the file has none.
    cv::Matx33d matrix;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) matrix(i, j) = d.color.rgb_cam[i][j];
    still.hasColourMatrix = cv::norm(matrix - cv::Matx33d::eye()) > 1e-6;
    if (std::abs(cv::determinant(matrix)) < 1e-6) throw fail("has a singular colour matrix");
    still.colour.cameraToSrgb = matrix;
    // The calibrations behind rgb_cam (LibRaw uses one of them): each with its light, so the
    // matrix can follow the scene's.
    // LibRaw 0.20 fills the values but not parsedfields: a matrix of zeros is an absent one.
    // AnalogBalance: gains the camera applied before digitising, part of XYZ -> camera as
    // CameraCalibration is (DNG: XYZ -> camera = AnalogBalance x CameraCalibration x ColorMatrix).
    cv::Matx33d analogBalance = cv::Matx33d::eye();
    const float* balance = d.color.dng_levels.analogbalance;
    if (balance[0] > 0 && balance[1] > 0 && balance[2] > 0 && std::isfinite(balance[0]) && std::isfinite(balance[1]) &&
        std::isfinite(balance[2]))
        analogBalance = cv::Matx33d::diag({balance[0], balance[1], balance[2]});
    for (int i = 0; i < 2; ++i) {
        const libraw_dng_color_t& dng = d.color.dng_color[i];
        cv::Matx33d colorMatrix, calibration, forward;
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) {
                colorMatrix(r, c) = dng.colormatrix[r][c];
                calibration(r, c) = dng.calibration[r][c];
                forward(r, c) = dng.forwardmatrix[r][c];  // XYZ row, camera column, as the tag stores it
            }
        if (cv::norm(colorMatrix) == 0) continue;
        std::optional<IlluminantCalibration> light = exifLightSource(dng.illuminant);
        if (!light) {
            still.calibrationNote = "ColorMatrix" + std::to_string(i + 1) + " left out: its CalibrationIlluminant" +
                                    std::to_string(i + 1) + " (" + std::to_string(dng.illuminant) +
                                    ") is not a defined light";
            continue;
        }
        // CameraCalibration (a per-unit correction of the model's matrix), where the file has one.
        const bool calibrated = std::abs(cv::determinant(calibration)) > 1e-9;
        light->cameraCalibration = analogBalance * (calibrated ? calibration : cv::Matx33d::eye());
        light->xyzToCamera = light->cameraCalibration * colorMatrix;
        if (cv::norm(forward) != 0) light->forwardMatrix = forward;
        still.calibrations.push_back(*light);
    }
    still.camera = trimmed(d.idata.make) + " " + trimmed(d.idata.model);
    still.exposureUs = d.other.shutter > 0 ? d.other.shutter * 1e6 : 0;
    still.iso = d.other.iso_speed;
    const DngGainMaps maps = readDngGainMaps(bytes, size, {static_cast<int>(still.width), static_cast<int>(still.height)},
                                             still.format);
    still.lensShading = maps.shading;
    still.gainMaps = maps.maps;
    still.lensShadingNote = maps.note;
    const DngNoiseProfile profile = readDngNoiseProfile(bytes, size);
    still.noiseProfile = profile.noise;
    still.noiseNote = profile.note;
    return still;
}

}  // namespace stereoisp
