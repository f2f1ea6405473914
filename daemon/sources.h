#pragma once
// Sources of raw pairs by name, for stereoispd and `stereoisp record` alike:
//   replay:FILE                      a recording (.sisp)
//   v4l2:/dev/videoA,/dev/videoB     two V4L2 sensors
//   libcamera:ID0,ID1                two libcamera cameras, by id or by index (`cam -l`)
// One option table gives both programs the same help, validation and defaults.

#include <memory>
#include <string>
#include <vector>

#include "capture/paired_source.h"
#include "capture/video_device.h"
#include "common/cli.h"
#include "isp/colour_tuning.h"
#include "isp/raw_pair.h"
#include "replay/replay_source.h"

namespace stereoisp {

struct SourceConfig {
    std::string spec;  // as above
    ReplayOptions replay;
    // Cameras (v4l2, libcamera)
    unsigned width = 1280, height = 720;
    std::string format = "RGGB10";
    unsigned blackLevel = 64, whiteLevel = 1023;
    NoiseParams noise;
    std::optional<NoiseParams> secondaryNoise;  // the secondary camera's, when it differs
    float maxDisparity = 0;  // search-range hint stored with recordings; 0 = unknown
    std::string calibration; // "FILE" (OpenCV) or "LEFT,RIGHT" (ROS); "" = rectified or the recording's
    std::optional<cv::Matx33d> colourMatrix;  // cameras: linear raw with this camera -> sRGB matrix
    std::optional<ColourTuning> tuning;       // --tuning: the sensor's matrices by colour temperature
    // v4l2: the sensors' sub-devices holding their controls (--v4l2-controls), empty: none.
    std::pair<std::string, std::string> controlSubdevices;
    CameraRequest camera;    // size and format filled from the fields above
    PairingOptions pairing;
};

// The options of the table below, for CommandLine.
std::vector<OptionSpec> sourceOptionSpecs();
// Throws UsageError naming the bad option or value. `replayRateDefault` is "recorded" for
// the daemon, "max" for a copy.
SourceConfig parseSourceConfig(const CommandLine& cli, const std::string& replayRateDefault = "recorded");

// Opens the source; throws UsageError for a malformed spec, CaptureError / RecordingError
// naming the device or file that is missing or refuses the configuration.
std::unique_ptr<PairSource> makeSource(const SourceConfig& config,
                                       std::shared_ptr<VideoDevices> devices = systemVideoDevices());

}  // namespace stereoisp
