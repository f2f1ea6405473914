// The U-Net topology of models/demosaicnet.h: the packed RGGB planes at `scales`
// resolutions, skip connections added (not concatenated, to halve the cost of the decoder),
// the noise plane average-pooled into every scale, output a correction to bilinear.
#include <cmath>

#include "models/demosaicnet_impl.h"

namespace stereoisp::models {
namespace {

namespace nn = torch::nn;

nn::Conv2d conv3(int in, int out, int stride = 1) {
    return nn::Conv2d(nn::Conv2dOptions(in, out, 3).stride(stride).padding(1));
}

struct PackedUNet : RestorationModule {
    explicit PackedUNet(const Architecture& a) : RestorationModule(a) {
        const int noisePlane = a.kind == Architecture::Kind::Single ? 4 : 8;
        noisePlane_ = noisePlane;
        encoders.push_back(register_module("enc0", nn::Sequential(conv3(a.inputPlanes(), a.width), nn::ReLU(),
                                                                   conv3(a.width, a.width), nn::ReLU())));
        for (int l = 1; l < a.scales; ++l) {
            const int c = a.width << l, above = a.width << (l - 1);
            encoders.push_back(register_module("enc" + std::to_string(l),
                                               nn::Sequential(conv3(above + 1, c, 2), nn::ReLU(), conv3(c, c), nn::ReLU())));
            ups.push_back(register_module("up" + std::to_string(l),
                                          nn::ConvTranspose2d(nn::ConvTranspose2dOptions(c, above, 2).stride(2))));
            decoders.push_back(register_module("dec" + std::to_string(l), nn::Sequential(conv3(above, above), nn::ReLU())));
        }
        head = register_module("head", conv3(a.width, 12));
        bilinear = register_buffer("bilinear", packedBilinearKernel());
    }

    // Bilinear demosaic as a fixed 3x3 convolution from the 4 packed planes to the 12
    // channels pixel_shuffle spreads (c * 4 + 2i + j = colour c at sub-position (i, j)), so
    // it costs no full-resolution pass.
    static torch::Tensor packedBilinearKernel() {
        const float rb[3][3] = {{0.25f, 0.5f, 0.25f}, {0.5f, 1.f, 0.5f}, {0.25f, 0.5f, 0.25f}};
        const float g[3][3] = {{0.f, 0.25f, 0.f}, {0.25f, 1.f, 0.25f}, {0.f, 0.25f, 0.f}};
        const int planeColour[4] = {0, 1, 1, 2};  // R, Gr, Gb, B
        auto kernel = torch::zeros({12, 4, 3, 3});
        auto k = kernel.accessor<float, 4>();
        for (int c = 0; c < 3; ++c)
            for (int i = 0; i < 2; ++i)
                for (int j = 0; j < 2; ++j)
                    for (int dy = -1; dy <= 1; ++dy)
                        for (int dx = -1; dx <= 1; ++dx) {
                            const int y = i + dy, x = j + dx;  // full-resolution offset within the block grid
                            const int plane = 2 * ((y % 2 + 2) % 2) + (x % 2 + 2) % 2;
                            if (planeColour[plane] != c) continue;
                            const int packedY = (y >= 0 ? y / 2 : -1), packedX = (x >= 0 ? x / 2 : -1);
                            k[c * 4 + 2 * i + j][plane][packedY + 1][packedX + 1] +=
                                (c == 1 ? g : rb)[dy + 1][dx + 1];
                        }
        return kernel;
    }

    torch::Tensor forward(const torch::Tensor& input) override {
        // Every scale halves the size: pad the packed planes to a multiple (replicate keeps
        // the CFA phase since whole packed pixels are repeated), crop at the end.
        const int64_t multiple = int64_t{1} << (architecture.scales - 1);
        const int64_t h = input.size(2), w = input.size(3);
        const int64_t padH = (multiple - h % multiple) % multiple, padW = (multiple - w % multiple) % multiple;
        const torch::Tensor padded = padH || padW ? torch::replication_pad2d(input, {0, padW, 0, padH}) : input;
        // The bilinear base in the input's precision (float), the correction in the weights'
        // (bfloat16 for fast inference): reduced precision only touches the small residual.
        const torch::Tensor x = padded.to(head->weight.scalar_type());
        torch::Tensor noise = x.narrow(1, noisePlane_, 1);
        std::vector<torch::Tensor> skips;
        torch::Tensor features = encoders[0]->forward(x);
        for (std::size_t l = 1; l < encoders.size(); ++l) {
            skips.push_back(features);
            features = encoders[l]->forward(torch::cat({features, noise}, 1));
            noise = torch::avg_pool2d(noise, 2);
        }
        for (std::size_t l = encoders.size() - 1; l >= 1; --l) {
            features = torch::relu(upsample(l - 1, features) + skips[l - 1]);
            features = decoders[l - 1]->forward(features);
        }
        const torch::Tensor base = torch::conv2d(padded.narrow(1, 0, 4), bilinear.to(padded.scalar_type()), {}, 1, 1);
        torch::Tensor rgb = torch::pixel_shuffle(head->forward(features).to(padded.scalar_type()) + base, 2);
        if (padH || padW) rgb = rgb.narrow(2, 0, 2 * h).narrow(3, 0, 2 * w);
        return rgb;
    }

    // The 2x2 stride-2 transposed convolution as what it is, a 1x1 convolution to four
    // sub-positions and a pixel shuffle: the same weights, and a path LibTorch 1.13 runs in
    // bfloat16 channels-last (its transposed convolution there fails on a shape check).
    torch::Tensor upsample(std::size_t index, const torch::Tensor& features) {
        const auto& up = ups[index];
        const torch::Tensor& w = up->weight;  // [in, out, 2, 2]
        const torch::Tensor weight = w.permute({1, 2, 3, 0}).reshape({w.size(1) * 4, w.size(0), 1, 1});
        const torch::Tensor bias = up->bias.repeat_interleave(4);
        return torch::pixel_shuffle(torch::conv2d(features, weight.contiguous(features.suggest_memory_format()), bias), 2);
    }

    std::shared_ptr<RestorationModule> inferenceCopy(const std::string& device) override {
        // No batch norms: a plain copy (so that its precision and layout can change).
        auto copy = std::make_shared<PackedUNet>(architecture);
        torch::NoGradGuard noGrad;
        auto to = copy->parameters(), from = parameters();
        for (std::size_t i = 0; i < to.size(); ++i) to[i].copy_(from[i]);
        copy->to(torch::Device(device));
        copy->eval();
        return copy;
    }

    std::vector<nn::Sequential> encoders, decoders;
    std::vector<nn::ConvTranspose2d> ups;
    nn::Conv2d head{nullptr};
    torch::Tensor bilinear;
    int noisePlane_ = 4;
};

}  // namespace

std::shared_ptr<RestorationModule> makePackedUNet(const Architecture& architecture) {
    return std::make_shared<PackedUNet>(architecture);
}

}  // namespace stereoisp::models
