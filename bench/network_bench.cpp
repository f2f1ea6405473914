// Inference speed of restoration network topologies, weights random (speed does not depend
// on them): multiply-adds per pixel, ms per frame and the GMAC/s reached.
// Run: build/bench/network_bench [--size WxH] [--threads N] [--precision fp32|bf16] [--repeat N]
//        [--engine auto|libtorch] ARCH...
//   e.g. network_bench single:D5xW32:F16 single:U3xW16
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "common/allocator.h"
#include "models/demosaicnet.h"
#include "models/trainer.h"

using namespace stereoisp;

int main(int argc, char** argv) {
    keepFreedFrameBuffers();
    int width = 640, height = 480, threads = 2, repeat = 20;
    models::Precision precision = models::Precision::Float32;
    std::string precisionName = "fp32";
    models::InferenceEngine engine = models::InferenceEngine::Auto;
    std::vector<std::string> architectures;
    for (int i = 1; i < argc; ++i) {
        const std::string arg = argv[i];
        if (arg == "--size" && i + 1 < argc) {
            if (std::sscanf(argv[++i], "%dx%d", &width, &height) != 2 || width < 2 || height < 2 || width % 2 || height % 2) {
                std::fprintf(stderr, "--size needs even WxH\n");
                return 2;
            }
        } else if (arg == "--threads" && i + 1 < argc) {
            threads = std::max(1, std::atoi(argv[++i]));
        } else if (arg == "--precision" && i + 1 < argc) {
            precisionName = argv[++i];
            precision = models::parsePrecision(precisionName);
        } else if (arg == "--engine" && i + 1 < argc) {
            const std::string name = argv[++i];
            if (name != "auto" && name != "libtorch") {
                std::fprintf(stderr, "--engine is auto or libtorch\n");
                return 2;
            }
            engine = name == "auto" ? models::InferenceEngine::Auto : models::InferenceEngine::LibTorch;
        } else if (arg == "--repeat" && i + 1 < argc) {
            repeat = std::max(1, std::atoi(argv[++i]));
        } else {
            architectures.push_back(arg);
        }
    }
    if (architectures.empty()) architectures = {"single:D5xW32:F16", "single:U3xW16"};
    models::setTorchThreads(threads);
    const int h = height / 2, w = width / 2;
    std::printf("%dx%d, %d threads, %s, median of %d frames\n", width, height, threads, precisionName.c_str(), repeat);
    std::printf("%-24s %-9s %10s %10s %9s %9s\n", "architecture", "engine", "params", "MAC/px", "ms/frame", "GMAC/s");
    for (const std::string& text : architectures) {
        try {
            models::DemosaicNet net(models::parseArchitecture(text), 1);
            net.setPrecision(precision);
            net.setInferenceEngine(engine);
            std::vector<float> input(static_cast<std::size_t>(net.architecture().inputPlanes()) * h * w);
            std::mt19937 rng(1);
            std::uniform_real_distribution<float> uniform(0.f, 1.f);
            for (float& v : input) v = uniform(rng);
            std::vector<float> rgb(3u * 4 * h * w);
            net.infer(input.data(), h, w, rgb.data());  // warm-up: first-call allocations, oneDNN kernels
            std::vector<double> ms;
            for (int r = 0; r < repeat; ++r) {
                const auto start = std::chrono::steady_clock::now();
                net.infer(input.data(), h, w, rgb.data());
                ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count());
            }
            std::nth_element(ms.begin(), ms.begin() + ms.size() / 2, ms.end());
            const double median = ms[ms.size() / 2];
            const double macs = net.macsPerPixel() * width * height;
            std::printf("%-24s %-9s %10ld %10.0f %9.2f %9.1f\n", net.architecture().describe().c_str(),
                        net.inferenceEngineName().c_str(), static_cast<long>(net.parameterCount()), net.macsPerPixel(), median, macs / median / 1e6);
        } catch (const std::exception& e) {
            std::fprintf(stderr, "%s: %s\n", text.c_str(), e.what());
            return 1;
        }
    }
    return 0;
}
