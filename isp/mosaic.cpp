#include "isp/mosaic.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace stereoisp {

static int channelOf(CfaColour colour) { return static_cast<int>(colour); }  // R=0, G=1, B=2

cv::Mat mosaicFromRgb(const cv::Mat& rgb, const BayerFormat& format) {
    CV_Assert(rgb.type() == CV_32FC3);
    cv::Mat mosaic(rgb.size(), CV_32FC1);
    for (int y = 0; y < rgb.rows; ++y) {
        const cv::Vec3f* in = rgb.ptr<cv::Vec3f>(y);
        float* out = mosaic.ptr<float>(y);
        for (int x = 0; x < rgb.cols; ++x) out[x] = in[x][channelOf(format.colourAt(x, y))];
    }
    return mosaic;
}

cv::Mat maskedMosaic(const cv::Mat& mosaic, const BayerFormat& format) {
    CV_Assert(mosaic.type() == CV_32FC1);
    cv::Mat masked(mosaic.size(), CV_32FC3, cv::Scalar::all(0));
    for (int y = 0; y < mosaic.rows; ++y) {
        const float* in = mosaic.ptr<float>(y);
        cv::Vec3f* out = masked.ptr<cv::Vec3f>(y);
        for (int x = 0; x < mosaic.cols; ++x) out[x][channelOf(format.colourAt(x, y))] = in[x];
    }
    return masked;
}

BayerPlanes packPlanes(const cv::Mat& mosaic, const BayerFormat& format) {
    CV_Assert(mosaic.type() == CV_32FC1 && mosaic.cols % 2 == 0 && mosaic.rows % 2 == 0);
    BayerPlanes planes;
    const int w = mosaic.cols / 2, h = mosaic.rows / 2;
    for (int p = 0; p < kBayerPlanes; ++p) {
        const PlaneOffset offset = format.planeOffset(static_cast<BayerPlane>(p));
        planes[p].create(h, w, CV_32FC1);
        for (int v = 0; v < h; ++v) {
            const float* in = mosaic.ptr<float>(2 * v + offset.y) + offset.x;
            float* out = planes[p].ptr<float>(v);
            for (int u = 0; u < w; ++u) out[u] = in[2 * u];
        }
    }
    return planes;
}

cv::Mat unpackPlanes(const BayerPlanes& planes, const BayerFormat& format) {
    const int w = planes[0].cols, h = planes[0].rows;
    cv::Mat mosaic(2 * h, 2 * w, CV_32FC1);
    for (int p = 0; p < kBayerPlanes; ++p) {
        CV_Assert(planes[p].type() == CV_32FC1 && planes[p].size() == planes[0].size());
        const PlaneOffset offset = format.planeOffset(static_cast<BayerPlane>(p));
        for (int v = 0; v < h; ++v) {
            const float* in = planes[p].ptr<float>(v);
            float* out = mosaic.ptr<float>(2 * v + offset.y) + offset.x;
            for (int u = 0; u < w; ++u) out[2 * u] = in[u];
        }
    }
    return mosaic;
}

cv::Mat normaliseSamples(const std::vector<uint16_t>& samples, unsigned width, unsigned height,
                         unsigned blackLevel, unsigned whiteLevel) {
    if (samples.size() != static_cast<std::size_t>(width) * height)
        throw std::invalid_argument("raw frame holds " + std::to_string(samples.size()) +
                                    " samples, expected " + std::to_string(width) + "x" +
                                    std::to_string(height));
    if (whiteLevel <= blackLevel) throw std::invalid_argument("white level must exceed black level");
    cv::Mat mosaic(static_cast<int>(height), static_cast<int>(width), CV_32FC1);
    const float scale = 1.0f / static_cast<float>(whiteLevel - blackLevel);
    const float black = static_cast<float>(blackLevel);
    const uint16_t* in = samples.data();
    for (int y = 0; y < mosaic.rows; ++y) {
        float* out = mosaic.ptr<float>(y);
        for (int x = 0; x < mosaic.cols; ++x) out[x] = (static_cast<float>(*in++) - black) * scale;
    }
    return mosaic;
}

std::vector<uint16_t> quantiseMosaic(const cv::Mat& mosaic, unsigned blackLevel, unsigned whiteLevel,
                                     unsigned bitDepth) {
    CV_Assert(mosaic.type() == CV_32FC1);
    std::vector<uint16_t> samples(mosaic.total());
    const double range = static_cast<double>(whiteLevel) - blackLevel;
    const double maxCode = static_cast<double>((1u << bitDepth) - 1);
    auto out = samples.begin();
    for (int y = 0; y < mosaic.rows; ++y) {
        const float* in = mosaic.ptr<float>(y);
        for (int x = 0; x < mosaic.cols; ++x) {
            const double code = std::round(blackLevel + in[x] * range);
            *out++ = static_cast<uint16_t>(std::clamp(code, 0.0, maxCode));
        }
    }
    return samples;
}

