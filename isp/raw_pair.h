#pragma once
// The unit of work of the whole system: two synchronised raw frames and what is known
// about the sensors that took them. Sources (replay/, capture/) produce RawPairs through the
// PairSource interface; the pipeline (daemon/) consumes them.
//
// Ownership: a RawPair owns its sample buffers (std::vector); it is moved, never shared,
// from the source to the pipeline stage working on it, so exactly one thread touches it.

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "isp/bayer_format.h"
#include "isp/colour.h"
#include "isp/colour_tuning.h"
#include "isp/lens_shading.h"
#include "isp/noise.h"
#include "isp/sensor_area.h"
#include "isp/source_stats.h"
#include "isp/stereo_rig.h"

namespace stereoisp {

// Static properties of the rig, fixed for the life of a source.
struct SensorInfo {
    unsigned width = 0;   // pixels, both sensors
    unsigned height = 0;
    BayerFormat format;
    unsigned blackLevel = 0;
    unsigned whiteLevel = 65535;
    NoiseParams noise;          // of the normalised signal; the primary camera's
    // The secondary camera's, when it differs (a noisier unit, `stereoisp noise`'s two fits):
    // the fusion then weighs the views by their noise.
    std::optional<NoiseParams> secondaryNoise;
    float maxDisparity = 0.f;   // search range hint in pixels, 0 = unknown
    std::optional<StereoRig> rig;  // set when the frames are not rectified (isp/rectification.h)
    // Set when the samples are linear light (a sensor, PROTOCOL section 6), not the paper's
    // mosaicked sRGB: the colour stages to apply after restoration.
    std::optional<ColourMetadata> colour;
    // Linear raw: the lenses' shading gains when the source knows them (a recording's header,
    // from a DNG's GainMap or `stereoisp shading`); stereoispd applies the primary's.
    std::optional<LensShading> lensShading;
    std::optional<LensShading> secondaryLensShading;
    // Linear raw: the sensor's colour by light when the source knows it (a recording's header, a
    // rig's --tuning): the restorer takes the matrix for each frame's light.
    std::optional<ColourTuning> colourTuning;
    // Where the primary's frames lie on its sensor, when the source knows (a sensor sub-device's
    // crop, libcamera's ScalerCropMaximum, a recording's header): maps whole-array tables onto them.
    std::optional<SensorArea> sensorArea;
};

struct Timestamp {
    int64_t monotonicNs = 0;
    int64_t wallNs = 0;
};

// Sensor settings a frame was taken with, as the camera reported them; 0 = not reported.
struct FrameControls {
    double exposureUs = 0;
    double analogueGain = 0;
};

struct RawFrame {
    std::vector<uint16_t> samples;  // width * height, row-major, unpacked
    Timestamp captured;
    uint64_t sensorSequence = 0;    // the driver's frame counter (gaps = frames it dropped)
    FrameControls controls;
};

// Clean references of synthesised recordings, for scoring; empty for real sensors.
struct PairTruth {
    cv::Mat primaryRgb;  // CV_8UC3, RGB channel order
    cv::Mat disparity;   // CV_32FC1, non-finite where unknown
};

struct RawPair {
    uint64_t sequence = 0;
    RawFrame primary;
    RawFrame secondary;
    int64_t acquiredNs = 0;  // monotonic instant the pair entered the pipeline
    std::optional<PairTruth> truth;
    std::string scene;
    std::optional<NoiseParams> noise;  // this pair's noise when it differs from the sensor's
    // The secondary's own for this pair, where it does not follow `noise` in the sensor's ratio.
    std::optional<NoiseParams> secondaryNoise;
};

// The secondary camera's noise for `pair`: the pair's own where it has one, else, when the
// sensor has a model for the secondary, that model carried along in the primary's ratio by the
// pair's own noise (the rig's exposure moved); empty: the primary's.
inline std::optional<NoiseParams> secondaryNoiseOf(const SensorInfo& sensor, const RawPair& pair) {
    if (pair.secondaryNoise) return pair.secondaryNoise;
    if (!sensor.secondaryNoise) return std::nullopt;
    if (!pair.noise) return sensor.secondaryNoise;
    return noiseFollowing(*sensor.secondaryNoise, sensor.noise, *pair.noise);
}

// A source of synchronised raw pairs. next() blocks until a pair is ready; it returns
// nullopt at the end of the stream or once stop() was called. stop() may be called from any
// thread; every other method belongs to the one thread that drives the source.
class PairSource {
public:
    virtual ~PairSource() = default;
    virtual const SensorInfo& sensor() const = 0;
    virtual std::optional<RawPair> next() = 0;
    virtual void stop() = 0;
    // A live source may lose pairs when the pipeline falls behind; a replay must not.
    virtual bool isLive() const = 0;
    // Why the stream ended early (a damaged recording, a lost device); empty if it did not.
    virtual std::string error() const { return {}; }
    virtual std::string describe() const = 0;
    // Camera counters and pair timing; safe from any thread. Empty for sources without cameras.
    virtual SourceStats stats() const { return {}; }
};

}  // namespace stereoisp
