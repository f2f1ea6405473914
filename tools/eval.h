#pragma once
// `stereoisp eval`: PROTOCOL.md v1 sections 2-4 on folders in the public layouts.

#include <optional>
#include <string>
#include <vector>

#include "isp/fusion.h"

namespace stereoisp {

struct EvalOptions {
    std::vector<std::string> inputs;  // stereo folders, or with `imagesOnly` folders of photos
    bool imagesOnly = false;          // section 4: single-view demosaicking benchmark
    std::string condition = "P10";
    std::string cfa = "RGGB";
    std::string json;
    std::string dump;
    std::string split;
    std::vector<std::string> rows;    // empty = every row that can run
    std::string singleWeights;
    std::string stereoWeights;        // optional: the paper's Stereo DemosaicNet, extra rows
    std::string learnedStereoWeights;  // optional: the learned stereo restorer (fused-stereonet), extra rows
    std::string whiteBalanceModel;    // section 6's -awb rows (isp/white_balance.h); empty = the shipped one
    float maxDisparity = 0;           // 0: 1.1 x the largest GT disparity, in multiples of 32
    std::string matcher = "sgbm-raw";
    bool stereoOnly = false;          // section 3 only: no restoration rows, no network
    int threads = 2;
    std::string device = "cpu";
    std::string precision = "fp32";
    int selfEnsemble = 1;             // geometric self-ensemble of the learned restorers: 1, 2, 4 or 8 maps
    std::string calibration;          // un-rectify each scene through this rig, score in native geometry
    int cropWidth = 0, cropHeight = 0;  // centre-crop each scene first (0 = whole scene)
    // Linear conditions: both views seen through a tuning file's lens (rpi.alsc), corrected on
    // the primary; the fused view brought to the primary lens's shading first unless false.
    std::string lens;
    bool lensSecondaryMatched = true;
    // Linear conditions: the secondary camera's noise variance this many times the primary's (a
    // noisier unit); the fusion told of it unless false.
    double secondaryNoise = 1;
    bool secondaryNoiseKnown = true;
    // The agreement tests of the fused rows (isp/fusion.h), e.g. to choose a network's on train;
    // none: each network's own, as the daemon takes them (networkFusionOptions).
    std::optional<FusionOptions> fusion;
};

int runEvaluation(const EvalOptions& options);

}  // namespace stereoisp
