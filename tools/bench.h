#pragma once
// `stereoisp bench`: the pipelines side by side in one run on one recording (issue 12):
// frames per second, capture-to-publish latency (as fast as possible and paced like a
// camera), per-stage time, PSNR against the clean view, and for the networks their
// multiply-adds and the rate they reach against the machine's convolution peak.

#include <string>
#include <vector>

namespace stereoisp {

// Frames a run needs at least: the warm-up ones are not counted.
constexpr int kBenchMinimumFrames = 10;

struct BenchOptions {
    std::string scene;                 // a stereo scene folder (any layout datasets/ reads)
    std::vector<std::string> sizes;    // WxH
    std::vector<std::string> pipelines;  // restorer names, "@bf16" for reduced precision
    int frames = 40;
    double pacedFps = 30;              // the paced run's input rate (first size only)
    std::string json, plot;            // outputs, optional
};

int runBench(const BenchOptions& options);

}  // namespace stereoisp
