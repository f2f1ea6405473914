#include "daemon/sources.h"

#include <cmath>
#include <filesystem>
#include <optional>
#include <sstream>

#include "capture/sensor_gain_law.h"
#include "capture/v4l2_camera.h"
#include "isp/calibration_file.h"
#ifdef STEREOISP_WITH_LIBCAMERA
#include "capture/libcamera_camera.h"
#endif

namespace stereoisp {
namespace {

// "A,B" as its two non-empty items; nullopt for anything else.
std::optional<std::pair<std::string, std::string>> twoItems(const std::string& list) {
    const auto comma = list.find(',');
    if (comma == std::string::npos || comma == 0 || comma + 1 == list.size() ||
        list.find(',', comma + 1) != std::string::npos)
        return std::nullopt;
    return std::pair{list.substr(0, comma), list.substr(comma + 1)};
}

std::pair<std::string, std::string> splitPair(const std::string& spec, const std::string& kind) {
    const auto pair = twoItems(spec.substr(kind.size() + 1));
    if (!pair) throw UsageError(kind + " source needs two cameras: " + kind + ":PRIMARY,SECONDARY, got '" + spec + "'");
    return *pair;
}

bool startsWith(const std::string& text, const std::string& prefix) { return text.rfind(prefix, 0) == 0; }

}  // namespace

std::vector<OptionSpec> sourceOptionSpecs() {
    return {
        {"source", "SOURCE", "replay:FILE, v4l2:/dev/videoA,/dev/videoB or libcamera:ID0,ID1 (ids or indexes as `cam -l` prints)"},
        {"rate", "RATE", "replay pacing: recorded, max, or frames per second"},
        {"loop", "", "replay: start over at the end"},
        {"width", "W", "cameras: frame width (default 1280)"},
        {"height", "H", "cameras: frame height (default 720)"},
        {"format", "FMT", "cameras: Bayer format, e.g. RGGB10, BGGR8, GRBG12P (CSI-2 packed) (default RGGB10)"},
        {"fps", "F", "cameras: frame rate to ask for (default 30; 0 = the driver's)"},
        {"exposure-us", "US", "cameras: fixed exposure time (turns the rig's auto exposure off)"},
        {"analogue-gain", "G", "cameras: fixed analogue gain; libcamera: a multiplier, v4l2: the driver's gain value (a "
                                       "multiplier with --v4l2-gain-law)"},
        {"auto-exposure", "MODE", "cameras: auto (default: one loop drives both cameras alike where both can be "
                                  "driven and no fixed exposure or gain is given), on (required), off (each camera "
                                  "as it is; libcamera: its own AE per camera)"},
        {"ae-target", "L", "auto exposure: mean raw level to reach, 0 black to 1 white (default 0.15)"},
        {"ae-max-exposure-us", "US", "auto exposure: longest exposure time, e.g. against motion blur (default: "
                                     "the camera's, libcamera: one frame period)"},
        {"ae-max-gain", "G", "auto exposure: highest analogue gain, a multiplier (default: the camera's)"},
        {"ae-settle-frames", "N", "auto exposure: frames a new setting takes to reach the frames (default 3)"},
        {"ae-metering", "MODE", "auto exposure: where the mean level is taken: average (default: the whole frame), "
                                "centre (weighted 3 / 2 / 1 from the centre out, libcamera's default) or spot (the "
                                "centre's tenth); the highlights are always the whole frame's"},
        {"ae-flicker", "HZ", "auto exposure: the mains frequency whose lamps' flicker to avoid, 50 or 60 (exposures of "
                             "a flicker period or more become whole periods, the gain making up the rest), or off "
                             "(default)"},
        {"v4l2-gain-unity", "N", "v4l2 auto exposure: the gain control's value for unity gain, its values taken as "
                                 "linear in gain (default: the control's default value)"},
        {"v4l2-gain-law", "SENSOR", "v4l2: the sensor whose analogue-gain law the gain control follows (" +
                                        SensorGainLaw::knownSensors() + ", or linear); --analogue-gain is then a "
                                        "multiplier (default: the --tuning sensor's, else the control sub-device's "
                                        "sensor where its name is known, else linear)"},
        {"v4l2-controls", "SUBDEV_A,SUBDEV_B", "v4l2: the sensors' sub-devices (/dev/v4l-subdevN) holding their exposure "
                                               "and gain controls, on media-controller boards (Raspberry Pi 5, RK3588, "
                                               "i.MX8) whose video nodes have none (default: the sensor the media graph "
                                               "has behind each video node; `stereoisp devices` shows it); stereoispd "
                                               "also sets their mode (pad format) to --width x --height and reads its "
                                               "crop on the sensor"},
        {"v4l2-pipeline", "MODE", "v4l2 on media-controller boards: auto (default: enable the links from each sensor "
                                  "to its video node and set the receivers' pads to the sensor's mode, as libcamera's "
                                  "simple pipeline handler does) or off (leave the pipeline as media-ctl set it)"},
        {"noise-gain", "G", "cameras: the analogue gain (multiplier) at which --noise-a and --noise-b were measured; "
                            "with auto exposure each pair's noise follows its gain (default 1)"},
        {"noise-b-post", "B", "cameras: the part of --noise-b from after the gain stage, which the gain does not "
                              "amplify (`stereoisp noise` on captures at several gains measures it; default 0: all "
                              "of it scales with the gain)"},
        {"buffers", "N", "cameras: capture buffers per camera (default 4)"},
        {"sync", "MODE", "cameras: pair by timestamp (default) or by sequence (hardware-triggered sensors)"},
        {"max-skew-ms", "MS", "cameras: largest capture-time difference within a pair (default half a frame period)"},
        {"black-level", "N", "cameras: black level (default 64)"},
        {"white-level", "N", "cameras: white level (default 1023)"},
        {"noise-a", "A", "cameras: shot-noise gain a of variance a*x+b (default: the --tuning file's rpi.noise profile, "
                         "else 0; see `stereoisp noise`)"},
        {"noise-b", "B", "cameras: read-noise variance b (default: the --tuning file's, else 0)"},
        {"noise-secondary-a", "A", "cameras: the secondary camera's own a, where `stereoisp noise` found its noise "
                                   "differs from the primary's (the fusion then weighs the views by their noise; "
                                   "default: --noise-a)"},
        {"noise-secondary-b", "B", "cameras: the secondary camera's own b (default: --noise-b)"},
        {"noise-secondary-b-post", "B", "cameras: the part of the secondary's b from after the gain stage, where "
                                        "`stereoisp noise` fitted its captures at several gains (default: the primary's "
                                        "share, --noise-b-post / --noise-b)"},
        {"colour-matrix", "M00,...,M22", "cameras: the samples are linear light; this 3x3 matrix (row-major) takes "
                                         "white-balanced camera RGB to linear sRGB (e.g. a DNG's or the sensor vendor's); "
                                         "white balance with --white-balance"},
        {"tuning", "SENSOR|FILE", "the sensor's colour tuning: a libcamera Raspberry Pi tuning file or the name of one "
                                  "Debian's libcamera-ipa installs (imx219, imx477, ov5647, ...): the samples are linear "
                                  "light, the colour matrix follows the light's colour temperature, the black level "
                                  "defaults to the file's"},
        {"calibration", "FILE[,FILE]", "the rig's calibration: an OpenCV stereo file (M1 D1 M2 D2 R T) or a ROS "
                                       "camera_info pair LEFT,RIGHT; frames are rectified through it (default: a "
                                       "recording's own, else the pair is taken as rectified)"},
    };
}

SourceConfig parseSourceConfig(const CommandLine& cli, const std::string& replayRateDefault) {
    SourceConfig config;
    config.spec = cli.get("source");
    if (config.spec.empty())
        throw UsageError("--source is required (replay:FILE, v4l2:PRIMARY,SECONDARY or libcamera:ID0,ID1)");
    if (!startsWith(config.spec, "replay:") && !startsWith(config.spec, "v4l2:") && !startsWith(config.spec, "libcamera:"))
        throw cli.error("source", "unknown source '" + config.spec + "' (expected replay:FILE, v4l2:PRIMARY,SECONDARY or libcamera:ID0,ID1)");
    const auto rate = parseReplayRate(cli.get("rate", replayRateDefault), config.replay.fps);
    if (!rate) throw cli.error("rate", "--rate must be recorded, max or a frame rate, got '" + cli.get("rate") + "'");
    config.replay.rate = *rate;
    config.replay.loop = cli.getBool("loop");
    config.width = static_cast<unsigned>(cli.getInteger("width", config.width, 2, 16384));
    config.height = static_cast<unsigned>(cli.getInteger("height", config.height, 2, 16384));
    if (config.width % 2 || config.height % 2) throw cli.error(cli.has("width") ? "width" : "height", "--width and --height must be even (whole 2x2 Bayer tiles)");
    config.format = cli.get("format", config.format);
    const auto format = BayerFormat::fromString(config.format);
    if (!format) throw cli.error("format", "unknown Bayer format '" + config.format + "' (e.g. RGGB10, BGGR12, GRBG10P)");
    if (cli.has("tuning")) {
        try {
            config.tuning = readRaspberryPiTuning(findTuningFile(cli.get("tuning")));
        } catch (const TuningError& e) {
            throw cli.error("tuning", std::string("--tuning: ") + e.what());
        }
        if (config.tuning->blackLevel)  // the files count in 16 bits
            config.blackLevel = static_cast<unsigned>(std::lround(*config.tuning->blackLevel * (1u << format->bitDepth())));
    }
    config.blackLevel = static_cast<unsigned>(cli.getInteger("black-level", config.blackLevel, 0, 65535));
    config.whiteLevel = static_cast<unsigned>(cli.getInteger("white-level", config.whiteLevel, 1, 65535));
    if (config.whiteLevel <= config.blackLevel || config.whiteLevel >= (1u << format->bitDepth()))
        throw cli.error("white-level", "--white-level " + std::to_string(config.whiteLevel) + " must exceed --black-level " +
                         std::to_string(config.blackLevel) + " and fit " + std::to_string(format->bitDepth()) + " bits");
    config.noise.a = cli.getNumber("noise-a", 0, 0, 1);
    config.noise.b = cli.getNumber("noise-b", 0, 0, 1);
    // A tuned sensor's noise profile where the rig's noise was not measured: a start, not a
    // calibration; the source scales it to the mode's binning once it knows the crop.
    if (config.tuning && config.tuning->noise && !cli.has("noise-a") && !cli.has("noise-b")) {
        config.noise = *config.tuning->noise;
        config.pairing.noiseAtFullResolution = true;
    }
    const char* secondaryKey = cli.has("noise-secondary-a")   ? "noise-secondary-a"
                               : cli.has("noise-secondary-b") ? "noise-secondary-b"
                               : cli.has("noise-secondary-b-post") ? "noise-secondary-b-post"
                                                                   : nullptr;
    if (secondaryKey) {
        // Measured against a measured primary: a tuning's profile is scaled to the mode, this is not.
        if (!cli.has("noise-a") && !cli.has("noise-b"))
            throw cli.error(secondaryKey, "--noise-secondary-a / -b go with the primary's measured --noise-a / --noise-b "
                                          "(`stereoisp noise` prints all four)");
        config.secondaryNoise = NoiseParams{cli.getNumber("noise-secondary-a", config.noise.a, 0, 1),
                                            cli.getNumber("noise-secondary-b", config.noise.b, 0, 1)};
    }
    config.camera.width = config.width;
    config.camera.height = config.height;
    config.camera.format = *format;
    config.camera.fps = cli.getNumber("fps", 30, 0, 1000);
    config.camera.exposureUs = cli.getNumber("exposure-us", 0, 0, 1e8);
    config.camera.analogueGain = cli.getNumber("analogue-gain", 0, 0, 1e6);
    config.camera.buffers = static_cast<unsigned>(cli.getInteger("buffers", 4, 2, 32));
    RigExposureOptions& exposure = config.pairing.exposure;
    const std::string mode = cli.get("auto-exposure", "auto");
    if (mode != "auto" && mode != "on" && mode != "off")
        throw cli.error("auto-exposure", "--auto-exposure must be auto, on or off, got '" + mode + "'");
    const bool fixed = config.camera.exposureUs > 0 || config.camera.analogueGain > 0;
    if (mode == "on" && fixed)
        throw cli.error("auto-exposure", "--auto-exposure on sets exposure and gain itself: drop --exposure-us and "
                                         "--analogue-gain, or use --auto-exposure off");
    exposure.mode = mode == "on"                ? RigExposureOptions::Mode::Required
                    : mode == "auto" && !fixed ? RigExposureOptions::Mode::Auto
                                               : RigExposureOptions::Mode::Off;
    exposure.loop.targetLevel = cli.getNumber("ae-target", exposure.loop.targetLevel, 0.01, 0.8);
    exposure.loop.maxExposureUs = cli.getNumber("ae-max-exposure-us", 0, 1, 1e8);
    exposure.loop.maxGain = cli.getNumber("ae-max-gain", 0, 1, 1e4);
    exposure.loop.settleFrames = static_cast<unsigned>(cli.getInteger("ae-settle-frames", exposure.loop.settleFrames, 0, 30));
    const std::string metering = cli.get("ae-metering", "average");
    if (metering == "average") exposure.loop.metering = Metering::Average;
    else if (metering == "centre" || metering == "center") exposure.loop.metering = Metering::CentreWeighted;
    else if (metering == "spot") exposure.loop.metering = Metering::Spot;
    else throw cli.error("ae-metering", "--ae-metering must be average, centre or spot, got '" + metering + "'");
    const std::string flicker = cli.get("ae-flicker", "off");
    if (flicker != "off" && flicker != "50" && flicker != "60")
        throw cli.error("ae-flicker", "--ae-flicker must be 50, 60 or off, got '" + flicker + "'");
    if (flicker != "off") exposure.loop.flickerPeriodUs = 1e6 / (2 * std::stod(flicker));
    exposure.noiseGain = cli.getNumber("noise-gain", 1, 1e-3, 1e4);
    exposure.noiseReadAfterGain = cli.getNumber("noise-b-post", 0, 0, 1);
    if (exposure.noiseReadAfterGain > config.noise.b)
        throw cli.error("noise-b-post", "--noise-b-post is part of --noise-b and cannot exceed it (" +
                                            std::to_string(config.noise.b) + ")");
    if (cli.has("noise-secondary-b-post")) {
        exposure.secondaryNoiseReadAfterGain = cli.getNumber("noise-secondary-b-post", 0, 0, 1);
        if (*exposure.secondaryNoiseReadAfterGain > config.secondaryNoise->b)
            throw cli.error("noise-secondary-b-post", "--noise-secondary-b-post is part of the secondary's b and cannot "
                                                      "exceed it (" + std::to_string(config.secondaryNoise->b) + ")");
    }
    config.camera.gainUnity = cli.getNumber("v4l2-gain-unity", 0, 1, 1e6);
    // A CSI-2 sensor's gain codes are not linear: its law comes from --v4l2-gain-law, else the
    // sensor --tuning names, else (empty) the name of its control sub-device where it has one.
    const std::string tunedSensor = config.tuning ? std::filesystem::path(config.tuning->source).stem().string() : "";
    const std::string impliedLaw = cli.has("v4l2-gain-unity")            ? "linear"
                                   : SensorGainLaw::forSensor(tunedSensor) ? tunedSensor
                                                                           : "";
    const std::string law = cli.get("v4l2-gain-law", impliedLaw);
    if (!law.empty() && law != "linear" && !SensorGainLaw::forSensor(law))
        throw cli.error("v4l2-gain-law", "--v4l2-gain-law: no gain law known for '" + law + "' (known: " +
                                             SensorGainLaw::knownSensors() + ", or linear)");
    if (law != "linear" && cli.has("v4l2-gain-unity"))
        throw cli.error("v4l2-gain-unity", "--v4l2-gain-unity is for linear gain codes; the " + law +
                                               "'s law fixes its unity code");
    config.camera.gainLaw = law;
    if (cli.has("v4l2-controls")) {
        if (!startsWith(config.spec, "v4l2:"))
            throw cli.error("v4l2-controls", "--v4l2-controls names V4L2 sub-devices; the source is not v4l2:");
        const auto subdevices = twoItems(cli.get("v4l2-controls"));
        if (!subdevices)
            throw cli.error("v4l2-controls", "--v4l2-controls needs the two sensors' sub-devices, PRIMARY,SECONDARY, got '" +
                                                 cli.get("v4l2-controls") + "'");
        config.controlSubdevices = *subdevices;
    }
    const std::string pipeline = cli.get("v4l2-pipeline", "auto");
    if (pipeline != "auto" && pipeline != "off")
        throw cli.error("v4l2-pipeline", "--v4l2-pipeline must be auto or off, got '" + pipeline + "'");
    if (cli.has("v4l2-pipeline") && !startsWith(config.spec, "v4l2:"))
        throw cli.error("v4l2-pipeline", "--v4l2-pipeline configures V4L2 media pipelines; the source is not v4l2:");
    config.camera.configurePipeline = pipeline == "auto";
    config.camera.externalExposure = exposure.mode != RigExposureOptions::Mode::Off;
    const std::string sync = cli.get("sync", "timestamp");
    if (sync != "timestamp" && sync != "sequence") throw cli.error("sync", "--sync must be timestamp or sequence, got '" + sync + "'");
    config.pairing.sync = sync == "timestamp" ? SyncMode::Timestamp : SyncMode::Sequence;
    config.pairing.toleranceNs = static_cast<int64_t>(cli.getNumber("max-skew-ms", 0, 0, 1000) * 1e6);
    config.pairing.fps = config.camera.fps;
    config.calibration = cli.get("calibration");
    if (cli.has("colour-matrix")) {
        cv::Matx33d m;
        std::stringstream list(cli.get("colour-matrix"));
        std::string item;
        int n = 0;
        while (std::getline(list, item, ',')) {
            if (n == 9 || !isPlainDecimal(item)) n = 10;
            else m.val[n++] = std::stod(item);
        }
        if (n != 9 || std::abs(cv::determinant(m)) < 1e-9)
            throw cli.error("colour-matrix", "--colour-matrix must be 9 comma-separated numbers of an invertible matrix, got '" +
                             cli.get("colour-matrix") + "'");
        config.colourMatrix = m;
    }
    if (config.colourMatrix && config.tuning)
        throw cli.error("colour-matrix", "--colour-matrix and --tuning both give the colour matrix: use one");
    return config;
}

std::unique_ptr<PairSource> makeSource(const SourceConfig& config, std::shared_ptr<VideoDevices> devices) {
    if (startsWith(config.spec, "replay:")) return std::make_unique<ReplaySource>(config.spec.substr(7), config.replay);
    SensorInfo sensor;
    sensor.width = config.width;
    sensor.height = config.height;
    sensor.format = config.camera.format;
    sensor.blackLevel = config.blackLevel;
    sensor.whiteLevel = config.whiteLevel;
    sensor.noise = config.noise;
    sensor.secondaryNoise = config.secondaryNoise;
    sensor.maxDisparity = config.maxDisparity;
    if (config.colourMatrix) sensor.colour = ColourMetadata{{1, 1, 1}, *config.colourMatrix, false};
    // The restorer picks the tuning's matrix for each frame's light (daemon/config.cpp).
    if (config.tuning) {
        sensor.colour = ColourMetadata{{1, 1, 1}, config.tuning->matrixAt(kUnknownLightKelvin), false};
        sensor.colourTuning = config.tuning;  // so that a recording of the rig carries it
    }
    if (!config.calibration.empty())
        sensor.rig = readCalibration(config.calibration, {static_cast<int>(sensor.width), static_cast<int>(sensor.height)});
    std::array<CameraOpener, 2> openers;
    if (startsWith(config.spec, "v4l2:")) {
        const auto [primary, secondary] = splitPair(config.spec, "v4l2");
        for (std::size_t i = 0; i < 2; ++i) {
            CameraRequest request = config.camera;
            request.controlSubdevice = i == 0 ? config.controlSubdevices.first : config.controlSubdevices.second;
            openers[i] = [devices, device = i == 0 ? primary : secondary, request] {
                return std::make_unique<V4l2Camera>(devices, device, request);
            };
        }
    } else {
        const auto [primary, secondary] = splitPair(config.spec, "libcamera");
#ifdef STEREOISP_WITH_LIBCAMERA
        auto cameras = LibcameraCameras::start();
        cameras->resolve(primary);  // name what is missing before anything starts
        cameras->resolve(secondary);
        for (std::size_t i = 0; i < 2; ++i)
            openers[i] = [cameras, id = i == 0 ? primary : secondary, request = config.camera] {
                return cameras->open(id, request);
            };
#else
        throw UsageError("this build has no libcamera source (configure with libcamera-dev installed)");
#endif
    }
    return std::make_unique<PairedCameraSource>(sensor, config.spec, std::move(openers), config.pairing);
}

}  // namespace stereoisp
