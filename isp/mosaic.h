#pragma once
// Conversions between the representations of a raw frame:
//   sensor samples (uint16, with black and white level)  <->  normalised mosaic (CV_32FC1,
//   0 = black, 1 = white, noise may take it below 0)  <->  four half-resolution planes.
// And the synthesis direction: an RGB image mosaicked by a CFA.

#include <array>
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"

namespace stereoisp {

using BayerPlanes = std::array<cv::Mat, kBayerPlanes>;  // indexed by BayerPlane

// Samples of an RGB image (CV_32FC3, R,G,B channel order) kept where the CFA has that colour.
cv::Mat mosaicFromRgb(const cv::Mat& rgb, const BayerFormat& format);

// The RGB image with zeros where the CFA did not sample a colour (CV_32FC3).
cv::Mat maskedMosaic(const cv::Mat& mosaic, const BayerFormat& format);

// Splits a mosaic (even width and height) into R, Gr, Gb, B planes of half the size.
BayerPlanes packPlanes(const cv::Mat& mosaic, const BayerFormat& format);
cv::Mat unpackPlanes(const BayerPlanes& planes, const BayerFormat& format);

cv::Mat normaliseSamples(const std::vector<uint16_t>& samples, unsigned width, unsigned height,
                         unsigned blackLevel, unsigned whiteLevel);
std::vector<uint16_t> quantiseMosaic(const cv::Mat& mosaic, unsigned blackLevel, unsigned whiteLevel,
                                     unsigned bitDepth);

// Unpacks one frame in `format`'s packing into uint16 samples. Throws std::invalid_argument
// when `bytes` does not hold height rows of bytesPerLine (or `stride`) bytes.
std::vector<uint16_t> unpackSamples(const uint8_t* bytes, std::size_t size, unsigned width,
                                    unsigned height, const BayerFormat& format, std::size_t stride = 0);
// The inverse: samples (width * height, values below 2^bitDepth) laid out in `format`'s packing,
// rows `stride` bytes apart (0 = bytesPerLine), padding zero. Throws std::invalid_argument on a
// sample count that does not match.
std::vector<uint8_t> packSamples(const std::vector<uint16_t>& samples, unsigned width, unsigned height,
                                 const BayerFormat& format, std::size_t stride = 0);

}  // namespace stereoisp
