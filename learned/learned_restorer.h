#pragma once
// Restorers backed by the LibTorch networks of models/: the single-view DemosaicNet, the
// fused restorer (views averaged where they agree, then DemosaicNet with the per-pixel noise
// level that averaging leaves), the paper's Stereo DemosaicNet, and the learned stereo
// restorer (the fusion, the warped view and its validity into one network).

#include <memory>
#include <string>

#include "isp/restorer.h"

namespace stereoisp {

enum class LearnedKind {
    Single,  // "demosaicnet": primary only
    Fused,   // "fused-demosaicnet": fuseViews, then the single-view network
    Stereo,  // "stereo-demosaicnet": both views into Stereo DemosaicNet
    // "fused-stereonet": fuseViews, then a stereo U-Net that also sees the warped view and
    // its validity, to use what the fusion's agreement tests refused (architecture `fused`)
    FusedStereo,
};

// The restorer a weights file is made for, from its header alone: a stereo network as its
// kind (Stereo or FusedStereo), a single-view one fused first (Fused). ModelError naming the
// file where it is missing or not a weights file.
LearnedKind learnedKindOf(const std::string& weights);

// Loads the weights (ModelError naming the file on failure, or when the file's architecture
// does not fit the kind) and places the network on `device` ("cpu" or "cuda"), inferring in
// `precision` ("fp32", "bf16" or "auto": bf16 where the CPU has it natively; models/demosaicnet.h).
std::unique_ptr<Restorer> makeLearnedRestorer(LearnedKind kind, const std::string& weights, const std::string& device,
                                              int threads, const FusionOptions& fusion = {},
                                              const std::string& precision = "fp32");

}  // namespace stereoisp
