#pragma once
// libcamera's raw pixel formats and the core's BayerFormat, both directions.

#include <optional>

#include <libcamera/pixel_format.h>

#include "isp/bayer_format.h"

namespace stereoisp {

// Invalid PixelFormat when libcamera has none for the format.
libcamera::PixelFormat libcameraFormatFor(const BayerFormat& format);
// nullopt for formats the core cannot unpack (YUV, IPU3-packed, ...).
std::optional<BayerFormat> bayerFormatForLibcamera(const libcamera::PixelFormat& format);

}  // namespace stereoisp
