#pragma once
// Writes minimal but valid DNG files (uncompressed CFA, DNG 1.4 tags) through libtiff, the
// way rpicam-still --raw does, so the import path is tested against files LibRaw must parse.

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace stereoisp::fixtures {

struct DngContent {
    unsigned width = 0, height = 0;
    std::vector<uint16_t> samples;             // width * height, raw values (black included)
    std::array<uint8_t, 4> cfa{0, 1, 1, 2};    // CFAPattern: 0 R, 1 G, 2 B, row-major 2x2
    unsigned bitsPerSample = 16;
    double blackLevel = 0;
    unsigned whiteLevel = 65535;
    std::array<double, 3> asShotNeutral{1, 1, 1};  // camera RGB of a neutral (1 / gains)
    std::array<double, 9> colorMatrix1{1, 0, 0, 0, 1, 0, 0, 0, 1};  // XYZ -> camera, D65
    std::string make = "StereoISP", model = "Test Sensor";
};

void writeDng(const std::filesystem::path& file, const DngContent& content);

}  // namespace stereoisp::fixtures
