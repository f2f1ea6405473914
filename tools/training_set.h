#pragma once
// PROTOCOL.md's train split for colour reconstruction, as the trainers read it.

#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "offline/training_data.h"

namespace stereoisp {

// The CQ100, CBSD68, WED-CDM100 and Urban100-train photos and the left views of the train
// stereo scenes (CV_32FC3 RGB in [0, 1]). The last 8 CBSD68 photos are held out to report
// validation while training (not val-split data, which is never trained or tuned on).
struct TrainingSet {
    std::vector<cv::Mat> train, holdout;
    std::vector<TrainingStereoPair> stereoPairs;  // the same train stereo scenes, both views and truth
    std::vector<std::string> sources;  // what was read, for model cards
};

// Throws std::runtime_error naming a folder that is missing.
TrainingSet loadTrainingSet(const std::filesystem::path& data);

}  // namespace stereoisp
