#include "models/demosaicnet.h"

#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

#include <torch/torch.h>

#include "common/byte_order.h"
#include "models/demosaicnet_impl.h"

namespace stereoisp::models {

int Architecture::inputPlanes() const {
    return kind == Kind::Single ? 5 : 9 + (validity ? 1 : 0);
}

std::string Architecture::describe() const {
    std::string text = kind == Kind::Single ? "single" : "stereo";
    if (topology == Topology::UNet)
        text += ":U" + std::to_string(scales) + "xW" + std::to_string(width);
    else
        text += ":D" + std::to_string(depth) + "xW" + std::to_string(width) + ":F" + std::to_string(fullWidth);
    if (validity) text += ":validity";
    if (fused) text += ":fused";
    if (domain == Domain::LinearRaw) text += ":linear";
    return text;
}

bool Architecture::operator==(const Architecture& o) const {
    if (kind != o.kind || topology != o.topology || width != o.width || validity != o.validity || fused != o.fused ||
        domain != o.domain)
        return false;
    return topology == Topology::UNet ? scales == o.scales : depth == o.depth && fullWidth == o.fullWidth;
}

Architecture parseArchitecture(const std::string& text) {
    Architecture a;
    std::stringstream in(text);
    std::string part;
    std::vector<std::string> parts;
    while (std::getline(in, part, ':')) parts.push_back(part);
    if (parts.empty() || (parts[0] != "single" && parts[0] != "stereo"))
        throw ModelError("architecture '" + text + "' must start with single or stereo");
    a.kind = parts[0] == "single" ? Architecture::Kind::Single : Architecture::Kind::Stereo;
    bool flatOnly = false;
    for (std::size_t i = 1; i < parts.size(); ++i) {
        const std::string& p = parts[i];
        int d = 0, w = 0;
        char tail = 0;
        if (std::sscanf(p.c_str(), "D%dxW%d%c", &d, &w, &tail) == 2) {
            a.topology = Architecture::Topology::Flat;
            a.depth = d;
            a.width = w;
        } else if (std::sscanf(p.c_str(), "U%dxW%d%c", &d, &w, &tail) == 2) {
            a.topology = Architecture::Topology::UNet;
            a.scales = d;
            a.width = w;
        } else if (std::sscanf(p.c_str(), "F%d%c", &w, &tail) == 1) {
            a.fullWidth = w;
            flatOnly = true;
        } else if (p == "validity") {
            a.validity = true;
        } else if (p == "fused") {
            a.fused = true;
        } else if (p == "linear") {
            a.domain = Architecture::Domain::LinearRaw;
        } else {
            throw ModelError("architecture '" + text + "': cannot read '" + p +
                             "' (expected DnxWm, UnxWm, Fk, validity, fused or linear)");
        }
    }
    if (a.depth < 1 || a.depth > 64 || a.width < 4 || a.width > 512 || a.fullWidth < 3 || a.fullWidth > 512)
        throw ModelError("architecture '" + text + "' is out of range (depth 1-64, width 4-512, full width 3-512)");
    if (a.topology == Architecture::Topology::UNet && (a.scales < 2 || a.scales > 4 || a.width > 128))
        throw ModelError("architecture '" + text + "' is out of range (unet: 2-4 scales, width 4-128)");
    if (a.topology == Architecture::Topology::UNet && flatOnly)
        throw ModelError("architecture '" + text + "': Fk is for the flat topology only");
    if (a.validity && a.kind == Architecture::Kind::Single)
        throw ModelError("architecture '" + text + "': validity needs a stereo network");
    if (a.fused && a.kind == Architecture::Kind::Single)
        throw ModelError("architecture '" + text + "': fused needs a stereo network");
    return a;
}

// --- the network -------------------------------------------------------------------------

DemosaicNetModule::DemosaicNetModule(const Architecture& a) : RestorationModule(a) {
    const bool stereo = a.kind == Architecture::Kind::Stereo;
    int in = a.inputPlanes();
    for (int i = 0; i < a.depth; ++i) {
        trunk->push_back(torch::nn::Conv2d(torch::nn::Conv2dOptions(in, a.width, 3).padding(1).bias(!stereo)));
        if (stereo) trunk->push_back(torch::nn::BatchNorm2d(a.width));
        trunk->push_back(torch::nn::ReLU());
        in = a.width;
    }
    trunk->push_back(torch::nn::Conv2d(torch::nn::Conv2dOptions(in, stereo ? 24 : 12, 3).padding(1)));
    register_module("trunk", trunk);
    const int fullIn = stereo ? 12 : 6;
    full->push_back(torch::nn::Conv2d(torch::nn::Conv2dOptions(fullIn, a.fullWidth, 3).padding(1).bias(!stereo)));
    if (stereo) full->push_back(torch::nn::BatchNorm2d(a.fullWidth));
    full->push_back(torch::nn::ReLU());
    full->push_back(torch::nn::Conv2d(torch::nn::Conv2dOptions(a.fullWidth, 3, 1)));
    register_module("full", full);
}

torch::Tensor maskedMosaicFromPlanes(const torch::Tensor& planes) {
    // pixel_shuffle puts channel c*4 + (2i + j) at colour c, sub-position (i, j). RGGB:
    // R at (0,0), Gr at (0,1), Gb at (1,0), B at (1,1).
    const auto sizes = planes.sizes();
    auto spread = torch::zeros({sizes[0], 12, sizes[2], sizes[3]}, planes.options());
    spread.select(1, 0).copy_(planes.select(1, 0));
    spread.select(1, 5).copy_(planes.select(1, 1));
    spread.select(1, 6).copy_(planes.select(1, 2));
    spread.select(1, 11).copy_(planes.select(1, 3));
    return torch::pixel_shuffle(spread, 2);
}

torch::Tensor DemosaicNetModule::forward(const torch::Tensor& original) {
    const torch::Tensor input = original.to(trunk->parameters().front().scalar_type());
    return forwardIn(input).to(original.scalar_type());
}

torch::Tensor DemosaicNetModule::forwardIn(const torch::Tensor& input) {
    const auto features = torch::pixel_shuffle(trunk->forward(input), 2);
    const auto primary = maskedMosaicFromPlanes(input.narrow(1, 0, 4));
    if (architecture.kind == Architecture::Kind::Single)
        return full->forward(torch::cat({features, primary}, 1));
    const auto secondary = maskedMosaicFromPlanes(input.narrow(1, 4, 4));
    return full->forward(torch::cat({features.narrow(1, 0, 3), primary, features.narrow(1, 3, 3), secondary}, 1));
}

// --- weights file ------------------------------------------------------------------------

namespace {

constexpr char kMagic[8] = {'S', 'I', 'S', 'P', 'N', 'E', 'T', '1'};

uint32_t crc32(const std::string& bytes) {
    uint32_t crc = 0xFFFFFFFFu;
    for (unsigned char c : bytes) {
        crc ^= c;
        for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}


}  // namespace

DemosaicNet::DemosaicNet(const Architecture& architecture, uint64_t seed) : impl_(std::make_unique<Impl>()) {
    torch::manual_seed(seed);
    impl_->module = makeModule(architecture);
}

std::shared_ptr<RestorationModule> makeModule(const Architecture& architecture) {
    if (architecture.topology == Architecture::Topology::UNet) return makePackedUNet(architecture);
    return std::make_shared<DemosaicNetModule>(architecture);
}

DemosaicNet::~DemosaicNet() = default;
DemosaicNet::DemosaicNet(DemosaicNet&&) noexcept = default;
DemosaicNet& DemosaicNet::operator=(DemosaicNet&&) noexcept = default;
DemosaicNet::Impl& DemosaicNet::impl() { return *impl_; }

DemosaicNet DemosaicNet::transferredToDomain(DemosaicNet& trained, Architecture::Domain domain) {
    Architecture to = trained.architecture();
    to.domain = domain;
    DemosaicNet out(to, 0);
    torch::NoGradGuard noGrad;
    auto target = out.impl_->module->named_parameters();
    for (const auto& item : trained.impl_->module->named_parameters()) target[item.key()].copy_(item.value());
    auto targetBuffers = out.impl_->module->named_buffers();
    for (const auto& item : trained.impl_->module->named_buffers()) targetBuffers[item.key()].copy_(item.value());
    return out;
}

DemosaicNet DemosaicNet::stereoFromSingle(DemosaicNet& single, bool validity, bool fused) {
    const Architecture& from = single.architecture();
    if (from.kind != Architecture::Kind::Single)
        throw ModelError("a stereo network starts from a single-view one, not " + from.describe());
    Architecture to = from;
    to.kind = Architecture::Kind::Stereo;
    to.validity = validity;
    to.fused = fused;
    DemosaicNet stereo(to, 0);
    if (from.topology == Architecture::Topology::UNet) {
        // Same modules in the same order; only the first convolution has more input planes
        // (primary 0-3 and noise 4 of the single become 0-3 and 8, the rest start at zero).
        torch::NoGradGuard noGrad;
        auto source = single.impl_->module->named_parameters();
        auto target = stereo.impl_->module->named_parameters();
        for (const auto& item : source) {
            torch::Tensor out = target[item.key()];
            const torch::Tensor& in = item.value();
            if (out.sizes() == in.sizes()) {
                out.copy_(in);
            } else {
                out.zero_();
                out.narrow(1, 0, 4).copy_(in.narrow(1, 0, 4));
                out.narrow(1, 8, 1).copy_(in.narrow(1, 4, 1));
            }
        }
        return stereo;
    }
    if (fused) throw ModelError("a fused-input stereo network is a U-Net, not " + to.describe());
    auto* source = dynamic_cast<DemosaicNetModule*>(single.impl_->module.get());
    auto* target = dynamic_cast<DemosaicNetModule*>(stereo.impl_->module.get());
    torch::NoGradGuard noGrad;
    // A batch norm that passes its input through, plus the bias the single conv had
    // (eps is what the running variance makes up to 1).
    auto identity = [](torch::nn::BatchNorm2dImpl& norm, const torch::Tensor& bias) {
        norm.weight.fill_(1);
        norm.bias.copy_(bias);
        norm.running_mean.zero_();
        norm.running_var.fill_(1.0 - norm.options.eps());
    };
    // Trunk: single [conv, ReLU] x depth, conv; stereo [conv, BN, ReLU] x depth, conv.
    std::size_t s = 0, t = 0;
    for (int layer = 0; layer < from.depth; ++layer, s += 2, t += 3) {
        auto& in = *source->trunk[s]->as<torch::nn::Conv2d>();
        auto& out = *target->trunk[t]->as<torch::nn::Conv2d>();
        out.weight.zero_();
        if (layer == 0) {
            out.weight.narrow(1, 0, 4).copy_(in.weight.narrow(1, 0, 4));  // the primary's planes
            out.weight.narrow(1, 8, 1).copy_(in.weight.narrow(1, 4, 1));  // the noise plane
        } else {
            out.weight.copy_(in.weight);
        }
        identity(*target->trunk[t + 1]->as<torch::nn::BatchNorm2d>(), in.bias);
    }
    // The last trunk conv: the single's 12 outputs are the first 12 of 24 (the primary's
    // full-resolution features after the pixel shuffle), the second view's start at zero.
    auto& lastIn = *source->trunk[s]->as<torch::nn::Conv2d>();
    auto& lastOut = *target->trunk[t]->as<torch::nn::Conv2d>();
    lastOut.weight.zero_();
    lastOut.bias.zero_();
    lastOut.weight.narrow(0, 0, 12).copy_(lastIn.weight);
    lastOut.bias.narrow(0, 0, 12).copy_(lastIn.bias);
    // Full resolution: inputs [features 0-2, primary, features 3-5, secondary] against the
    // single's [features, primary]; then BN, ReLU and the 1x1 conv to RGB.
    auto& fullIn = *source->full[0]->as<torch::nn::Conv2d>();
    auto& fullOut = *target->full[0]->as<torch::nn::Conv2d>();
    fullOut.weight.zero_();
    fullOut.weight.narrow(1, 0, 6).copy_(fullIn.weight);
    identity(*target->full[1]->as<torch::nn::BatchNorm2d>(), fullIn.bias);
    auto& rgbIn = *source->full[2]->as<torch::nn::Conv2d>();
    auto& rgbOut = *target->full[3]->as<torch::nn::Conv2d>();
    rgbOut.weight.copy_(rgbIn.weight);
    rgbOut.bias.copy_(rgbIn.bias);
    return stereo;
}

const Architecture& DemosaicNet::architecture() const { return impl_->module->architecture; }

int64_t DemosaicNet::parameterCount() const {
    int64_t count = 0;
    for (const auto& p : impl_->module->parameters()) count += p.numel();
    return count;
}

double DemosaicNet::macsPerPixel() const {
    const Architecture& a = architecture();
    const bool stereo = a.kind == Architecture::Kind::Stereo;
    if (a.topology == Architecture::Topology::UNet) {
        // Per half-resolution position; level l has width * 2^l channels and 4^-l positions.
        double perHalf = 9.0 * a.inputPlanes() * a.width + 9.0 * a.width * a.width + 9.0 * a.width * 12;
        for (int l = 1; l < a.scales; ++l) {
            const double c = a.width << l, above = a.width << (l - 1), share = std::pow(0.25, l);
            perHalf += share * (9.0 * (above + 1) * c + 9.0 * c * c);      // down: stride-2 conv, conv
            perHalf += std::pow(0.25, l - 1) * (c * above + 9.0 * above * above);  // up: 2x2 transposed, conv
        }
        perHalf += 9.0 * 4 * 12;  // the bilinear base, a fixed packed convolution
        return perHalf / 4.0;
    }
    double lowRes = 9.0 * a.inputPlanes() * a.width + 9.0 * a.width * a.width * (a.depth - 1) +
                    9.0 * a.width * (stereo ? 24 : 12);
    double fullRes = 9.0 * (stereo ? 12 : 6) * a.fullWidth + 3.0 * a.fullWidth;
    return lowRes / 4.0 + fullRes;
}

void DemosaicNet::save(const std::string& path) const {
    std::ostringstream tensors;
    torch::serialize::OutputArchive archive;
    impl_->module->to(torch::kCPU);
    impl_->module->save(archive);
    archive.save_to(tensors);
    if (impl_->device != "cpu") impl_->module->to(torch::Device(impl_->device));
    const std::string body = tensors.str();
    const std::string arch = architecture().describe();
    std::string out(kMagic, sizeof kMagic);
    putU32(out, static_cast<uint32_t>(arch.size()));
    out += arch;
    putU32(out, static_cast<uint32_t>(body.size()));
    putU32(out, crc32(body));
    out += body;
    const std::string temporary = path + ".tmp";
    {
        std::ofstream file(temporary, std::ios::binary | std::ios::trunc);
        file.write(out.data(), static_cast<std::streamsize>(out.size()));
        if (!file) throw ModelError("cannot write weights " + temporary);
    }
    if (std::rename(temporary.c_str(), path.c_str()) != 0) throw ModelError("cannot replace weights " + path);
}

namespace {

constexpr uint32_t kMaxArchitectureText = 256;

// The architecture text of a weights file's header, from `bytes` (its start, `tail` bytes more
// needed after the text); ModelError naming the file where the magic or the size is wrong.
std::string headerArchitectureText(const std::string& bytes, std::size_t minimumSize, std::size_t tail,
                                   const std::string& path) {
    if (bytes.size() < minimumSize || std::memcmp(bytes.data(), kMagic, 8) != 0)
        throw ModelError(path + ": not a stereoisp weights file (bad magic)");
    const uint32_t archSize = getU32(bytes.data() + 8);
    if (archSize > kMaxArchitectureText || 12 + archSize + tail > bytes.size())
        throw ModelError(path + ": weights header is corrupt");
    return bytes.substr(12, archSize);
}

Architecture fileArchitecture(const std::string& text, const std::string& path) {
    try {
        return parseArchitecture(text);
    } catch (const ModelError& e) {
        throw ModelError(path + ": " + e.what());
    }
}

}  // namespace

Architecture readArchitecture(const std::string& path) {
    std::ifstream file(path, std::ios::binary);
    if (!file) throw ModelError("weights file not found: " + path);
    std::string head(12 + kMaxArchitectureText, '\0');
    file.read(head.data(), static_cast<std::streamsize>(head.size()));
    head.resize(static_cast<std::size_t>(file.gcount()));
    return fileArchitecture(headerArchitectureText(head, 12, 0, path), path);
}

DemosaicNet DemosaicNet::load(const std::string& path) {
    std::ifstream file(path, std::ios::binary);
    if (!file) throw ModelError("weights file not found: " + path);
    const std::string bytes((std::istreambuf_iterator<char>(file)), {});
    const std::string arch = headerArchitectureText(bytes, 16, 8, path);
    const std::size_t archSize = arch.size();
    const uint32_t bodySize = getU32(bytes.data() + 12 + archSize);
    const uint32_t crc = getU32(bytes.data() + 16 + archSize);
    const std::size_t bodyStart = 20 + archSize;
    if (bodyStart + bodySize != bytes.size())
        throw ModelError(path + ": weights file is truncated or has trailing bytes");
    const std::string body = bytes.substr(bodyStart, bodySize);
    if (crc32(body) != crc) throw ModelError(path + ": weights are corrupt (checksum mismatch)");
    DemosaicNet net(fileArchitecture(arch, path), 0);
    // Module::load replaces tensors whatever their shape, so the shapes are checked here.
    std::vector<std::vector<int64_t>> expected;
    for (const auto& tensor : net.impl_->module->parameters()) expected.push_back(tensor.sizes().vec());
    for (const auto& tensor : net.impl_->module->buffers()) expected.push_back(tensor.sizes().vec());
    try {
        std::istringstream stream(body);
        torch::serialize::InputArchive archive;
        archive.load_from(stream);
        net.impl_->module->load(archive);
    } catch (const c10::Error& e) {
        throw ModelError(path + ": weights do not match architecture " + arch + " (" +
                         std::string(e.what_without_backtrace()).substr(0, 200) + ")");
    }
    std::vector<std::vector<int64_t>> loaded;
    for (const auto& tensor : net.impl_->module->parameters()) loaded.push_back(tensor.sizes().vec());
    for (const auto& tensor : net.impl_->module->buffers()) loaded.push_back(tensor.sizes().vec());
    if (loaded != expected) throw ModelError(path + ": weights do not match architecture " + arch + " (tensor shapes differ)");
    return net;
}

void DemosaicNet::to(const std::string& device) {
    if (device == "cuda" && !torch::cuda::is_available())
        throw ModelError("--device cuda: this LibTorch build has no CUDA or no GPU is visible");
    if (device != "cpu" && device != "cuda") throw ModelError("unknown device '" + device + "' (cpu or cuda)");
    impl_->device = device;
    impl_->module->to(torch::Device(device));
    impl_->dropInference();
}

std::string DemosaicNet::device() const { return impl_->device; }

void DemosaicNet::setPrecision(Precision precision) {
    impl_->precision = precision;
    impl_->dropInference();
}

Precision DemosaicNet::precision() const { return impl_->precision; }

double convolutionPeakGmacs(Precision precision, int repeat) {
    torch::NoGradGuard noGrad;
    const auto type = precision == Precision::BFloat16 ? torch::kBFloat16 : torch::kFloat32;
    const int64_t c = 64, h = 120, w = 160;
    const auto cl = at::MemoryFormat::ChannelsLast;
    auto x = torch::rand({1, c, h, w}).to(type).contiguous(cl);
    auto weight = torch::rand({c, c, 3, 3}).to(type).contiguous(cl);
    auto bias = torch::rand({c}).to(type);
    double best = 1e30;
    for (int i = 0; i < repeat + 3; ++i) {
        const auto start = std::chrono::steady_clock::now();
        auto y = torch::conv2d(x, weight, bias, 1, 1);
        const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        if (i >= 3) best = std::min(best, seconds);  // the first calls pick and build kernels
    }
    return 9.0 * c * c * h * w / best / 1e9;
}

Precision resolvePrecision(const std::string& text, const std::string& device) {
    if (text != "auto") return parsePrecision(text);
    if (device != "cpu") return Precision::Float32;
    // Emulated bfloat16 is slower than fp32, so only where the CPU does it natively.
    std::ifstream cpuinfo("/proc/cpuinfo");
    std::string line;
    while (std::getline(cpuinfo, line))
        if (line.rfind("flags", 0) == 0)
            return line.find(" avx512_bf16") != std::string::npos || line.find(" amx_bf16") != std::string::npos
                       ? Precision::BFloat16
                       : Precision::Float32;
    return Precision::Float32;
}

Precision parsePrecision(const std::string& text) {
    if (text == "fp32") return Precision::Float32;
    if (text == "bf16") return Precision::BFloat16;
    throw ModelError("unknown precision '" + text + "' (fp32 or bf16)");
}

void DemosaicNet::setInferenceEngine(InferenceEngine engine) {
    impl_->engine = engine;
    impl_->dropInference();
}

std::string DemosaicNet::inferenceEngineName() const {
    const bool fused = impl_->device == "cpu" && impl_->engine == InferenceEngine::Auto &&
                       architecture().topology == Architecture::Topology::UNet && OneDnnUNet::available();
    return fused ? "onednn" : "libtorch";
}

bool DemosaicNet::usesFusedEngine() {
    if (inferenceEngineName() != "onednn") return false;
    if (!impl_->fusedTried) {
        impl_->fusedTried = true;
        torch::NoGradGuard noGrad;
        impl_->fused = impl_->module->oneDnnCopy(impl_->precision == Precision::BFloat16);
    }
    return impl_->fused != nullptr;
}

// Inference: a copy of the network with every BatchNorm folded into the convolution before
// it (eval-mode BN is affine), so a frame runs convolutions and ReLUs only; or, for the U-Net
// on the CPU, the fused oneDNN engine.
void DemosaicNet::infer(const float* input, int h, int w, float* rgb) {
    if (usesFusedEngine()) {
        impl_->fused->infer(input, h, w, rgb);
        return;
    }
    torch::NoGradGuard noGrad;
    if (!impl_->inference) {
        impl_->inference = impl_->module->inferenceCopy(impl_->device);
        if (impl_->precision == Precision::BFloat16) impl_->inference->to(torch::kBFloat16);
        // Channels-last convolution weights: oneDNN's direct convolutions, twice as fast here
        // in bfloat16. Not for transposed convolutions: LibTorch 1.13 then misreads their
        // [in, out, k, k] weights in bfloat16 (a shape error).
        torch::NoGradGuard noGrad;
        for (const auto& module : impl_->inference->modules())
            if (auto* conv = module->as<torch::nn::Conv2d>())
                conv->weight.set_data(conv->weight.data().contiguous(at::MemoryFormat::ChannelsLast));
    }
    const Architecture& a = architecture();
    const auto options = torch::TensorOptions().dtype(torch::kFloat32);
    auto x = torch::from_blob(const_cast<float*>(input), {1, a.inputPlanes(), h, w}, options);
    if (impl_->device != "cpu") x = x.to(torch::Device(impl_->device));
    x = x.contiguous(at::MemoryFormat::ChannelsLast);
    impl_->inference->inferInto(x, rgb);
}

void DemosaicNet::inferUnfolded(const float* input, int h, int w, float* rgb) {
    torch::NoGradGuard noGrad;
    impl_->module->eval();
    auto x = torch::from_blob(const_cast<float*>(input), {1, architecture().inputPlanes(), h, w});
    if (impl_->device != "cpu") x = x.to(torch::Device(impl_->device));
    auto y = impl_->module->forward(x).to(torch::kCPU).contiguous();
    std::memcpy(rgb, y.data_ptr<float>(), sizeof(float) * 3 * 4 * static_cast<std::size_t>(h) * w);
}

std::shared_ptr<RestorationModule> DemosaicNetModule::inferenceCopy(const std::string& device) {
    eval();
    auto folded = std::make_shared<DemosaicNetModule>(architecture);
    // The folded copy has the stereo layer list minus the BatchNorms: rebuild as conv/ReLU.
    auto foldSequence = [](torch::nn::Sequential& from) {
        torch::nn::Sequential to;
        for (std::size_t i = 0; i < from->size(); ++i) {
            auto conv = from[i]->as<torch::nn::Conv2d>();
            if (!conv) {
                if (from[i]->as<torch::nn::ReLU>()) to->push_back(torch::nn::ReLU());
                continue;
            }
            const auto& o = conv->options;
            auto copy = torch::nn::Conv2d(torch::nn::Conv2dOptions(o.in_channels(), o.out_channels(), o.kernel_size())
                                              .padding(o.padding())
                                              .bias(true));
            torch::Tensor weight = conv->weight.detach().clone();
            torch::Tensor bias = conv->bias.defined() ? conv->bias.detach().clone()
                                                      : torch::zeros({o.out_channels()}, weight.options());
            if (i + 1 < from->size()) {
                if (auto bn = from[i + 1]->as<torch::nn::BatchNorm2d>()) {
                    const auto scale = bn->weight.detach() / torch::sqrt(bn->running_var + bn->options.eps());
                    weight = weight * scale.view({-1, 1, 1, 1});
                    bias = (bias - bn->running_mean) * scale + bn->bias.detach();
                }
            }
            copy->weight.set_data(weight);
            copy->bias.set_data(bias);
            to->push_back(copy);
        }
        return to;
    };
    folded->trunk = folded->replace_module("trunk", foldSequence(trunk));
    folded->full = folded->replace_module("full", foldSequence(full));
    folded->to(torch::Device(device));
    folded->eval();
    return folded;
}

}  // namespace stereoisp::models
