#pragma once
// `stereoisp fit-awb`: fits the automatic white balance (isp/white_balance.h) on the train
// split, unprocessed into random cameras' linear raw as PROTOCOL.md section 6 does, or into one
// real sensor's (`--tuning`: its colour matrices and the lights along its white-point curve).

#include <cstdint>
#include <string>

namespace stereoisp {

struct FitAwbOptions {
    std::string dataDir;   // the shared data folder
    std::string output;    // the model file
    int draws = 6;         // cameras, lights and noise drawn per photo
    uint64_t seed = 1;
    double ridge = 1e-3;   // on the cue weights, not the intercept
    int filterSize = 40;   // taps of the histogram filter per axis; 0: the cue fit alone
    double histogramStep = 0.04;  // log chroma per histogram bin
    double smoothness = 1e-3;
    int iterations = 400;
    std::string tuning;    // a sensor's tuning (name or file): its lights and matrices, not section 6's
    std::string compare;   // also score this model file on the same held-out examples
};

int runFitAwb(const FitAwbOptions& options);

}  // namespace stereoisp
