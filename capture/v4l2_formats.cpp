#include "capture/v4l2_formats.h"

#include <array>

#include <linux/media-bus-format.h>
#include <linux/videodev2.h>

namespace stereoisp {
namespace {

using O = BayerFormat::Order;
using P = BayerFormat::Packing;

struct Entry {
    uint32_t fourcc;
    O order;
    unsigned bits;
    P packing;
};

constexpr std::array<Entry, 28> kFormats{{
    {V4L2_PIX_FMT_SRGGB8, O::RGGB, 8, P::None},     {V4L2_PIX_FMT_SGRBG8, O::GRBG, 8, P::None},
    {V4L2_PIX_FMT_SGBRG8, O::GBRG, 8, P::None},     {V4L2_PIX_FMT_SBGGR8, O::BGGR, 8, P::None},
    {V4L2_PIX_FMT_SRGGB10, O::RGGB, 10, P::None},   {V4L2_PIX_FMT_SGRBG10, O::GRBG, 10, P::None},
    {V4L2_PIX_FMT_SGBRG10, O::GBRG, 10, P::None},   {V4L2_PIX_FMT_SBGGR10, O::BGGR, 10, P::None},
    {V4L2_PIX_FMT_SRGGB12, O::RGGB, 12, P::None},   {V4L2_PIX_FMT_SGRBG12, O::GRBG, 12, P::None},
    {V4L2_PIX_FMT_SGBRG12, O::GBRG, 12, P::None},   {V4L2_PIX_FMT_SBGGR12, O::BGGR, 12, P::None},
    {V4L2_PIX_FMT_SRGGB14, O::RGGB, 14, P::None},   {V4L2_PIX_FMT_SGRBG14, O::GRBG, 14, P::None},
    {V4L2_PIX_FMT_SGBRG14, O::GBRG, 14, P::None},   {V4L2_PIX_FMT_SBGGR14, O::BGGR, 14, P::None},
    {V4L2_PIX_FMT_SRGGB16, O::RGGB, 16, P::None},   {V4L2_PIX_FMT_SGRBG16, O::GRBG, 16, P::None},
    {V4L2_PIX_FMT_SGBRG16, O::GBRG, 16, P::None},   {V4L2_PIX_FMT_SBGGR16, O::BGGR, 16, P::None},
    {V4L2_PIX_FMT_SRGGB10P, O::RGGB, 10, P::CSI2},  {V4L2_PIX_FMT_SGRBG10P, O::GRBG, 10, P::CSI2},
    {V4L2_PIX_FMT_SGBRG10P, O::GBRG, 10, P::CSI2},  {V4L2_PIX_FMT_SBGGR10P, O::BGGR, 10, P::CSI2},
    {V4L2_PIX_FMT_SRGGB12P, O::RGGB, 12, P::CSI2},  {V4L2_PIX_FMT_SGRBG12P, O::GRBG, 12, P::CSI2},
    {V4L2_PIX_FMT_SGBRG12P, O::GBRG, 12, P::CSI2},  {V4L2_PIX_FMT_SBGGR12P, O::BGGR, 12, P::CSI2},
}};

// A sensor's pad speaks media-bus codes: the CFA order and bits on the wire, not how the
// receiver lays the samples out in memory.
struct BusEntry {
    uint32_t code;
    O order;
    unsigned bits;
};

constexpr std::array<BusEntry, 20> kBusCodes{{
    {MEDIA_BUS_FMT_SRGGB8_1X8, O::RGGB, 8},     {MEDIA_BUS_FMT_SGRBG8_1X8, O::GRBG, 8},
    {MEDIA_BUS_FMT_SGBRG8_1X8, O::GBRG, 8},     {MEDIA_BUS_FMT_SBGGR8_1X8, O::BGGR, 8},
    {MEDIA_BUS_FMT_SRGGB10_1X10, O::RGGB, 10},  {MEDIA_BUS_FMT_SGRBG10_1X10, O::GRBG, 10},
    {MEDIA_BUS_FMT_SGBRG10_1X10, O::GBRG, 10},  {MEDIA_BUS_FMT_SBGGR10_1X10, O::BGGR, 10},
    {MEDIA_BUS_FMT_SRGGB12_1X12, O::RGGB, 12},  {MEDIA_BUS_FMT_SGRBG12_1X12, O::GRBG, 12},
    {MEDIA_BUS_FMT_SGBRG12_1X12, O::GBRG, 12},  {MEDIA_BUS_FMT_SBGGR12_1X12, O::BGGR, 12},
    {MEDIA_BUS_FMT_SRGGB14_1X14, O::RGGB, 14},  {MEDIA_BUS_FMT_SGRBG14_1X14, O::GRBG, 14},
    {MEDIA_BUS_FMT_SGBRG14_1X14, O::GBRG, 14},  {MEDIA_BUS_FMT_SBGGR14_1X14, O::BGGR, 14},
    {MEDIA_BUS_FMT_SRGGB16_1X16, O::RGGB, 16},  {MEDIA_BUS_FMT_SGRBG16_1X16, O::GRBG, 16},
    {MEDIA_BUS_FMT_SGBRG16_1X16, O::GBRG, 16},  {MEDIA_BUS_FMT_SBGGR16_1X16, O::BGGR, 16},
}};

}  // namespace

uint32_t mediaBusCodeFor(const BayerFormat& format) {
    for (const BusEntry& entry : kBusCodes)
        if (entry.order == format.order() && entry.bits == format.bitDepth()) return entry.code;
    return 0;
}

std::optional<BayerFormat> bayerFormatForMediaBus(uint32_t code) {
    for (const BusEntry& entry : kBusCodes)
        if (entry.code == code) return BayerFormat(entry.order, entry.bits, P::None);
    return std::nullopt;
}

uint32_t v4l2FourccFor(const BayerFormat& format) {
    for (const Entry& entry : kFormats)
        if (BayerFormat(entry.order, entry.bits, entry.packing) == format) return entry.fourcc;
    return 0;
}

std::optional<BayerFormat> bayerFormatForV4l2(uint32_t fourcc) {
    for (const Entry& entry : kFormats)
        if (entry.fourcc == fourcc) return BayerFormat(entry.order, entry.bits, entry.packing);
    return std::nullopt;
}

std::string fourccText(uint32_t fourcc) {
    std::string text;
    for (int i = 0; i < 4; ++i) {
        const char c = static_cast<char>((fourcc >> (8 * i)) & 0xff);
        text += (c >= 32 && c < 127) ? c : '?';
    }
    return text;
}

}  // namespace stereoisp
