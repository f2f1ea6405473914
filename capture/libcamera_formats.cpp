#include "capture/libcamera_formats.h"

#include <array>

#include <libcamera/formats.h>

namespace stereoisp {
namespace {

using O = BayerFormat::Order;
using P = BayerFormat::Packing;
namespace f = libcamera::formats;

struct Entry {
    const libcamera::PixelFormat& pixel;
    O order;
    unsigned bits;
    P packing;
};

const std::array<Entry, 24>& table() {
    static const std::array<Entry, 24> entries{{
        {f::SRGGB8, O::RGGB, 8, P::None},          {f::SGRBG8, O::GRBG, 8, P::None},
        {f::SGBRG8, O::GBRG, 8, P::None},          {f::SBGGR8, O::BGGR, 8, P::None},
        {f::SRGGB10, O::RGGB, 10, P::None},        {f::SGRBG10, O::GRBG, 10, P::None},
        {f::SGBRG10, O::GBRG, 10, P::None},        {f::SBGGR10, O::BGGR, 10, P::None},
        {f::SRGGB12, O::RGGB, 12, P::None},        {f::SGRBG12, O::GRBG, 12, P::None},
        {f::SGBRG12, O::GBRG, 12, P::None},        {f::SBGGR12, O::BGGR, 12, P::None},
        {f::SRGGB16, O::RGGB, 16, P::None},        {f::SGRBG16, O::GRBG, 16, P::None},
        {f::SGBRG16, O::GBRG, 16, P::None},        {f::SBGGR16, O::BGGR, 16, P::None},
        {f::SRGGB10_CSI2P, O::RGGB, 10, P::CSI2},  {f::SGRBG10_CSI2P, O::GRBG, 10, P::CSI2},
        {f::SGBRG10_CSI2P, O::GBRG, 10, P::CSI2},  {f::SBGGR10_CSI2P, O::BGGR, 10, P::CSI2},
        {f::SRGGB12_CSI2P, O::RGGB, 12, P::CSI2},  {f::SGRBG12_CSI2P, O::GRBG, 12, P::CSI2},
        {f::SGBRG12_CSI2P, O::GBRG, 12, P::CSI2},  {f::SBGGR12_CSI2P, O::BGGR, 12, P::CSI2},
    }};
    return entries;
}

}  // namespace

libcamera::PixelFormat libcameraFormatFor(const BayerFormat& format) {
    for (const Entry& entry : table())
        if (BayerFormat(entry.order, entry.bits, entry.packing) == format) return entry.pixel;
    return {};
}

std::optional<BayerFormat> bayerFormatForLibcamera(const libcamera::PixelFormat& format) {
    for (const Entry& entry : table())
        if (entry.pixel == format) return BayerFormat(entry.order, entry.bits, entry.packing);
    return std::nullopt;
}

}  // namespace stereoisp
