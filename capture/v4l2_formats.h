#pragma once
// V4L2's raw Bayer pixel formats and the core's BayerFormat: one table, both directions.

#include <cstdint>
#include <optional>
#include <string>

#include "isp/bayer_format.h"

namespace stereoisp {

// V4L2 fourcc for a Bayer format, 0 when V4L2 has none.
uint32_t v4l2FourccFor(const BayerFormat& format);
// The Bayer format of a V4L2 fourcc; nullopt for formats that are not raw Bayer (YUYV, ...).
std::optional<BayerFormat> bayerFormatForV4l2(uint32_t fourcc);
// The media-bus code a sensor sub-device's pad sends a Bayer format as (MEDIA_BUS_FMT_SRGGB10_1X10
// for RGGB 10-bit, packed or not), 0 when there is none; and back (packing None).
uint32_t mediaBusCodeFor(const BayerFormat& format);
std::optional<BayerFormat> bayerFormatForMediaBus(uint32_t code);
// "RG10", "pRAA", ... as v4l2-ctl prints them.
std::string fourccText(uint32_t fourcc);

}  // namespace stereoisp
