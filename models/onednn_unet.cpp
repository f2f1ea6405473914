#include "models/onednn_unet.h"

#include <cstring>
#include <functional>
#include <string>
#include <unordered_map>
#include <utility>

#include "models/demosaicnet.h"

#ifdef STEREOISP_WITH_ONEDNN
#include <omp.h>

#include <oneapi/dnnl/dnnl.hpp>
#endif

namespace stereoisp::models {

#ifdef STEREOISP_WITH_ONEDNN

namespace {

using Tag = dnnl::memory::format_tag;
using Type = dnnl::memory::data_type;

uint16_t toBfloat16(float value) {
    uint32_t bits;
    std::memcpy(&bits, &value, sizeof bits);
    bits += 0x7fffu + ((bits >> 16) & 1u);  // round to nearest even
    return static_cast<uint16_t>(bits >> 16);
}

float fromBfloat16(uint16_t value) {
    const uint32_t bits = static_cast<uint32_t>(value) << 16;
    float out;
    std::memcpy(&out, &bits, sizeof out);
    return out;
}

float widen(float v) { return v; }
float widen(uint16_t v) { return fromBfloat16(v); }
void narrow(float v, float& to) { to = v; }
void narrow(float v, uint16_t& to) { to = toBfloat16(v); }

// skip = max(0, skip + sub-position values): sub is [h, w, 4c] nhwc with channel (2i + j) * c + o,
// skip [2h, 2w, c]. For each (y, i, x) both j are 2c contiguous values on either side.
template <typename T>
void addSubPositions(const T* sub, T* skip, int c, int h, int w) {
    const std::size_t run = 2 * static_cast<std::size_t>(c);
#pragma omp parallel for
    for (int y = 0; y < h; ++y)
        for (int i = 0; i < 2; ++i) {
            T* skipRow = skip + (2 * static_cast<std::size_t>(y) + i) * 2 * w * c;
            const T* subRow = sub + static_cast<std::size_t>(y) * w * 4 * c + i * run;
            for (int x = 0; x < w; ++x) {
                T* __restrict to = skipRow + x * run;
                const T* __restrict from = subRow + x * 2 * run;
                for (std::size_t k = 0; k < run; ++k) {
                    const float v = widen(to[k]) + widen(from[k]);
                    narrow(v > 0.f ? v : 0.f, to[k]);
                }
            }
        }
}

// One primitive and the memories it reads and writes, or a pass of this file's own.
struct Step {
    dnnl::primitive primitive;
    std::unordered_map<int, dnnl::memory> arguments;
    std::function<void()> custom;
};

// How a convolution's output combines with what its destination holds.
enum class Accumulate { Overwrite, Add };

// The features' share and the noise plane's share of a convolution over [features, noise].
std::pair<ConvWeights, ConvWeights> splitLastInput(const ConvWeights& conv) {
    ConvWeights features = conv, noise = conv;
    features.in = conv.in - 1;
    noise.in = 1;
    features.weight.clear();
    noise.weight.clear();
    const std::size_t taps = static_cast<std::size_t>(conv.kernel) * conv.kernel;
    for (int o = 0; o < conv.out; ++o)
        for (int i = 0; i < conv.in; ++i) {
            const float* from = conv.weight.data() + (static_cast<std::size_t>(o) * conv.in + i) * taps;
            auto& to = i < conv.in - 1 ? features.weight : noise.weight;
            to.insert(to.end(), from, from + taps);
        }
    features.bias.clear();  // the noise convolution runs first and brings the bias
    return {features, noise};
}

}  // namespace

struct OneDnnUNet::Impl {
    Impl(const PackedUNetWeights& w, bool bf16, int threadCount)
        : weights(w), activation(bf16 ? Type::bf16 : Type::f32), threads(threadCount) {}

    dnnl::memory::desc planes(int channels, int height, int width, Type type) const {
        return dnnl::memory::desc({1, channels, height, width}, type, Tag::nhwc);
    }
    dnnl::memory make(const dnnl::memory::desc& desc) { return dnnl::memory(desc, engine); }

    // The weights in the layout the primitive chose, converted once.
    dnnl::memory reorderedWeights(const ConvWeights& conv, const dnnl::memory::desc& wanted) {
        const dnnl::memory::dims dims{conv.out, conv.in, conv.kernel, conv.kernel};
        dnnl::memory user({dims, Type::f32, Tag::oihw}, engine,
                          const_cast<float*>(conv.weight.data()));
        dnnl::memory converted = make(wanted);
        dnnl::reorder(user, converted).execute(stream, user, converted);
        stream.wait();
        return converted;
    }

