// Calibration files (OpenCV YAML / XML stereo calibration) on any bytes.
#include <stdexcept>

#include <opencv2/core.hpp>

#include "isp/calibration_file.h"
#include "memory_file.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const MemoryFile file(data, size);
    try {
        (void)stereoisp::readCalibration(file.path(), {640, 480});
    } catch (const std::exception&) {
    }
    return 0;
}
