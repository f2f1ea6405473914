#pragma once
// Writes minimal but valid DNG files (uncompressed CFA, DNG 1.4 tags) through libtiff, the
// way rpicam-still --raw does, so the import path is tested against files LibRaw must parse.

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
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
    std::array<double, 9> colorMatrix1{1, 0, 0, 0, 1, 0, 0, 0, 1};  // XYZ -> camera under illuminant1
    uint16_t illuminant1 = 21;                                      // EXIF LightSource: 21 D65, 17 A
    std::optional<std::array<double, 9>> colorMatrix2;              // a second calibration, if any
    uint16_t illuminant2 = 17;
    // ForwardMatrix1 / 2 (white-balanced camera RGB -> XYZ D50), row-major; absent when unset.
    std::optional<std::array<double, 9>> forwardMatrix1, forwardMatrix2;
    std::optional<std::array<double, 3>> analogBalance;  // AnalogBalance; absent when unset
    std::string make = "StereoISP", model = "Test Sensor";
    std::vector<uint8_t> opcodeList2;          // OpcodeList2 as stored (gainMapOpcodes); empty: none
    std::vector<double> noiseProfile;          // NoiseProfile: (S, O) once or per colour plane; empty: none
    bool bigEndian = false;                    // "MM" byte order (libtiff writes the host's otherwise)
};

void writeDng(const std::filesystem::path& file, const DngContent& content);

// One GainMap opcode (DNG 1.3, opcode 9) on plane 0: `gains` holds pointsV x pointsH values,
// row-major, at relative positions origin + index * spacing of the rectangle.
struct DngGainMap {
    uint32_t top = 0, left = 0, bottom = 0, right = 0, rowPitch = 1, colPitch = 1;
    uint32_t pointsV = 0, pointsH = 0;
    double spacingV = 0, spacingH = 0, originV = 0, originH = 0;
    std::vector<float> gains;
};
// An OpcodeList2 of these maps, big-endian as the DNG specification stores opcode lists.
std::vector<uint8_t> gainMapOpcodes(const std::vector<DngGainMap>& maps);

}  // namespace stereoisp::fixtures