    dnnl::memory biasMemory(const ConvWeights& conv) {
        dnnl::memory bias = make(dnnl::memory::desc({conv.out}, Type::f32, Tag::x));
        std::memcpy(bias.get_data_handle(), conv.bias.data(), sizeof(float) * conv.bias.size());
        return bias;
    }

    static dnnl::primitive_attr postOps(Accumulate accumulate, bool relu) {
        dnnl::post_ops ops;
        if (accumulate == Accumulate::Add) ops.append_sum(1.f);
        if (relu) ops.append_eltwise(1.f, dnnl::algorithm::eltwise_relu, 0.f, 0.f);
        dnnl::primitive_attr attr;
        attr.set_post_ops(ops);
        return attr;
    }

    // 3x3 (or 1x1) convolution, zero padding, src and dst nhwc.
    void convolution(const ConvWeights& conv, const dnnl::memory& src, const dnnl::memory& dst,
                     Accumulate accumulate, bool relu) {
        const int pad = conv.kernel / 2;
        const Type weightType = src.get_desc().data_type();
        const dnnl::memory::desc weightsAny({conv.out, conv.in, conv.kernel, conv.kernel}, weightType, Tag::any);
        const bool hasBias = !conv.bias.empty();
        const dnnl::memory::desc biasDesc({conv.out}, Type::f32, Tag::x);
        const dnnl::memory::dims strides{conv.stride, conv.stride}, padding{pad, pad};
        const auto kind = dnnl::prop_kind::forward_inference;
        const auto algorithm = dnnl::algorithm::convolution_direct;
        const auto desc = hasBias ? dnnl::convolution_forward::desc(kind, algorithm, src.get_desc(), weightsAny,
                                                                   biasDesc, dst.get_desc(), strides, padding, padding)
                                  : dnnl::convolution_forward::desc(kind, algorithm, src.get_desc(), weightsAny,
                                                                   dst.get_desc(), strides, padding, padding);
        const dnnl::convolution_forward::primitive_desc pd(desc, postOps(accumulate, relu), engine);
        Step step{dnnl::convolution_forward(pd),
                  {{DNNL_ARG_SRC, src}, {DNNL_ARG_WEIGHTS, reorderedWeights(conv, pd.weights_desc())},
                   {DNNL_ARG_DST, dst}},
                  {}};
        if (hasBias) step.arguments.emplace(DNNL_ARG_BIAS, biasMemory(conv));
        steps.push_back(std::move(step));
    }

    // The 2x2 stride-2 transposed convolution, added to dst (the skip) and rectified there: a
    // 1x1 convolution to the four sub-positions (channel (2i + j) * c + o), then one pass that
    // adds each to its place in the skip. oneDNN 2.6's own bfloat16 deconvolution took 25 ms
    // here, and convolutions into strided views fall to its reference code.
    void upsampleOnto(const ConvWeights& up, const dnnl::memory& src, const dnnl::memory& dst) {
        const dnnl::memory::dims dims = src.get_desc().dims();  // {1, in, h, w}
        const int c = up.out, h = static_cast<int>(dims[2]), w = static_cast<int>(dims[3]);
        ConvWeights positions;
        positions.in = up.in;
        positions.out = 4 * c;
        positions.kernel = 1;
        for (int p = 0; p < 4; ++p) {
            positions.bias.insert(positions.bias.end(), up.bias.begin(), up.bias.end());
            for (int o = 0; o < c; ++o)
                for (int n = 0; n < up.in; ++n)
                    positions.weight.push_back(up.weight[(static_cast<std::size_t>(n) * c + o) * 4 + p]);
        }
        dnnl::memory sub = make(planes(4 * c, h, w, activation));
        convolution(positions, src, sub, Accumulate::Overwrite, false);
        Step add;
        add.custom = [this, sub, dst, c, h, w]() {
            if (activation == Type::bf16)
                addSubPositions(static_cast<const uint16_t*>(sub.get_data_handle()),
                                static_cast<uint16_t*>(dst.get_data_handle()), c, h, w);
            else
                addSubPositions(static_cast<const float*>(sub.get_data_handle()),
                                static_cast<float*>(dst.get_data_handle()), c, h, w);
        };
        steps.push_back(std::move(add));
    }

