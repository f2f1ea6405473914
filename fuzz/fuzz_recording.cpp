// The recording reader on any bytes: it may refuse the file or report damage, never crash,
// hang or allocate beyond the file.
#include <stdexcept>

#include "memory_file.h"
#include "replay/recording.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const MemoryFile file(data, size);
    try {
        stereoisp::RecordingReader reader(file.path());
        for (std::size_t i = 0; i < reader.size(); ++i) {
            const stereoisp::RawPair pair = reader.read(i);
            (void)pair;
        }
        (void)reader.damageSummary();
    } catch (const std::exception&) {
        // refused with a message: what bad input must get
    }
    return 0;
}
