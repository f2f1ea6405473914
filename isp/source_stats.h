#pragma once
// What a source of raw pairs reports about its cameras while it runs: per-camera frame and
// drop counts, device state, and how well the two cameras' frames line up in time. Published
// in the `stats` message; a replay reports none of it.

#include <cstdint>
#include <string>
#include <vector>

namespace stereoisp {

enum class CameraState : uint8_t {
    Streaming,  // frames arrive
    Stalled,    // open, but no frame for longer than the stall limit
    Lost,       // the device failed (ENODEV, EIO, disconnected); reopening with back-off
};

inline const char* cameraStateName(CameraState state) {
    switch (state) {
    case CameraState::Streaming: return "streaming";
    case CameraState::Stalled: return "stalled";
    case CameraState::Lost: return "lost";
    }
    return "unknown";
}

struct CameraStats {
    std::string name;                 // e.g. "/dev/video0" or a libcamera id
    CameraState state = CameraState::Streaming;
    uint64_t frames = 0;              // frames delivered by the device
    uint64_t unpaired = 0;            // delivered, but no partner within the tolerance: dropped
    uint64_t sensorDrops = 0;         // frames the driver dropped (gaps in its sequence numbers)
    uint64_t corrupt = 0;             // frames that could not be unpacked (short buffer, error flag)
    uint64_t losses = 0;              // times the device was lost mid-stream
    uint64_t reopens = 0;             // times it came back
    uint64_t stalls = 0;              // times it stopped delivering while open
    double exposureUs = 0;            // as last reported, 0 = unknown
    double analogueGain = 0;
};

// Capture-time difference secondary - primary over the pairs since the source started.
struct SkewStats {
    uint64_t pairs = 0;
    double p50AbsUs = 0, p99AbsUs = 0;  // of |skew|, over the recent window
    double meanUs = 0;                  // signed, recent window
    double driftUsPerS = 0;             // slope of the signed skew over time (clocks drifting apart)
    double toleranceUs = 0;             // pairs further apart are not formed
};

// The rig's auto exposure (one loop for both cameras), when it runs.
struct ExposureStats {
    bool automatic = false;      // the loop drives the cameras
    bool converged = false;      // settled within the dead band, or at the end of the range
    double level = 0;            // the last metered mean level (0 black, 1 white)
    double targetLevel = 0;
    double exposure = 0;         // what the camera set for the loop: camera units (microseconds where
    bool microseconds = true;    // the camera counts in them, else e.g. sensor lines)
    double gain = 0;             // multiplier
    uint64_t changes = 0;        // settings changes since the start
};

struct SourceStats {
    std::vector<CameraStats> cameras;  // primary first; empty for sources without cameras
    SkewStats skew;
    ExposureStats exposure;
};

}  // namespace stereoisp