    void averagePool(const dnnl::memory& src, const dnnl::memory& dst) {
        const dnnl::pooling_forward::desc desc(dnnl::prop_kind::forward_inference,
                                               dnnl::algorithm::pooling_avg_exclude_padding, src.get_desc(),
                                               dst.get_desc(), {2, 2}, {2, 2}, {0, 0}, {0, 0});
        steps.push_back(Step{dnnl::pooling_forward(dnnl::pooling_forward::primitive_desc(desc, engine)),
                             {{DNNL_ARG_SRC, src}, {DNNL_ARG_DST, dst}},
                             {}});
    }

    // Primitives and buffers for packed frames of paddedHeight x paddedWidth.
    void build(int paddedHeight, int paddedWidth) {
        steps.clear();
        const int scales = static_cast<int>(weights.encoders.size()) / 2;
        const int width = weights.encoders[0].out;
        auto scaleDesc = [&](int channels, int scale, Type type) {
            return planes(channels, paddedHeight >> scale, paddedWidth >> scale, type);
        };
        input = make(scaleDesc(weights.inputPlanes, 0, activation));
        base = make(scaleDesc(4, 0, Type::f32));
        output = make(scaleDesc(12, 0, Type::f32));
        noise.clear();
        for (int l = 0; l + 1 < scales; ++l) noise.push_back(make(scaleDesc(1, l, activation)));
        for (int l = 1; l + 1 < scales; ++l) averagePool(noise[l - 1], noise[l]);

        // Encoder: skips[l] is scale l's output, which the decoder later adds onto in place.
        std::vector<dnnl::memory> skips;
        dnnl::memory first = make(scaleDesc(width, 0, activation));
        convolution(weights.encoders[0], input, first, Accumulate::Overwrite, true);
        skips.push_back(make(scaleDesc(width, 0, activation)));
        convolution(weights.encoders[1], first, skips[0], Accumulate::Overwrite, true);
        for (int l = 1; l < scales; ++l) {
            const int c = width << l;
            dnnl::memory strided = make(scaleDesc(c, l, activation));
            // No concatenation: the noise plane's share first (with the bias), the features' added.
            const auto [features, noiseShare] = splitLastInput(weights.encoders[2 * l]);
            convolution(noiseShare, noise[l - 1], strided, Accumulate::Overwrite, false);
            convolution(features, skips[l - 1], strided, Accumulate::Add, true);
            skips.push_back(make(scaleDesc(c, l, activation)));
            convolution(weights.encoders[2 * l + 1], strided, skips[l], Accumulate::Overwrite, true);
        }
        // Decoder: up-sample onto the skip (sum + ReLU), then its convolution.
        dnnl::memory features = skips[scales - 1];
        for (int l = scales - 1; l >= 1; --l) {
            upsampleOnto(weights.ups[l - 1], features, skips[l - 1]);
            dnnl::memory decoded = make(scaleDesc(width << (l - 1), l - 1, activation));
            convolution(weights.decoders[l - 1], skips[l - 1], decoded, Accumulate::Overwrite, true);
            features = decoded;
        }
        // The float bilinear base, then the head's correction added onto it.
        convolution(weights.bilinear, base, output, Accumulate::Overwrite, false);
        convolution(weights.head, features, output, Accumulate::Add, false);
        height = paddedHeight;
        widthPadded = paddedWidth;
    }

    // The caller's planes into the network's nhwc input (replicate-padded), the float base's
    // four planes and the noise plane.
    void load(const float* planesIn, int h, int w) {
        const int C = weights.inputPlanes, Hp = height, Wp = widthPadded;
        const std::size_t plane = static_cast<std::size_t>(h) * w;
        float* baseOut = static_cast<float*>(base.get_data_handle());
        const bool bf16 = activation == Type::bf16;
        void* in = input.get_data_handle();
        void* noiseOut = noise.empty() ? nullptr : noise[0].get_data_handle();
#pragma omp parallel for
        for (int y = 0; y < Hp; ++y) {
            const int sy = y < h ? y : h - 1;
            for (int x = 0; x < Wp; ++x) {
                const int sx = x < w ? x : w - 1;
                const std::size_t from = static_cast<std::size_t>(sy) * w + sx;
                const std::size_t to = static_cast<std::size_t>(y) * Wp + x;
                for (int c = 0; c < C; ++c) {
                    const float v = planesIn[c * plane + from];
                    if (bf16)
                        static_cast<uint16_t*>(in)[to * C + c] = toBfloat16(v);
                    else
                        static_cast<float*>(in)[to * C + c] = v;
                }
                for (int c = 0; c < 4; ++c) baseOut[to * 4 + c] = planesIn[c * plane + from];
                if (noiseOut) {
                    const float v = planesIn[weights.noisePlane * plane + from];
                    if (bf16)
                        static_cast<uint16_t*>(noiseOut)[to] = toBfloat16(v);
                    else
                        static_cast<float*>(noiseOut)[to] = v;
                }
            }
        }
    }

