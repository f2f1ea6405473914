#include "dng_writer.h"

#include <cstring>
#include <stdexcept>

#include <tiffio.h>

namespace stereoisp::fixtures {

void writeDng(const std::filesystem::path& file, const DngContent& c) {
    TIFF* tif = TIFFOpen(file.c_str(), c.bigEndian ? "wb" : "wl");
    if (!tif) throw std::runtime_error("cannot create " + file.string());
    const uint8_t dngVersion[4] = {1, 4, 0, 0}, backward[4] = {1, 1, 0, 0};
    const uint16_t repeat[2] = {2, 2};
    float black = static_cast<float>(c.blackLevel);
    uint32_t white = c.whiteLevel;
    float neutral[3], matrix[9];
    for (int i = 0; i < 3; ++i) neutral[i] = static_cast<float>(c.asShotNeutral[i]);
    for (int i = 0; i < 9; ++i) matrix[i] = static_cast<float>(c.colorMatrix1[i]);
    TIFFSetField(tif, TIFFTAG_SUBFILETYPE, 0);
    TIFFSetField(tif, TIFFTAG_IMAGEWIDTH, c.width);
    TIFFSetField(tif, TIFFTAG_IMAGELENGTH, c.height);
    TIFFSetField(tif, TIFFTAG_BITSPERSAMPLE, 16);
    TIFFSetField(tif, TIFFTAG_SAMPLESPERPIXEL, 1);
    TIFFSetField(tif, TIFFTAG_COMPRESSION, COMPRESSION_NONE);
    TIFFSetField(tif, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_CFA);
    TIFFSetField(tif, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
    TIFFSetField(tif, TIFFTAG_ROWSPERSTRIP, c.height);
    TIFFSetField(tif, TIFFTAG_MAKE, c.make.c_str());
    TIFFSetField(tif, TIFFTAG_MODEL, c.model.c_str());
    TIFFSetField(tif, TIFFTAG_DNGVERSION, dngVersion);
    TIFFSetField(tif, TIFFTAG_DNGBACKWARDVERSION, backward);
    TIFFSetField(tif, TIFFTAG_UNIQUECAMERAMODEL, (c.make + " " + c.model).c_str());
    TIFFSetField(tif, TIFFTAG_CFAREPEATPATTERNDIM, repeat);
    TIFFSetField(tif, TIFFTAG_CFAPATTERN, 4, c.cfa.data());
    TIFFSetField(tif, TIFFTAG_BLACKLEVEL, 1, &black);
    TIFFSetField(tif, TIFFTAG_WHITELEVEL, 1, &white);
    TIFFSetField(tif, TIFFTAG_COLORMATRIX1, 9, matrix);
    TIFFSetField(tif, TIFFTAG_ASSHOTNEUTRAL, 3, neutral);
    TIFFSetField(tif, TIFFTAG_CALIBRATIONILLUMINANT1, c.illuminant1);
    if (c.colorMatrix2) {
        float second[9];
        for (int i = 0; i < 9; ++i) second[i] = static_cast<float>((*c.colorMatrix2)[i]);
        TIFFSetField(tif, TIFFTAG_COLORMATRIX2, 9, second);
        TIFFSetField(tif, TIFFTAG_CALIBRATIONILLUMINANT2, c.illuminant2);
    }
    // libtiff 4.5 does not know the DNG 1.2 ForwardMatrix tags either: SRATIONAL, 3 x colour planes.
    static const TIFFFieldInfo forwardMatrices[] = {
        {50964, TIFF_VARIABLE, TIFF_VARIABLE, TIFF_SRATIONAL, FIELD_CUSTOM, 1, 1, const_cast<char*>("ForwardMatrix1")},
        {50965, TIFF_VARIABLE, TIFF_VARIABLE, TIFF_SRATIONAL, FIELD_CUSTOM, 1, 1, const_cast<char*>("ForwardMatrix2")}};
    if (c.forwardMatrix1 || c.forwardMatrix2) TIFFMergeFieldInfo(tif, forwardMatrices, 2);
    for (const auto& [tag, forward] : {std::pair{50964u, &c.forwardMatrix1}, std::pair{50965u, &c.forwardMatrix2}})
        if (*forward) {
            float values[9];
            for (int i = 0; i < 9; ++i) values[i] = static_cast<float>((**forward)[i]);
            TIFFSetField(tif, tag, 9, values);
        }
    if (c.analogBalance) {
        float balance[3];
        for (int i = 0; i < 3; ++i) balance[i] = static_cast<float>((*c.analogBalance)[i]);
        TIFFSetField(tif, TIFFTAG_ANALOGBALANCE, 3, balance);
    }
    if (!c.opcodeList2.empty()) {
        // libtiff does not know the DNG 1.3 opcode tags: declared here as what they are.
        static const TIFFFieldInfo opcodeList2[] = {
            {51009, TIFF_VARIABLE2, TIFF_VARIABLE2, TIFF_UNDEFINED, FIELD_CUSTOM, 1, 1, const_cast<char*>("OpcodeList2")}};
        TIFFMergeFieldInfo(tif, opcodeList2, 1);
        TIFFSetField(tif, 51009, static_cast<uint32_t>(c.opcodeList2.size()), c.opcodeList2.data());
    }
    if (!c.noiseProfile.empty()) {
        // Nor the DNG 1.3 NoiseProfile: DOUBLE, 2 or 2 x colour planes.
        static const TIFFFieldInfo noiseProfile[] = {
            {51041, TIFF_VARIABLE, TIFF_VARIABLE, TIFF_DOUBLE, FIELD_CUSTOM, 1, 1, const_cast<char*>("NoiseProfile")}};
        TIFFMergeFieldInfo(tif, noiseProfile, 1);
        TIFFSetField(tif, 51041, static_cast<uint16_t>(c.noiseProfile.size()), c.noiseProfile.data());
    }
    std::vector<uint16_t> row(c.width);
    for (unsigned y = 0; y < c.height; ++y) {
        for (unsigned x = 0; x < c.width; ++x) row[x] = c.samples[static_cast<std::size_t>(y) * c.width + x];
        if (TIFFWriteScanline(tif, row.data(), y, 0) < 0) {
            TIFFClose(tif);
            throw std::runtime_error("cannot write " + file.string());
        }
    }
    TIFFClose(tif);
}

std::vector<uint8_t> gainMapOpcodes(const std::vector<DngGainMap>& maps) {
    std::vector<uint8_t> out;
    auto u32 = [&](uint32_t v) {
        for (int shift = 24; shift >= 0; shift -= 8) out.push_back(static_cast<uint8_t>(v >> shift));
    };
    auto f64 = [&](double v) {
        uint64_t bits;
        std::memcpy(&bits, &v, sizeof bits);
        u32(static_cast<uint32_t>(bits >> 32));
        u32(static_cast<uint32_t>(bits));
    };
    auto f32 = [&](float v) {
        uint32_t bits;
        std::memcpy(&bits, &v, sizeof bits);
        u32(bits);
    };
    u32(static_cast<uint32_t>(maps.size()));
    for (const DngGainMap& m : maps) {
        u32(9);             // GainMap
        u32(0x01030000);    // DNG 1.3
        u32(0);             // flags
        u32(static_cast<uint32_t>(76 + 4 * m.gains.size()));
        for (uint32_t v : {m.top, m.left, m.bottom, m.right, 0u, 1u, m.rowPitch, m.colPitch, m.pointsV, m.pointsH}) u32(v);
        for (double v : {m.spacingV, m.spacingH, m.originV, m.originH}) f64(v);
        u32(1);             // map planes
        for (float g : m.gains) f32(g);
    }
    return out;
}

}  // namespace stereoisp::fixtures
