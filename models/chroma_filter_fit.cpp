#include "models/chroma_filter_fit.h"

#include <cmath>
#include <cstdio>
#include <stdexcept>

#include <torch/torch.h>

namespace stereoisp::models {

ChromaFilterSolution fitChromaFilter(const ChromaFilterProblem& problem, const ChromaFilterFitOptions& options) {
    const int64_t n = problem.examples, bins = problem.bins, size = problem.size, lights = bins - size + 1;
    if (n < 1 || size < 1 || lights < 1 || problem.histograms.size() != static_cast<std::size_t>(n * 2 * bins * bins) ||
        problem.cueEstimates.size() != static_cast<std::size_t>(2 * n) || problem.targets.size() != static_cast<std::size_t>(2 * n))
        throw std::invalid_argument("chroma filter fit: inconsistent sizes");
    // Histograms sum to 1 over many bins; scaled up, the filter taps move at Adam's pace.
    constexpr float kScale = 64;
    const torch::Tensor histograms =
        torch::from_blob(const_cast<float*>(problem.histograms.data()), {n, 2, bins, bins}) * kScale;
    const torch::Tensor cue = torch::from_blob(const_cast<float*>(problem.cueEstimates.data()), {n, 2});
    const torch::Tensor target = torch::from_blob(const_cast<float*>(problem.targets.data()), {n, 2});
    // The light of every output bin (ChromaFilter::lightAt).
    const torch::Tensor index = torch::arange(lights, torch::kFloat) + static_cast<float>(size / 2);
    const torch::Tensor lightRed = (problem.origin[0] + index * problem.step).view({1, lights, 1});
    const torch::Tensor lightBlue = (problem.origin[1] + index * problem.step).view({1, 1, lights});
    const torch::Tensor cueDistance = (lightRed - cue.select(1, 0).view({n, 1, 1})).pow(2) +
                                      (lightBlue - cue.select(1, 1).view({n, 1, 1})).pow(2);

    torch::Tensor filters = torch::zeros({1, 2, size, size}, torch::requires_grad());
    torch::Tensor bias = torch::zeros({lights, lights}, torch::requires_grad());
    torch::Tensor logSigma = torch::full({1}, std::log(0.1), torch::requires_grad());
    torch::optim::Adam optimiser({filters, bias, logSigma}, torch::optim::AdamOptions(options.learningRate));
    auto roughness = [](const torch::Tensor& t) {
        const int64_t d = t.dim();
        return (t.narrow(d - 1, 1, t.size(d - 1) - 1) - t.narrow(d - 1, 0, t.size(d - 1) - 1)).pow(2).sum() +
               (t.narrow(d - 2, 1, t.size(d - 2) - 1) - t.narrow(d - 2, 0, t.size(d - 2) - 1)).pow(2).sum();
    };
    for (int iteration = 0;; ++iteration) {
        optimiser.zero_grad();
        const torch::Tensor score =
            torch::conv2d(histograms, filters).squeeze(1) + bias - cueDistance / (2 * torch::exp(2 * logSigma));
        const torch::Tensor p = torch::softmax(score.view({n, -1}), 1).view({n, lights, lights});
        const torch::Tensor red = (p * lightRed).sum({1, 2}), blue = (p * lightBlue).sum({1, 2});
        const torch::Tensor error =
            torch::sqrt((red - target.select(1, 0)).pow(2) + (blue - target.select(1, 1)).pow(2) + 1e-10).mean();
        if (iteration % 50 == 0 || iteration == options.iterations)
            std::fprintf(stderr, "  filter fit %4d: mean error %.4f (log chroma), cue sigma %.3f\n", iteration,
                         error.item<double>(), std::exp(logSigma.item<double>()));
        if (iteration == options.iterations) break;
        const torch::Tensor loss = error + options.smoothness * (roughness(filters) + roughness(bias));
        loss.backward();
        optimiser.step();
    }
    const torch::NoGradGuard noGrad;
    ChromaFilterSolution solution;
    const torch::Tensor scaled = (filters * kScale).contiguous(), biasValues = bias.contiguous();
    solution.filters.assign(scaled.data_ptr<float>(), scaled.data_ptr<float>() + scaled.numel());
    solution.bias.assign(biasValues.data_ptr<float>(), biasValues.data_ptr<float>() + biasValues.numel());
    solution.cueSigma = std::exp(logSigma.item<double>());
    return solution;
}

}  // namespace stereoisp::models
