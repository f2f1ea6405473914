#pragma once
// What LibRaw 0.20 does not hand out of a DNG, read by walking its TIFF structure here,
// bounded at every step (the bytes are a user's file): the lens shading of the GainMap opcodes
// (DNG 1.3, opcode 9) in the raw image's OpcodeList2, which phones and some cameras write
// instead of correcting the samples, and the sensor's NoiseProfile.

#include <cstddef>
#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/lens_shading.h"
#include "isp/noise.h"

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

// The NoiseProfile (DNG 1.3, tag 51041) of the raw image (else of the first IFD that has
// one): variance = S x + O of the signal normalised to [0, 1] after black subtraction, one
// (S, O) pair for all colours or one per colour plane, here averaged over the planes (the
// daemon's model is one for every colour). Phones write it for each shot's gain, so two
// cameras' files give each camera's noise. Empty, with a note when the tag was there, for a file
// without one or whose values cannot be a noise model.
struct DngNoiseProfile {
    std::optional<NoiseParams> noise;
    std::string note;
};
DngNoiseProfile readDngNoiseProfile(const void* bytes, std::size_t size);

}  // namespace stereoisp
