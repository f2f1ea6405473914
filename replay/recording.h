#pragma once
// The .sisp recording: a header, then append-only checksummed records of raw pairs.
// Byte layout in proto/stereoisp/v1/recording.proto.
//
// A reader survives damage: a file cut off mid-record (kill -9, full disk) yields every
// complete record and reports the torn tail; a corrupted record (bit flips, wrong frame size)
// is reported and skipped, and reading resumes at the next intact record.

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "isp/raw_pair.h"
#include "stereoisp/v1/recording.pb.h"

namespace stereoisp {

// Raised for a recording that cannot be opened at all; the message names file and problem.
class RecordingError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

// The file is a recording but damaged beyond use (no intact record): bad input, not bad set-up.
class DamagedRecording : public RecordingError {
public:
    using RecordingError::RecordingError;
};

struct RecordingDamage {
    uint64_t offset = 0;  // byte offset where the damage starts
    uint64_t length = 0;  // bytes skipped
    std::string what;
};

// Checks a header and derives the sensor description from it; throws RecordingError naming
// the field at fault (unknown CFA, zero or odd size, bad levels).
SensorInfo sensorInfoFromHeader(const v1::RecordingHeader& header, const std::string& file);

// A calibrated rig in the schema and back; rigFromMessage throws std::invalid_argument
// naming what is wrong (wrong counts, non-finite or singular matrices).
v1::StereoRigModel rigToMessage(const StereoRig& rig);
StereoRig rigFromMessage(const v1::StereoRigModel& message);
// Colour metadata of linear raw in the schema and back; colourFromMessage returns nullopt for
// the sRGB-mosaic domain and throws std::invalid_argument for an unknown domain, gains that
// are not positive and finite, or a matrix that is singular or non-finite.
v1::ColourInfo colourToMessage(const ColourMetadata& colour);
std::optional<ColourMetadata> colourFromMessage(const v1::ColourInfo& message);
// A lens shading table in the schema and back; lensShadingFromMessage returns nullopt for an
// empty message and throws std::invalid_argument naming what is wrong.
v1::LensShadingTable lensShadingToMessage(const LensShading& shading);
std::optional<LensShading> lensShadingFromMessage(const v1::LensShadingTable& message);

// A sensor's colour tuning in the schema and back; colourTuningFromMessage returns nullopt for
// an empty message and throws std::invalid_argument naming what is wrong (counts, order,
// singular or non-finite matrices).
v1::ColourTuningTable colourTuningToMessage(const ColourTuning& tuning);
std::optional<ColourTuning> colourTuningFromMessage(const v1::ColourTuningTable& message);

// Where frames lie on the sensor, in the schema and back; sensorAreaFromMessage returns nullopt
// for an absent message and throws std::invalid_argument (validateSensorArea) for a bad one.
v1::SensorAreaInfo sensorAreaToMessage(const SensorArea& area);
std::optional<SensorArea> sensorAreaFromMessage(const v1::SensorAreaInfo& message, const cv::Size& frameSize);

// The file header bytes: magic, size, CRC and the serialised header.
std::string encodeFileHeader(const v1::RecordingHeader& header);
// One record's bytes: record header and serialised payload.
std::string encodeRecord(const v1::RawPairRecord& record);

// Writes a recording. Each append() reaches the kernel before it returns (one write(2) per
// record), so a killed process loses at most the record being written, and a reader of the
// file sees only whole records or a torn tail. Owns its file descriptor; closes it on
// destruction. Errors name the file and the system's reason (ENOSPC, EFBIG, ...).
class RecordingWriter {
public:
    RecordingWriter(const std::filesystem::path& path, const v1::RecordingHeader& header);
    ~RecordingWriter();
    RecordingWriter(const RecordingWriter&) = delete;
    RecordingWriter& operator=(const RecordingWriter&) = delete;
    void append(const v1::RawPairRecord& record);
    uint64_t records() const { return records_; }
    uint64_t bytes() const { return bytes_; }
    const SensorInfo& sensor() const { return sensor_; }
    const std::filesystem::path& path() const { return path_; }

private:
    void writeAll(const std::string& bytes, const std::string& what);

    std::filesystem::path path_;
    int fd_ = -1;
    SensorInfo sensor_;
    uint64_t records_ = 0;
    uint64_t bytes_ = 0;
};

// Reads a recording. Opening scans and verifies the whole file once; afterwards read() can
// reach any intact record. Not thread-safe: one thread reads.
class RecordingReader {
public:
    explicit RecordingReader(const std::filesystem::path& path);

    const v1::RecordingHeader& header() const { return header_; }
    const SensorInfo& sensor() const { return sensor_; }
    std::size_t size() const { return records_.size(); }
    const std::vector<RecordingDamage>& damage() const { return damage_; }
    uint64_t fileSize() const { return fileSize_; }
    const std::filesystem::path& path() const { return path_; }

    // Primary capture time of intact record i (monotonic ns), known from the opening scan.
    int64_t primaryTimeNs(std::size_t i) const { return records_.at(i).primaryTimeNs; }

    v1::RawPairRecord readRecord(std::size_t i);
    // Record i as a RawPair with unpacked samples and its ground truth, if stored.
    RawPair read(std::size_t i);

    // One line per damaged span, empty when the file is intact.
    std::string damageSummary() const;
    // Records whose ground truth could not be decoded (their pairs were still read).
    uint64_t truthDropped() const { return truthDropped_; }

private:
    struct Entry {
        uint64_t offset;  // of the payload
        uint32_t size;
        uint32_t crc;
        int64_t primaryTimeNs;
    };
    bool parseRecordAt(uint64_t offset, std::string& payload, uint32_t& size, std::string& why);
    std::string readBytes(uint64_t offset, std::size_t size);
    void scan(uint64_t start);

    std::filesystem::path path_;
    std::ifstream in_;
    uint64_t fileSize_ = 0;
    v1::RecordingHeader header_;
    SensorInfo sensor_;
    std::vector<Entry> records_;
    std::vector<RecordingDamage> damage_;
    uint64_t truthDropped_ = 0;
};

}  // namespace stereoisp
