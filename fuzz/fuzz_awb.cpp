// White-balance model files (`stereoisp-awb 1` / `2`, `eval --awb FILE`) on any bytes; a file
// that loads must also give finite gains on a small picture.
#include <cmath>
#include <cstdlib>
#include <stdexcept>

#include <opencv2/core.hpp>

#include "isp/white_balance.h"
#include "memory_file.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const MemoryFile file(data, size);
    try {
        const stereoisp::WhiteBalanceModel model = stereoisp::WhiteBalanceModel::load(file.path());
        static const cv::Mat mosaic = [] {
            cv::Mat m(32, 48, CV_32FC1);
            cv::randu(m, 0.02, 0.9);
            return m;
        }();
        const auto gains = model.estimate(mosaic, stereoisp::BayerFormat(stereoisp::BayerFormat::Order::RGGB, 12));
        for (double g : gains)
            if (!std::isfinite(g) || g <= 0) std::abort();  // a loaded model must not give nonsense
    } catch (const std::exception&) {
    }
    return 0;
}
