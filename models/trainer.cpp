#include "models/trainer.h"

#include <cmath>
#include <filesystem>
#include <fstream>

#include <torch/torch.h>

#include "models/demosaicnet_impl.h"

namespace stereoisp::models {

struct Trainer::State {
    std::unique_ptr<torch::optim::Adam> optimizer;
};

void setTorchThreads(int threads) {
    if (threads > 0) torch::set_num_threads(threads);
}

Trainer::Trainer(DemosaicNet& net, double learningRate, bool frozenBatchNorm)
    : net_(net), frozenBatchNorm_(frozenBatchNorm), state_(std::make_unique<State>()) {
    state_->optimizer = std::make_unique<torch::optim::Adam>(net.impl().module->parameters(),
                                                             torch::optim::AdamOptions(learningRate));
}

Trainer::~Trainer() = default;

void Trainer::setLearningRate(double learningRate) {
    for (auto& group : state_->optimizer->param_groups())
        static_cast<torch::optim::AdamOptions&>(group.options()).lr(learningRate);
}

double Trainer::step(const TrainingBatch& batch) {
    auto& module = net_.impl().module;
    module->train();
    if (frozenBatchNorm_)
        for (const auto& child : module->modules(false))
            if (auto* norm = child->as<torch::nn::BatchNorm2d>()) norm->eval();
    net_.impl().dropInference();
    const Architecture& a = net_.architecture();
    const torch::Device device(net_.device());
    auto input = torch::from_blob(const_cast<float*>(batch.input.data()),
                                  {batch.n, a.inputPlanes(), batch.halfHeight, batch.halfWidth})
                     .to(device);
    auto target = torch::from_blob(const_cast<float*>(batch.target.data()),
                                   {batch.n, 3, 2 * batch.halfHeight, 2 * batch.halfWidth})
                      .to(device);
    state_->optimizer->zero_grad();
    torch::Tensor output = module->forward(input);
    if (a.domain == Architecture::Domain::LinearRaw) {
        // Linear light: the loss is taken after a gamma 1/2.2 (as the image will be seen), so
        // shadows count as much as highlights; below 0 the curve continues along its tangent
        // at 0 so that negative outputs still get a gradient.
        auto encode = [](const torch::Tensor& x) {
            constexpr double eps = 1e-3, g = 1 / 2.2;
            const double at0 = std::pow(eps, g), slope = g * std::pow(eps, g - 1);
            return torch::where(x > 0, torch::pow(x.clamp_min(0) + eps, g), at0 + slope * x);
        };
        output = encode(output);
        target = encode(target);
    }
    auto loss = torch::mse_loss(output, target);
    loss.backward();
    state_->optimizer->step();
    return loss.item<double>();
}

void Trainer::saveCheckpoint(const std::string& folder, int64_t step) const {
    std::filesystem::create_directories(folder);
    net_.save(folder + "/weights.sispnet");
    torch::save(*state_->optimizer, folder + "/optimizer.pt.tmp");
    std::filesystem::rename(folder + "/optimizer.pt.tmp", folder + "/optimizer.pt");
    {
        std::ofstream out(folder + "/step.txt.tmp");
        out << step << "\n";
    }
    std::filesystem::rename(folder + "/step.txt.tmp", folder + "/step.txt");
}

int64_t Trainer::loadCheckpoint(const std::string& folder) {
    std::ifstream stepFile(folder + "/step.txt");
    int64_t step = 0;
    if (!(stepFile >> step)) return 0;
    DemosaicNet loaded = DemosaicNet::load(folder + "/weights.sispnet");
    if (!(loaded.architecture() == net_.architecture()))
        throw ModelError(folder + ": checkpoint is " + loaded.architecture().describe() + ", training " +
                         net_.architecture().describe());
    {
        torch::NoGradGuard noGrad;
        auto target = net_.impl().module->parameters();
        auto source = loaded.impl().module->parameters();
        for (std::size_t i = 0; i < target.size(); ++i) target[i].copy_(source[i]);
        auto targetBuffers = net_.impl().module->buffers();
        auto sourceBuffers = loaded.impl().module->buffers();
        for (std::size_t i = 0; i < targetBuffers.size(); ++i) targetBuffers[i].copy_(sourceBuffers[i]);
    }
    net_.impl().dropInference();
    if (std::filesystem::exists(folder + "/optimizer.pt")) torch::load(*state_->optimizer, folder + "/optimizer.pt");
    return step;
}

}  // namespace stereoisp::models
