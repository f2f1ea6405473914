#pragma once
// DemosaicNet (Gharbi et al. 2016), Stereo DemosaicNet (StereoISP, section 3.2) and a U-Net
// on the packed Bayer planes, in LibTorch. This header is torch-free: callers pass plain float buffers, so only the two
// translation units of this folder pay LibTorch's compile cost. Builds with LibTorch and the
// standard library alone (CPU or CUDA).
//
// Input layout (NCHW float32, half resolution h x w, full resolution 2h x 2w):
//   single:  R, Gr, Gb, B planes of the primary in RGGB order, then the noise-level plane
//   stereo:  the primary's 4 planes, the warped secondary's 4 planes, the noise-level plane,
//            and with `validity` a plane that is 1 where the warped view is valid
//   stereo with `fused` (the learned stereo restorer): the same, but the first 4 planes are
//            the hand-made fusion's mosaic and the noise plane says how many views it averages
// Output: RGB of the primary, 3 x 2h x 2w.
//
// Topologies: `flat` is DemosaicNet's stack of 3x3 convolutions at half resolution and one
// at full resolution; `unet` sees the packed planes at `scales` resolutions (half, quarter,
// eighth, each twice the channels of the one above, the noise plane fed to every scale) and
// predicts a correction to a bilinear demosaic, so its receptive field grows 2x per scale
// at a quarter of the cost.
//
// Thread rules: a network object is used by one thread at a time.

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace stereoisp::models {

class ModelError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

struct Architecture {
    enum class Kind { Single, Stereo };
    enum class Topology { Flat, UNet };
    // What the network was trained to restore: the paper's gamma-encoded sRGB mosaic, or a
    // sensor's linear raw in its own colour space (not white balanced), output linear camera RGB.
    enum class Domain { SrgbMosaic, LinearRaw };
    Kind kind = Kind::Single;
    Domain domain = Domain::SrgbMosaic;
    Topology topology = Topology::Flat;
    int depth = 5;        // flat: low-resolution conv layers before the last (12 or 24 channel) one
    int width = 32;       // flat: channels of those layers; unet: channels at half resolution
    int fullWidth = 16;   // flat: channels of the full-resolution layer
    int scales = 3;       // unet: resolutions (2..4)
    bool validity = false;  // stereo: extra input plane marking valid warped pixels
    bool fused = false;     // stereo: the primary planes are a fusion of both views (isp/fusion.h)

    int inputPlanes() const;
    std::string describe() const;
    bool operator==(const Architecture& other) const;
};

// "single:D5xW32:F16", "stereo:D15xW128:F16:validity" (flat), "single:U3xW16" (unet),
// "single:U3xW16:linear" (trained on linear raw), "stereo:U3xW16:validity:fused" — the form
// used on command lines.
Architecture parseArchitecture(const std::string& text);
// The architecture a weights file declares in its header, without reading its tensors;
// ModelError naming the file where it is missing or is not a stereoisp weights file.
Architecture readArchitecture(const std::string& path);

// Inference precision. bfloat16 runs the convolutions at twice the rate on CPUs with
// AVX512-BF16 (and on GPUs); the U-Net keeps its bilinear base in float32 either way.
enum class Precision { Float32, BFloat16 };
Precision parsePrecision(const std::string& text);  // "fp32" or "bf16"; ModelError otherwise
// "auto": bf16 on a CPU with native bfloat16 arithmetic (AVX512-BF16 or AMX), else fp32 (GPUs
// too, until measured on one); "fp32" and "bf16" as themselves.
Precision resolvePrecision(const std::string& text, const std::string& device);

// Who runs infer() on the CPU. Auto: the U-Net as fused oneDNN primitives where this build has
// oneDNN (models/onednn_unet.h), LibTorch's modules otherwise; LibTorch: always the modules
// (the reference the fused engine is tested against). GPUs always run LibTorch.
enum class InferenceEngine { Auto, LibTorch };

class DemosaicNet {
public:
    DemosaicNet(const Architecture& architecture, uint64_t seed);
    ~DemosaicNet();
    DemosaicNet(DemosaicNet&&) noexcept;
    DemosaicNet& operator=(DemosaicNet&&) noexcept;

    // Weights file: magic, architecture, checksum, tensors. A missing, corrupt or
    // mismatched file raises ModelError naming the file and the problem.
    static DemosaicNet load(const std::string& path);
    void save(const std::string& path) const;

    // The paper's stage 1 from a trained single-view network: the same flat stack as a Stereo
    // DemosaicNet whose weights for the second view (and validity) are zero and whose batch
    // norms are the identity, so in eval mode it restores exactly as `single` does, whatever
    // the second view; training then teaches it to use that view. A U-Net (no batch norms)
    // becomes a stereo U-Net whose first convolution ignores the second view and validity;
    // with `fused`, one that restores a fused mosaic exactly as the single network does.
    static DemosaicNet stereoFromSingle(DemosaicNet& single, bool validity, bool fused = false);
    // The same weights as a network of the other domain (no layer depends on it): a start for
    // fine-tuning there, e.g. a linear-raw network from a long-trained sRGB one, not a network
    // that restores the new domain as it is.
    static DemosaicNet transferredToDomain(DemosaicNet& trained, Architecture::Domain domain);

    const Architecture& architecture() const;
    int64_t parameterCount() const;
    // Multiply-accumulates per full-resolution output pixel, for FLOP figures.
    double macsPerPixel() const;

    // "cpu" or "cuda"; ModelError when CUDA is not available in this LibTorch.
    void to(const std::string& device);
    std::string device() const;
    void setPrecision(Precision precision);  // of infer(); training stays float32
    Precision precision() const;
    void setInferenceEngine(InferenceEngine engine);
    // "onednn" or "libtorch": what infer() runs with the current device, precision and engine.
    std::string inferenceEngineName() const;

    // Inference on one frame (batch 1), eval mode, batch norms folded into the convolutions.
    void infer(const float* input, int halfHeight, int halfWidth, float* rgb);
    // The same without folding (eval-mode BatchNorm layers as trained): the reference that
    // tests hold infer() to.
    void inferUnfolded(const float* input, int halfHeight, int halfWidth, float* rgb);

    // For the trainer: forward pass in training mode on a batch, and access to the module.
    struct Impl;
    Impl& impl();

private:
    bool usesFusedEngine();  // makes the fused engine on first use
    std::unique_ptr<Impl> impl_;
};

// The machine's convolution peak as LibTorch reaches it: a 64-to-64-channel 3x3 convolution
// on a 160x120 channels-last map (as wide as anything the shipped networks run), best of
// `repeat`, in multiply-adds per second (x 1e9). For benchmarks: how close a network gets.
double convolutionPeakGmacs(Precision precision, int repeat = 20);

}  // namespace stereoisp::models
