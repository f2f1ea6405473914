// A configuration file with the daemon's source table: refused with file, line and key, or
// parsed into a configuration; never a crash.
#include <stdexcept>

#include "daemon/sources.h"
#include "memory_file.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const MemoryFile file(data, size);
    try {
        stereoisp::CommandLine cli("fuzz", stereoisp::sourceOptionSpecs());
        cli.mergeFile(file.path());
        (void)stereoisp::parseSourceConfig(cli);
    } catch (const std::exception&) {
    }
    return 0;
}
