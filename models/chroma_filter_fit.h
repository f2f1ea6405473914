#pragma once
// The gradient fit of the automatic white balance's histogram filter (isp/white_balance.h
// ChromaFilter; `stereoisp fit-awb` prepares the examples). Plain arrays in and out, so that
// the model code stays LibTorch and the standard library.

#include <array>
#include <vector>

namespace stereoisp::models {

struct ChromaFilterProblem {
    int examples = 0, bins = 0, size = 0;  // histogram bins and filter taps per axis
    std::array<double, 2> origin{};        // log chroma of histogram bin (0, 0)
    double step = 0;                       // log chroma per bin
    std::vector<float> histograms;         // examples x 2 x bins x bins, each histogram summing to 1
    std::vector<float> cueEstimates;       // examples x 2: the cue fit's log gains
    std::vector<float> targets;            // examples x 2: the true log gains
};

struct ChromaFilterFitOptions {
    double smoothness = 1e-3;  // on squared differences of neighbouring filter and bias taps
    int iterations = 400;      // full-batch Adam steps
    double learningRate = 0.05;
};

struct ChromaFilterSolution {
    std::vector<float> filters;  // 2 x size x size, applied to histograms summing to 1
    std::vector<float> bias;     // lights x lights, lights = bins - size + 1
    double cueSigma = 0.1;
};

// Minimises the mean distance (log chroma) between the softmax-weighted light and the truth,
// from zero filters (the cue fit's estimate) and a cue sigma of 0.1. Throws
// std::invalid_argument on inconsistent sizes.
ChromaFilterSolution fitChromaFilter(const ChromaFilterProblem& problem, const ChromaFilterFitOptions& options);

}  // namespace stereoisp::models
