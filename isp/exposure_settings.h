#pragma once
// A camera's exposure as the auto-exposure loop (isp/auto_exposure.h) and the camera streams
// (capture/camera_stream.h) exchange it. The exposure is in the camera's units: microseconds for
// libcamera and V4L2's EXPOSURE_ABSOLUTE, sensor lines for V4L2's plain EXPOSURE (any unit linear
// in time works for a loop of ratios). Gain is a multiplier, 1 = unity.

namespace stereoisp {

struct ExposureRange {
    double minExposure = 0, maxExposure = 0;  // camera units, see above
    double minGain = 1, maxGain = 1;          // multipliers
    bool microseconds = true;                 // the exposure unit is the microsecond
};

struct ExposureSettings {
    double exposure = 0;  // camera units
    double gain = 1;      // multiplier
    double total() const { return exposure * gain; }
};

}  // namespace stereoisp
