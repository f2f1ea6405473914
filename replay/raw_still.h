#pragma once
// Raw stills from cameras and phones (DNG / TIFF-EP and the raw formats LibRaw reads), as
// the samples and metadata a recording holds: the visible Bayer area, its CFA order, black
// and white levels, as-shot white balance and the colour matrix to sRGB.

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "isp/bayer_format.h"
#include "isp/colour.h"
#include "isp/colour_tuning.h"
#include "isp/lens_shading.h"
#include "isp/noise.h"

namespace stereoisp {

// The file cannot be used; the message names it and the reason (not a raw file, not a
// Bayer sensor, no white level, ...).
class RawStillError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};
// The file's bytes cannot be decoded: damaged, truncated, or tripping a LibRaw defect (exit
// status 1, as a damaged recording; the other RawStillErrors are usage, 2).
class DamagedRawStill : public RawStillError {
public:
    using RawStillError::RawStillError;
};

struct RawStill {
    unsigned width = 0, height = 0;  // visible area, even
    BayerFormat format;              // CFA order of the visible area; bits from the white level
    std::vector<uint16_t> samples;   // width * height; one black level for every CFA colour
    unsigned blackLevel = 0;
    unsigned whiteLevel = 0;
    // As shot: white balance gains (green 1) and white-balanced camera RGB -> linear sRGB.
    // hasColourMatrix is false when the file has none (identity then, and the import says so).
    ColourMetadata colour;
    bool hasColourMatrix = false;
    // A DNG's colour calibrations (ColorMatrix1 / 2 under CalibrationIlluminant1 / 2, with
    // CameraCalibration applied, and ForwardMatrix1 / 2 where given), those whose light is a defined one; two make a tuning that
    // follows the light (isp/colour_tuning.h tuningFromCalibrations). calibrationNote says
    // why a matrix the file has was left out.
    std::vector<IlluminantCalibration> calibrations;
    std::string calibrationNote;
    // A DNG's GainMaps (lens shading) as a table of the visible area; gainMaps counts them, and
    // lensShadingNote says why maps that were there gave no table.
    std::optional<LensShading> lensShading;
    int gainMaps = 0;
    std::string lensShadingNote;
    // A DNG's NoiseProfile (replay/dng_tags.h), the noise of this shot's gain; noiseNote says why
    // one the file had was left out.
    std::optional<NoiseParams> noiseProfile;
    std::string noiseNote;
    std::string camera;              // make and model
    double exposureUs = 0;           // 0 when unknown
    double iso = 0;
};

// Reads one raw still. Per-CFA-colour black levels are brought to the lowest of them (the
// samples of the others are lowered by the difference), so one black level holds.
// LibRaw decodes in a child process (common/isolated_call.h): Debian's LibRaw 0.20.2 aborts on
// some damaged files (fuzz/known-crashes/dng/), and such a file must cost an error naming it,
// not the caller. A decode taking longer than kRawDecodeLimit is killed and named too.
RawStill readRawStill(const std::filesystem::path& file);
// The same from bytes in memory (`name` for the messages); the file variant reads the file
// and calls this one.
RawStill readRawStill(const void* bytes, std::size_t size, const std::string& name);
// LibRaw in this process, unprotected: for the fuzz target (coverage is counted in this
// process) and for callers already isolated. A LibRaw defect can end the process.
RawStill decodeRawStillInProcess(const void* bytes, std::size_t size, const std::string& name);

// Limits on what a raw still may claim: the file size, LibRaw's working memory, and the
// samples a header may announce per byte of file (lossless raw compression reaches ~3:1 on
// 16-bit samples; 16 leaves room for any real file and refuses a header that lies).
constexpr uint64_t kMaxRawFileBytes = uint64_t{1} << 30;
constexpr unsigned kMaxRawMemoryMb = 2048;
constexpr uint64_t kMaxSamplesPerFileByte = 16;
// A 100-megapixel still decodes in a few seconds on a small CPU.
constexpr std::chrono::seconds kRawDecodeLimit{120};

}  // namespace stereoisp
