#pragma once
// LibTorch side of DemosaicNet, shared by demosaicnet.cpp and trainer.cpp only.

#include <optional>
#include <string>

#include <torch/torch.h>

#include "models/demosaicnet.h"

namespace stereoisp::models {

struct DemosaicNetModuleImpl : torch::nn::Module {
    explicit DemosaicNetModuleImpl(const Architecture& architecture);
    torch::Tensor forward(const torch::Tensor& input);

    Architecture architecture;
    torch::nn::Sequential trunk;  // half resolution: conv (+BN) + ReLU ..., last conv to 12 / 24
    torch::nn::Sequential full;   // full resolution: conv (+BN) + ReLU, 1x1 to RGB
};
TORCH_MODULE(DemosaicNetModule);

// The masked mosaic (3 x 2h x 2w, zeros where not sampled) of 4 RGGB planes.
torch::Tensor maskedMosaicFromPlanes(const torch::Tensor& planes);

// An eval-mode copy with BatchNorms folded into the preceding convolutions.
DemosaicNetModule foldBatchNorms(DemosaicNetModule& source, const std::string& device);

struct DemosaicNet::Impl {
    DemosaicNetModule module{nullptr};
    std::optional<DemosaicNetModule> folded;
    std::string device = "cpu";
};

}  // namespace stereoisp::models
