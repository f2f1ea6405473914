// The U-Net topology of models/demosaicnet.h: the packed RGGB planes at `scales`
// resolutions, skip connections added (not concatenated, to halve the cost of the decoder),
// the noise plane average-pooled into every scale, output a correction to bilinear.
#include <cmath>
#include <tuple>
#include <utility>
#include <vector>

#include "models/demosaicnet_impl.h"

namespace stereoisp::models {
namespace {

namespace nn = torch::nn;

nn::Conv2d conv3(int in, int out, int stride = 1) {
    return nn::Conv2d(nn::Conv2dOptions(in, out, 3).stride(stride).padding(1));
}

// In place: a frame's activations are not allocated twice (autograd keeps ReLU's output, which
// is all its backward needs).
nn::ReLU relu() { return nn::ReLU(nn::ReLUOptions(true)); }

// pixel_shuffle for 4 * c channels ordered (2i + j) * c + channel, as the upsampling
// convolutions write them: on a channels-last tensor the shuffle is then a copy of runs of
// 2c contiguous values (LibTorch 1.13's pixel_shuffle gathers single values there, and was
// slower than the convolution it follows). The result is channels-last too.
torch::Tensor depthToSpace(const torch::Tensor& t) {
    const int64_t n = t.size(0), c = t.size(1) / 4, h = t.size(2), w = t.size(3);
    const torch::Tensor nhwc = t.permute({0, 2, 3, 1});  // a view when t is channels-last
    return nhwc.reshape({n, h, w, 2, 2, c})
        .permute({0, 1, 3, 2, 4, 5})
        .contiguous()
        .view({n, 2 * h, 2 * w, c})
        .permute({0, 3, 1, 2});
}

struct PackedUNet : RestorationModule {
    explicit PackedUNet(const Architecture& a) : RestorationModule(a) {
        const int noisePlane = a.kind == Architecture::Kind::Single ? 4 : 8;
        noisePlane_ = noisePlane;
        encoders.push_back(register_module("enc0", nn::Sequential(conv3(a.inputPlanes(), a.width), relu(),
                                                                   conv3(a.width, a.width), relu())));
        for (int l = 1; l < a.scales; ++l) {
            const int c = a.width << l, above = a.width << (l - 1);
            encoders.push_back(register_module("enc" + std::to_string(l),
                                               nn::Sequential(conv3(above + 1, c, 2), relu(), conv3(c, c), relu())));
            ups.push_back(register_module("up" + std::to_string(l),
                                          nn::ConvTranspose2d(nn::ConvTranspose2dOptions(c, above, 2).stride(2))));
            decoders.push_back(register_module("dec" + std::to_string(l), nn::Sequential(conv3(above, above), relu())));
        }
        head = register_module("head", conv3(a.width, 12));
        frozenUps_.resize(ups.size());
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
        const torch::Tensor packed = forwardPacked(input);
        const int64_t n = packed.size(0), h = packed.size(2), w = packed.size(3);
        return colourPlanes(packed).reshape({n, 3, 2 * h, 2 * w});
    }

    // The shuffle to full resolution and the copy to the caller's float buffer in one pass.
    void inferInto(const torch::Tensor& input, float* rgb) override {
        const torch::Tensor packed = forwardPacked(input).to(torch::kCPU);
        const int64_t n = packed.size(0), h = packed.size(2), w = packed.size(3);
        torch::from_blob(rgb, {n, 3, h, 2, w, 2}).copy_(colourPlanes(packed));
    }

    // Packed RGB, 12 channels (c * 4 + 2i + j: colour c at sub-position (i, j)) at the packed
    // planes' resolution, in float: the bilinear base plus the network's correction.
    torch::Tensor forwardPacked(const torch::Tensor& input) {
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
            features = upsample(l - 1, features).add_(skips[l - 1]).relu_();
            features = decoders[l - 1]->forward(features);
        }
        torch::Tensor rgb = torch::conv2d(padded.narrow(1, 0, 4), bilinear.to(padded.scalar_type()), {}, 1, 1);
        rgb.add_(head->forward(features));  // accumulates in the base's float
        if (padH || padW) rgb = rgb.narrow(2, 0, h).narrow(3, 0, w);
        return rgb;
    }

    // [n, 12, h, w] packed RGB as [n, 3, h, 2, w, 2]: full-resolution planes, not yet copied.
    static torch::Tensor colourPlanes(const torch::Tensor& packed) {
        const int64_t n = packed.size(0), h = packed.size(2), w = packed.size(3);
        return packed.view({n, 3, 2, 2, h, w}).permute({0, 1, 4, 2, 5, 3});
    }