    // Packed RGB (channel c * 4 + 2i + j) to planar full-resolution RGB, cropped.
    void store(int h, int w, float* rgb) const {
        const float* packed = static_cast<const float*>(output.get_data_handle());
        const std::size_t W = 2 * static_cast<std::size_t>(w), plane = W * 2 * h;
#pragma omp parallel for
        for (int y = 0; y < h; ++y)
            for (int i = 0; i < 2; ++i)
                for (int c = 0; c < 3; ++c) {
                    float* row = rgb + c * plane + (2 * static_cast<std::size_t>(y) + i) * W;
                    const float* from = packed + static_cast<std::size_t>(y) * widthPadded * 12 + c * 4 + 2 * i;
                    for (int x = 0; x < w; ++x) {
                        row[2 * x] = from[12 * x];
                        row[2 * x + 1] = from[12 * x + 1];
                    }
                }
    }

    void infer(const float* planesIn, int h, int w, float* rgb) {
        // OpenMP's thread count is per calling thread, and oneDNN sizes its work by it when a
        // primitive is made: set before building.
        if (omp_get_max_threads() != threads) omp_set_num_threads(threads);
        const int multiple = 1 << (static_cast<int>(weights.encoders.size()) / 2 - 1);
        const int Hp = (h + multiple - 1) / multiple * multiple, Wp = (w + multiple - 1) / multiple * multiple;
        if (Hp != height || Wp != widthPadded) build(Hp, Wp);
        load(planesIn, h, w);
        for (Step& step : steps) {
            if (step.custom) {
                stream.wait();
                step.custom();
            } else {
                step.primitive.execute(stream, step.arguments);
            }
        }
        stream.wait();
        store(h, w, rgb);
    }

    PackedUNetWeights weights;
    Type activation;
    int threads;
    dnnl::engine engine{dnnl::engine::kind::cpu, 0};
    dnnl::stream stream{engine};
    int height = -1, widthPadded = -1;
    // The steps hold (shared handles to) every intermediate buffer; weights were copied into
    // the primitives' layouts when they were made.
    std::vector<Step> steps;
    dnnl::memory input, base, output;
    std::vector<dnnl::memory> noise;
};

bool OneDnnUNet::available() { return true; }

OneDnnUNet::OneDnnUNet(const PackedUNetWeights& weights, bool bfloat16, int threads) {
    try {
        impl_ = std::make_unique<Impl>(weights, bfloat16, threads > 0 ? threads : 1);
    } catch (const dnnl::error& e) {
        throw ModelError(std::string("oneDNN: ") + e.what());
    }
}

void OneDnnUNet::infer(const float* input, int halfHeight, int halfWidth, float* rgb) {
    if (halfHeight < 1 || halfWidth < 1)
        throw ModelError("network input of " + std::to_string(halfHeight) + "x" + std::to_string(halfWidth) +
                         " packed pixels: nothing to restore");
    try {
        impl_->infer(input, halfHeight, halfWidth, rgb);
    } catch (const dnnl::error& e) {
        throw ModelError(std::string("oneDNN inference: ") + e.what());
    }
}

#else  // built without the oneDNN headers

struct OneDnnUNet::Impl {};
bool OneDnnUNet::available() { return false; }
OneDnnUNet::OneDnnUNet(const PackedUNetWeights&, bool, int) {
    throw ModelError("this build has no oneDNN (install libdnnl-dev and rebuild)");
}
void OneDnnUNet::infer(const float*, int, int, float*) {}

#endif

OneDnnUNet::~OneDnnUNet() = default;

}  // namespace stereoisp::models
