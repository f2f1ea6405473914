// DNG and camera raw import (LibRaw behind replay/raw_still.h) on any bytes: refused with a
// message, never a crash, a hang or an allocation the file could not justify. LibRaw itself is
// not instrumented, so coverage guides little inside it; the seeds are minimal DNGs. The
// in-process decoder is fuzzed (readRawStill's child would hide the coverage of this code);
// crashes inside LibRaw itself go to fuzz/known-crashes/dng/, and the import survives them.
#include <stdexcept>

#include "replay/raw_still.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    try {
        const stereoisp::RawStill still = stereoisp::decodeRawStillInProcess(data, size, "fuzz input");
        (void)still;
    } catch (const std::exception&) {
        // refused with a message: what bad input must get
    }
    return 0;
}