    // The 2x2 stride-2 transposed convolution as what it is, a 1x1 convolution to four
    // sub-positions and a pixel shuffle: the same weights, and a path LibTorch 1.13 runs in
    // bfloat16 channels-last (its transposed convolution there fails on a shape check).
    // Output channel (2i + j) * out + o is sub-position (i, j) of channel o (depthToSpace).
    torch::Tensor upsample(std::size_t index, const torch::Tensor& features) {
        const auto& up = ups[index];
        torch::Tensor weight, bias;
        if (frozen_ && frozenUps_[index].first.defined()) {
            std::tie(weight, bias) = frozenUps_[index];
        } else {
            const torch::Tensor& w = up->weight;  // [in, out, 2, 2]
            weight = w.permute({2, 3, 1, 0}).reshape({w.size(1) * 4, w.size(0), 1, 1});
            weight = weight.contiguous(features.suggest_memory_format());
            bias = up->bias.repeat({4});
            if (frozen_) frozenUps_[index] = {weight, bias};  // inference: the weights no longer change
        }
        return depthToSpace(torch::conv2d(features, weight, bias));
    }

    std::unique_ptr<OneDnnUNet> oneDnnCopy(bool bfloat16) override {
        if (!OneDnnUNet::available()) return nullptr;
        auto host = [](const torch::Tensor& t) {
            const torch::Tensor c = t.detach().to(torch::kCPU, torch::kFloat32).contiguous();
            return std::vector<float>(c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
        };
        auto convolution = [&](const nn::Conv2dImpl& conv) {
            ConvWeights w;
            w.out = static_cast<int>(conv.weight.size(0));
            w.in = static_cast<int>(conv.weight.size(1));
            w.kernel = static_cast<int>(conv.weight.size(2));
            w.stride = static_cast<int>((*conv.options.stride())[0]);
            w.weight = host(conv.weight);
            if (conv.bias.defined()) w.bias = host(conv.bias);
            return w;
        };
        auto convolutionsOf = [&](const nn::Sequential& sequence, std::vector<ConvWeights>& to) {
            for (const auto& child : sequence->children())
                if (const auto* conv = child->as<nn::Conv2dImpl>()) to.push_back(convolution(*conv));
        };
        PackedUNetWeights w;
        w.inputPlanes = architecture.inputPlanes();
        w.noisePlane = noisePlane_;
        for (const auto& encoder : encoders) convolutionsOf(encoder, w.encoders);
        for (const auto& decoder : decoders) convolutionsOf(decoder, w.decoders);
        for (const auto& up : ups) {
            ConvWeights u;  // [in, out, 2, 2]
            u.in = static_cast<int>(up->weight.size(0));
            u.out = static_cast<int>(up->weight.size(1));
            u.kernel = 2;
            u.stride = 2;
            u.weight = host(up->weight);
            u.bias = host(up->bias);
            w.ups.push_back(std::move(u));
        }
        w.head = convolution(*head);
        w.bilinear.in = 4;
        w.bilinear.out = 12;
        w.bilinear.weight = host(bilinear);
        return std::make_unique<OneDnnUNet>(w, bfloat16, torch::get_num_threads());
    }

    std::shared_ptr<RestorationModule> inferenceCopy(const std::string& device) override {
        // No batch norms: a plain copy (so that its precision and layout can change).
        auto copy = std::make_shared<PackedUNet>(architecture);
        torch::NoGradGuard noGrad;
        auto to = copy->parameters(), from = parameters();
        for (std::size_t i = 0; i < to.size(); ++i) to[i].copy_(from[i]);
        copy->to(torch::Device(device));
        copy->eval();
        copy->frozen_ = true;
        return copy;
    }

    std::vector<nn::Sequential> encoders, decoders;
    std::vector<nn::ConvTranspose2d> ups;
    nn::Conv2d head{nullptr};
    torch::Tensor bilinear;
    int noisePlane_ = 4;
    // An inference copy's weights are fixed once its precision and layout are set (the first
    // frame): the upsampling weights are rearranged then, not every frame.
    bool frozen_ = false;
    std::vector<std::pair<torch::Tensor, torch::Tensor>> frozenUps_;
};

}  // namespace

std::shared_ptr<RestorationModule> makePackedUNet(const Architecture& architecture) {
    return std::make_shared<PackedUNet>(architecture);
}

}  // namespace stereoisp::models