std::vector<uint16_t> unpackSamples(const uint8_t* bytes, std::size_t size, unsigned width,
                                    unsigned height, const BayerFormat& format, std::size_t stride) {
    const std::size_t line = format.bytesPerLine(width);
    if (stride == 0) stride = line;
    if (stride < line || size < stride * (height - 1) + line)
        throw std::invalid_argument("raw frame of " + std::to_string(size) + " bytes is too small for " +
                                    std::to_string(width) + "x" + std::to_string(height) + " " +
                                    format.toString());
    std::vector<uint16_t> samples(static_cast<std::size_t>(width) * height);
    const uint16_t mask = static_cast<uint16_t>((1u << format.bitDepth()) - 1);
    for (unsigned y = 0; y < height; ++y) {
        const uint8_t* in = bytes + y * stride;
        uint16_t* out = samples.data() + static_cast<std::size_t>(y) * width;
        if (format.packing() == BayerFormat::Packing::None && format.bitDepth() <= 8) {
            for (unsigned x = 0; x < width; ++x) out[x] = static_cast<uint16_t>(in[x] & mask);
        } else if (format.packing() == BayerFormat::Packing::None) {
            for (unsigned x = 0; x < width; ++x)
                out[x] = static_cast<uint16_t>((in[2 * x] | (in[2 * x + 1] << 8)) & mask);
        } else if (format.bitDepth() == 10) {
            // Four samples: bytes 0-3 hold the 8 high bits, byte 4 the 2 low bits of each.
            for (unsigned x = 0; x < width; ++x) {
                const uint8_t* group = in + (x / 4) * 5;
                const unsigned i = x % 4;
                out[x] = static_cast<uint16_t>((group[i] << 2) | ((group[4] >> (2 * i)) & 3));
            }
        } else {
            // Two samples: bytes 0-1 hold the 8 high bits, byte 2 the 4 low bits of each.
            for (unsigned x = 0; x < width; ++x) {
                const uint8_t* group = in + (x / 2) * 3;
                const unsigned i = x % 2;
                out[x] = static_cast<uint16_t>((group[i] << 4) | ((group[2] >> (4 * i)) & 15));
            }
        }
    }
    return samples;
}

std::vector<uint8_t> packSamples(const std::vector<uint16_t>& samples, unsigned width, unsigned height,
                                 const BayerFormat& format, std::size_t stride) {
    if (samples.size() != static_cast<std::size_t>(width) * height)
        throw std::invalid_argument("cannot pack " + std::to_string(samples.size()) + " samples as " +
                                    std::to_string(width) + "x" + std::to_string(height));
    const std::size_t line = format.bytesPerLine(width);
    if (stride == 0) stride = line;
    if (stride < line) throw std::invalid_argument("stride " + std::to_string(stride) + " below one row's bytes");
    std::vector<uint8_t> bytes(stride * height, 0);
    for (unsigned y = 0; y < height; ++y) {
        const uint16_t* in = samples.data() + static_cast<std::size_t>(y) * width;
        uint8_t* out = bytes.data() + y * stride;
        if (format.packing() == BayerFormat::Packing::None && format.bitDepth() <= 8) {
            for (unsigned x = 0; x < width; ++x) out[x] = static_cast<uint8_t>(in[x]);
        } else if (format.packing() == BayerFormat::Packing::None) {
            for (unsigned x = 0; x < width; ++x) {
                out[2 * x] = static_cast<uint8_t>(in[x] & 0xff);
                out[2 * x + 1] = static_cast<uint8_t>(in[x] >> 8);
            }
        } else if (format.bitDepth() == 10) {
            for (unsigned x = 0; x < width; ++x) {
                uint8_t* group = out + (x / 4) * 5;
                const unsigned i = x % 4;
                group[i] = static_cast<uint8_t>(in[x] >> 2);
                group[4] = static_cast<uint8_t>(group[4] | ((in[x] & 3) << (2 * i)));
            }
        } else {
            for (unsigned x = 0; x < width; ++x) {
                uint8_t* group = out + (x / 2) * 3;
                const unsigned i = x % 2;
                group[i] = static_cast<uint8_t>(in[x] >> 4);
                group[2] = static_cast<uint8_t>(group[2] | ((in[x] & 15) << (4 * i)));
            }
        }
    }
    return bytes;
}

}  // namespace stereoisp
