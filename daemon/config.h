#pragma once
// stereoispd's configuration: command-line options, optionally on top of a config file
// (`--config FILE`, lines "key = value" with the option names as keys).

#include <memory>
#include <string>

#include "common/cli.h"
#include "daemon/channel.h"
#include "isp/raw_pair.h"
#include "isp/restorer.h"
#include "isp/stereo_matcher.h"
#include "daemon/sources.h"

namespace stereoisp {

struct DaemonConfig {
    SourceConfig source;                 // replay:FILE, v4l2:A,B or libcamera:ID0,ID1 and their options
    std::string record;                  // also write the raw input to this recording; "" = no
    std::string publish = "tcp://127.0.0.1:5560";
    std::string control;                 // "" = no control endpoint
    std::string curveSecret, curveClients;  // CURVE key files; both or neither
    std::string matcher;                 // "" = sgbm-raw (matcherName)
    bool fillHoles = true;
    std::string restorer = "fused-stereonet";  // without --restorer: restorerForModel, then restorerForSource
    bool restorerNamed = false;                // --restorer was given
    std::string model;                   // weights of the learned restorers; "" = the shipped default
    float maxDisparity = 0;              // 0 = from --min-depth, else the source's hint, else 128
    double minDepth = 0;                 // metres; with a calibrated rig sets the search range
    std::string device = "cpu";
    std::string precision = "auto";  // of the learned restorers: auto, fp32 or bf16
    int selfEnsemble = 1;                // learned restorers averaged over 1, 2, 4 or 8 transposed / flipped copies
    std::string fusionTolerance;         // "T,F,L" (isp/fusion.h); "" = the network's own (fusionOptions)
    unsigned threads = 2;
    std::string drop = "auto";           // auto | never | oldest
    int waitSubscribers = 0;
    double waitTimeoutS = 10;
    bool rgb16 = false;
    int sendHighWaterMark = 16;
    int statsIntervalMs = 1000;
    std::string logLevel = "info";
    std::string frameId = "stereoisp_primary";
    std::string whiteBalance;            // linear raw: "" = the metadata's, "auto", or "R,G,B" gains
    std::string awbModel;                // --white-balance auto: the estimator's file; "" = the shipped one
    int awbPeriod = kDefaultWhiteBalancePeriod;  // --white-balance auto: frames between estimates
    std::string rgbTransfer = "srgb";    // linear raw: "srgb" (gamma and tone) or "linear"
    std::string defectCorrection = "auto";  // auto (linear raw only), on, off
    std::string lensShading;             // linear raw: a lens shading file, "none", or "" = the source's table if any
    bool publishRectified = false;
    bool publishSingle = false;
    bool publishDepth = false;
    bool depthFilled = false;
};

// The option table, shared by --help and by config-file validation.
CommandLine daemonCommandLine();
// Throws UsageError naming the bad option or value.
DaemonConfig parseDaemonConfig(const CommandLine& cli);

// Builders; each throws an error naming what could not be set up.
std::unique_ptr<PairSource> makeSource(const DaemonConfig& config);  // with --record, a recording tee
// --matcher, else sgbm-raw, for every model (the quality networks took sgbm-raw-nlm from session
// 26 until our own matcher beat it with them too, NOTES.md session 28).
std::string matcherName(const DaemonConfig& config);
// The search range: --max-disparity, else what --min-depth needs on the calibrated `rig`, else
// the source's hint, else 128.
std::unique_ptr<StereoMatcher> makeMatcher(const DaemonConfig& config, const SensorInfo& sensor,
                                           const std::optional<StereoRig>& rig);
// The disparity of the nearest point, in whole pixels (16-1024); the matcher rounds it up to
// its own step (32 full-resolution pixels for the raw SGBM, which matches at half size).
float searchRangeForMinDepth(const StereoRig& rig, double minDepth);
// For linear raw (the sensor carries colour metadata) the restorer is wrapped in the colour
// stages; a restorer without a linear-raw path is refused.
std::unique_ptr<Restorer> makeRestorer(const DaemonConfig& config, const SensorInfo& sensor);
// The restorer --model is for, where --restorer is not given: the learned stereo restorer
// (fused-stereonet) with the shipped realtime and quality networks (above the fusion with their
// single networks on val, for about the same time: README), the fusion then the network for a
// single-view network's file, the paper's for a paper network's file.
std::string restorerForModel(const std::string& model);
// Without --restorer, once the source is known: a secondary camera noisier than the primary
// (its own model's variance at a mid-tone above 1.25x the primary's) takes fused-demosaicnet for
// fused-stereonet. The learned stereo restorer was trained on equal cameras and does not see the
// secondary's noise, which the fusion weighs (NOTES.md, session 29). Returns the restorer to run;
// makeRestorer builds that one.
std::string restorerForSource(const DaemonConfig& config, const SensorInfo& sensor);
// Whether the named restorer runs a network (and so has a --model, and runs on CUDA).
bool isLearnedRestorer(const std::string& restorer);
// The fused-* restorers: they average the warped view into the primary (isp/fusion.h) first.
bool fusesViews(const std::string& restorer);
// The shipped weights for a learned restorer and the domain of the samples (linear raw or
// the paper's sRGB mosaics), from modelDirectory().
std::string defaultModel(const std::string& restorer, bool linearRaw);
// The weights --model names: "" or "realtime" = the shipped default for the domain, "quality" =
// the shipped quality network for the domain (single-view restorers only), else a file. Throws UsageError for a name
// without such a network.
std::string modelPath(const DaemonConfig& config, bool linearRaw);
// The fusion's agreement tests chosen on train for a shipped network, known by its file name
// (the quality networks test more strictly: a stronger denoiser keeps more of what a looser
// test lets through); isp/fusion.h's defaults for any other.
FusionOptions networkFusionOptions(const std::string& modelFile);
// The daemon's: --fusion-tolerance, else the learned restorer's network's, else the defaults.
FusionOptions fusionOptions(const DaemonConfig& config);
// PREFIX/share/stereoisp/models beside an installed stereoispd or stereoisp, else the source
// tree's models/weights (STEREOISP_MODEL_DIR, set at build time).
std::string modelDirectory();
// The shipped automatic white balance (--white-balance auto; fitted by `stereoisp fit-awb`).
std::string whiteBalanceModelPath();
// The shipped estimator fitted to the sensor of a tuning file (awb_<sensor>.awb beside the
// others, by the file's name: imx219.json -> awb_imx219.awb), "" when none was shipped.
std::string sensorWhiteBalanceModelPath(const std::string& tuningFile);
Overflow overflowPolicy(const DaemonConfig& config, const PairSource& source);
// Whether hot and dead samples are corrected at ingest: --defect-correction, where auto means
// for sensors' linear raw (the paper's synthesised sRGB mosaics have no defects).
bool correctsDefects(const DaemonConfig& config, const SensorInfo& sensor);

}  // namespace stereoisp
