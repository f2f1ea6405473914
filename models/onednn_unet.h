#pragma once
// The packed U-Net's inference (models/packed_unet.cpp) as oneDNN primitives, for the CPU:
// every convolution carries its ReLU as a post-op, the noise plane's share of a layer is its
// own small convolution that the features' convolution sums onto (no concatenation), and the
// upsampled features are added onto the skip, rectified, in one pass of this file's own.
// LibTorch 1.13 runs the same oneDNN but cannot fuse; its separate ReLU, add, concatenation
// and shuffle passes were a third of the frame time. Torch-free and oneDNN-free header: only
// onednn_unet.cpp includes dnnl.hpp.
//
// Built when the oneDNN headers are there (Debian: libdnnl-dev, the library LibTorch itself
// links); otherwise available() is false and the LibTorch path runs.
//
// Thread rules: one object per thread. infer() runs on `threads` OpenMP threads (LibTorch's
// count, which a stage thread's own OpenMP setting would not follow). Primitives are made for
// the first frame size and remade when it changes; buffers are owned by the object and reused
// every frame.

#include <cstdint>
#include <memory>
#include <vector>

namespace stereoisp::models {

// A convolution's weights as LibTorch holds them, in float: [out, in, k, k] for convolutions,
// [in, out, 2, 2] for the upsampling transposed convolutions.
struct ConvWeights {
    int in = 0, out = 0, kernel = 3, stride = 1;
    std::vector<float> weight, bias;  // bias empty: none
};

// The packed U-Net's layers, in the order packed_unet.cpp runs them.
struct PackedUNetWeights {
    int inputPlanes = 5;  // packed planes of the input (primary, maybe warped view, noise, validity)
    int noisePlane = 4;   // which of them is the noise level, fed to every scale
    std::vector<ConvWeights> encoders;  // two per scale; those of scale >= 1 take the noise as last input
    std::vector<ConvWeights> ups;       // scale l -> l - 1, index l - 1
    std::vector<ConvWeights> decoders;  // index l - 1
    ConvWeights head;                   // width -> 12 packed RGB
    ConvWeights bilinear;               // 4 -> 12, fixed, the base the head corrects (float)
};

class OneDnnUNet {
public:
    // True when built with oneDNN.
    static bool available();

    // bfloat16: activations and weights in bfloat16, the bilinear base and the output in float
    // (as the LibTorch path). Throws ModelError when oneDNN refuses a primitive.
    OneDnnUNet(const PackedUNetWeights& weights, bool bfloat16, int threads);
    ~OneDnnUNet();
    OneDnnUNet(const OneDnnUNet&) = delete;
    OneDnnUNet& operator=(const OneDnnUNet&) = delete;

    // input: inputPlanes x h x w float planes (demosaicnet.h's layout); rgb: 3 x 2h x 2w.
    void infer(const float* input, int halfHeight, int halfWidth, float* rgb);

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace stereoisp::models
