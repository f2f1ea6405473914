#pragma once
// `stereoisp train`: trains a DemosaicNet on patches synthesised on the fly.

#include <string>

namespace stereoisp {

struct TrainOptions {
    std::string architecture = "single:D5xW32:F16";
    std::string dataDir;          // the shared data folder
    std::string output;           // weights file; the model card goes beside it (.md)
    std::string checkpoint;       // folder; empty = output + ".ckpt"
    long steps = 20000;
    double minutes = 0;           // stop after this wall time (0 = no limit); resumable
    int batch = 16;
    int patch = 64;
    double learningRate = 1e-4;
    std::string schedule = "constant";  // or "cosine"

    long stage1Steps = 0;         // stereo: steps of stage 1 (primary twice) before stage 2
    uint64_t seed = 1;
    int threads = 2;
    long validateEvery = 500;
    std::string device = "cpu";
    double fusedShare = 0;        // single: share of samples that are fused stereo (fusedStereo)
    double cleanShare = 0.2;      // sRGB-mosaic samples: share of clean patches
    double partialViewShare = 0;  // single: share of averaged-view parts with 1-2 views
    double hardShare = 0;         // single: share of clean patches mined as the hardest of a few
    std::string init;             // start from these weights (fine-tuning); their steps count too
    long initSteps = 0;           // steps the init weights had, for the model card
};

int runTraining(const TrainOptions& options);

}  // namespace stereoisp
