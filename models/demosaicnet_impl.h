#pragma once
// LibTorch side of the restoration networks, shared by the translation units of this folder
// only (demosaicnet.cpp, packed_unet.cpp, trainer.cpp).

#include <memory>
#include <string>

#include <torch/torch.h>

#include "models/demosaicnet.h"
#include "models/onednn_unet.h"

namespace stereoisp::models {

// What every network topology offers the wrapper and the trainer.
struct RestorationModule : torch::nn::Module {
    explicit RestorationModule(const Architecture& a) : architecture(a) {}
    virtual torch::Tensor forward(const torch::Tensor& input) = 0;
    // An eval-mode copy for inference on `device` (batch norms folded where there are any).
    virtual std::shared_ptr<RestorationModule> inferenceCopy(const std::string& device) = 0;
    // forward() into `rgb` (float, planar 3 x H x W on the host): one pass from the network's
    // last tensor to the caller's buffer where the topology allows it.
    virtual void inferInto(const torch::Tensor& input, float* rgb) {
        const torch::Tensor y = forward(input);
        torch::from_blob(rgb, y.sizes()).copy_(y);
    }
    // The same network as fused oneDNN primitives (CPU), or null where the topology has none.
    virtual std::unique_ptr<OneDnnUNet> oneDnnCopy(bool bfloat16) { return nullptr; }
    Architecture architecture;
};

// DemosaicNet's flat stack (Gharbi et al.): half-resolution trunk, full-resolution head.
struct DemosaicNetModule : RestorationModule {
    explicit DemosaicNetModule(const Architecture& architecture);
    torch::Tensor forward(const torch::Tensor& input) override;  // in the weights' precision
    std::shared_ptr<RestorationModule> inferenceCopy(const std::string& device) override;
    torch::Tensor forwardIn(const torch::Tensor& input);

    torch::nn::Sequential trunk;  // half resolution: conv (+BN) + ReLU ..., last conv to 12 / 24
    torch::nn::Sequential full;   // full resolution: conv (+BN) + ReLU, 1x1 to RGB
};

// A U-Net on the packed 2x2 planes, residual over a bilinear demosaic (packed_unet.cpp).
std::shared_ptr<RestorationModule> makePackedUNet(const Architecture& architecture);

std::shared_ptr<RestorationModule> makeModule(const Architecture& architecture);

// The masked mosaic (3 x 2h x 2w, zeros where not sampled) of 4 RGGB planes.
torch::Tensor maskedMosaicFromPlanes(const torch::Tensor& planes);

struct DemosaicNet::Impl {
    std::shared_ptr<RestorationModule> module;
    // Made on first infer(), dropped when the weights, device or precision change.
    std::shared_ptr<RestorationModule> inference;
    std::unique_ptr<OneDnnUNet> fused;  // CPU U-Net inference where oneDNN is built in
    bool fusedTried = false;
    std::string device = "cpu";
    Precision precision = Precision::Float32;
    InferenceEngine engine = InferenceEngine::Auto;

    void dropInference() {
        inference.reset();
        fused.reset();
        fusedTried = false;
    }
};

}  // namespace stereoisp::models
