#pragma once
// Small recordings written into a temporary folder, and ways to damage them.

#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include <unistd.h>

#include "isp/mosaic.h"
#include "proto/image_message.h"
#include "replay/recording.h"
#include "temp_dir.h"

namespace stereoisp::fixtures {

inline v1::RecordingHeader smallHeader(unsigned width = 16, unsigned height = 8, const std::string& cfa = "RGGB") {
    v1::RecordingHeader header;
    header.set_width(width);
    header.set_height(height);
    header.set_cfa(cfa);
    header.set_bit_depth(12);
    header.set_packing("none");
    header.set_black_level(256);
    header.set_white_level(4095);
    header.mutable_noise()->set_a(0.01);
    header.set_provenance("unit test");
    return header;
}

// Record i: every sample of the primary is 1000 + i, of the secondary 2000 + i.
inline v1::RawPairRecord smallRecord(uint64_t i, unsigned width = 16, unsigned height = 8) {
    v1::RawPairRecord record;
    record.set_index(i);
    record.mutable_primary_time()->set_monotonic_ns(static_cast<int64_t>(i) * 1000000);
    record.mutable_secondary_time()->set_monotonic_ns(static_cast<int64_t>(i) * 1000000 + 500);
    auto fill = [&](uint16_t value) {
        std::string bytes(static_cast<std::size_t>(width) * height * 2, '\0');
        for (std::size_t k = 0; k < bytes.size(); k += 2) {
            bytes[k] = static_cast<char>(value & 0xff);
            bytes[k + 1] = static_cast<char>(value >> 8);
        }
        return bytes;
    };
    record.set_primary(fill(static_cast<uint16_t>(1000 + i)));
    record.set_secondary(fill(static_cast<uint16_t>(2000 + i)));
    return record;
}

inline void writeSmallRecording(const std::filesystem::path& path, int records) {
    RecordingWriter writer(path, smallHeader());
    for (int i = 0; i < records; ++i) writer.append(smallRecord(static_cast<uint64_t>(i)));
}

// Size of the file header and of one small record, from the encoders themselves.
inline std::size_t headerBytes() { return encodeFileHeader(smallHeader()).size(); }
inline std::size_t recordBytes(uint64_t i = 0) { return encodeRecord(smallRecord(i)).size(); }
// Where small record i starts in a file written by writeSmallRecording (records differ in
// size: their varint-coded index and timestamps grow).
inline std::size_t recordOffset(uint64_t i) {
    std::size_t offset = headerBytes();
    for (uint64_t j = 0; j < i; ++j) offset += recordBytes(j);
    return offset;
}

}  // namespace stereoisp::fixtures
