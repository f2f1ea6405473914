#pragma once
// Training of a DemosaicNet: L2 loss, Adam, checkpoints that resume. Torch-free header.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "models/demosaicnet.h"

namespace stereoisp::models {

// n samples in the network's input layout (see demosaicnet.h) with their RGB targets.
struct TrainingBatch {
    int n = 0, halfHeight = 0, halfWidth = 0;
    std::vector<float> input;   // n x inputPlanes x h x w
    std::vector<float> target;  // n x 3 x 2h x 2w
};

class Trainer {
public:
    // frozenBatchNorm: batch norms normalise with their running statistics while training
    // (and keep them), as at inference. A network made from another (stereoFromSingle) then
    // starts training from exactly the function it was given; batch statistics would not.
    Trainer(DemosaicNet& net, double learningRate, bool frozenBatchNorm = false);
    ~Trainer();

    double step(const TrainingBatch& batch);  // one Adam step; returns the batch's mean squared error
    void setLearningRate(double learningRate);

    // A checkpoint is a folder: weights.sispnet, optimizer.pt and step.txt, written
    // atomically enough that a kill between files leaves the previous step readable.
    void saveCheckpoint(const std::string& folder, int64_t step) const;
    // Returns the step to continue from, or 0 when the folder holds no checkpoint.
    int64_t loadCheckpoint(const std::string& folder);

private:
    struct State;
    DemosaicNet& net_;
    bool frozenBatchNorm_;
    std::unique_ptr<State> state_;
};

void setTorchThreads(int threads);

}  // namespace stereoisp::models
