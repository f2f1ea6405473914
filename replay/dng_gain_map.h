#pragma once
// Lens shading from a DNG: the GainMap opcodes (DNG 1.3, opcode 9) in the raw image's
// OpcodeList2, which phones and some cameras write instead of correcting the samples.
// LibRaw 0.20 does not hand the opcode lists out, so the TIFF structure is walked here,
// bounded at every step: the bytes are a user's file.

#include <cstddef>
#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/lens_shading.h"

namespace stereoisp {

struct DngGainMaps {
    std::optional<LensShading> shading;  // of the visible area, per camera colour
    int maps = 0;                        // GainMap opcodes in the raw image's OpcodeList2
    std::string note;                    // why the maps found gave no table; empty otherwise
};

// `area` is the visible Bayer area (the DNG's ActiveArea, the image the maps' rectangles and
// relative positions refer to) and `format` its CFA order. Every GainMap on plane 0 multiplies the samples of
// its rectangle and pitch; per cell of `grid`, each CFA position gets the product of the maps
// at the cell's centre, and a colour the mean of its positions (the two greens). A file with
// no maps gives no table and no note; one whose maps cannot be used, a note and no table.
DngGainMaps readDngGainMaps(const void* bytes, std::size_t size, const cv::Size& area, const BayerFormat& format,
                            const cv::Size& grid = {32, 24});

}  // namespace stereoisp
