#pragma once
// Automatic exposure for a stereo rig: one loop meters the raw frames and drives both cameras
// to the same exposure time and analogue gain. Two cameras running their own exposure loops
// settle on different settings, so the views the fusion averages would differ in brightness
// and noise; one loop keeps them equal.
//
// The loop follows libcamera's AGC (the Raspberry Pi IPA's, simplified): the mean level of the
// raw samples is brought to a target, a highlight constraint lowers the exposure so that bright
// parts do not clip (by at most kMaxHighlightStops below the target), each correction moves
// only part of the way in log exposure (no overshoot through the sensor's frame delay), and a
// dead band keeps the settings unchanged once the level is close (no flicker on a static scene:
// noise alone never moves them). Exposure time comes before gain: time costs only motion blur,
// gain adds read noise.
//
// Units: see isp/exposure_settings.h; the loop works with ratios.
//
// Thread rules: an AutoExposure is used by one thread (the pairing thread of the source).

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>

#include "isp/exposure_settings.h"

namespace stereoisp {

// What the loop reads from one frame; levels are normalised (0 = black level, 1 = white level).
struct ExposureMeasurement {
    double mean = 0;         // of the 2x2-cell averages metered
    double highlight = 0;    // the cell average at AutoExposureOptions::highlightQuantile
    double clipped = 0;      // share of metered cells with a sample at the white level
    std::size_t cells = 0;   // cells metered
};

// Where the mean level is taken (libcamera's AeMeteringMode): the whole frame alike; weighted
// to the centre (3 within a quarter of the half-diagonal, 2 within half, 1 beyond: a subject in
// the middle, as libcamera's default); or a spot (the centre's tenth alone). The highlight
// constraint always sees the whole frame.
enum class Metering { Average, CentreWeighted, Spot };

struct AutoExposureOptions {
    double targetLevel = 0.15;        // mean level wanted: about 2.7 stops below clipping
    double highlightQuantile = 0.98;  // the highlight constraint's cell quantile ...
    double highlightLevel = 0.9;      // ... is kept at or below this level
    double speed = 0.6;               // share of the log-exposure error corrected per update
    double deadBand = 0.08;           // relative level error tolerated without a change
    unsigned settleFrames = 3;        // frames a change takes to reach the frames (sensor delay)
    unsigned meterStep = 4;           // meter every meterStep-th 2x2 cell in each direction
    Metering metering = Metering::Average;
    // Where a value is set (> 0) it further limits the camera's range; a time limit in
    // microseconds is applied only when the camera's exposure unit is the microsecond.
    double maxExposureUs = 0;
    double maxGain = 0;
    // Flicker avoidance (libcamera's AeFlickerPeriod): lamps on mains power pulse at twice its
    // frequency (10000 us at 50 Hz, 8333 at 60 Hz). An exposure of one period or more is cut to a
    // whole number of periods, the gain making up the rest where it can, so that every frame
    // (and every row of a rolling shutter) collects the same light. 0: off. Applied only when
    // the camera's exposure unit is the microsecond.
    double flickerPeriodUs = 0;
};

// Empty when the options are usable, else the first problem, naming the option.
std::string validate(const AutoExposureOptions& options);

// Meters a raw mosaic (row-major, width * height samples, even sizes): every step-th 2x2 cell
// in each direction, the cell's mean over its four samples (a luminance proxy that needs no
// white balance), normalised by the black and white levels.
ExposureMeasurement meterExposure(const uint16_t* samples, unsigned width, unsigned height, unsigned blackLevel,
                                  unsigned whiteLevel, double highlightQuantile, unsigned step,
                                  Metering metering = Metering::Average);

// One measurement for a rig from its two views' (metered alike): the primary's mean (the
// published view; a covered or obstructed secondary must not brighten it) with the brighter
// view's highlights and clipping, so that neither view's highlights clip (two lenses or sensors
// are never equally bright, and the fusion can only use what both views kept).
ExposureMeasurement combineRigViews(const ExposureMeasurement& primary, const ExposureMeasurement& secondary);

class AutoExposure {
public:
    // `range`: what both cameras accept (the intersection); `start`: the settings the cameras
    // run with now, clamped into the range.
    AutoExposure(const AutoExposureOptions& options, const ExposureRange& range, const ExposureSettings& start);

    // One frame's measurement, taken with the current settings once they have settled; returns
    // new settings when the cameras should change, nullopt to keep them.
    std::optional<ExposureSettings> update(const ExposureMeasurement& measurement);

    // What the cameras really set for the last change (drivers round to their steps); the loop
    // goes on from these.
    void adopt(const ExposureSettings& applied);

    const ExposureSettings& settings() const { return settings_; }
    const ExposureRange& range() const { return range_; }
    // The frames since the last change have the current settings (the sensor delay passed).
    bool settled() const { return framesSinceChange_ >= options_.settleFrames; }
    // Settled and within the dead band, or as close as the range allows.
    bool converged() const { return converged_; }
    // The last settled frame's mean level (0 before one was metered).
    double meteredLevel() const { return meteredLevel_; }

    // The total exposure (time x gain) split the way the loop prefers: time first, up to the
    // range's longest, then gain.
    ExposureSettings split(double total) const;

private:
    AutoExposureOptions options_;
    ExposureRange range_;
    ExposureSettings settings_;
    unsigned framesSinceChange_;
    bool converged_ = false;
    double meteredLevel_ = 0;
};

// The highlight constraint may lower the exposure at most this far below what the mean target
// asks for (a lamp in the frame must not make the rest black).
inline constexpr double kMaxHighlightStops = 2.0;

}  // namespace stereoisp
