#include "common/allocator.h"

#include <malloc.h>

namespace stereoisp {

void keepFreedFrameBuffers() {
    mallopt(M_MMAP_MAX, 0);                          // large blocks come from the heap, reusable
    mallopt(M_TRIM_THRESHOLD, 1024 * 1024 * 1024);   // and are not handed back after each frame
    mallopt(M_TOP_PAD, 64 * 1024 * 1024);
}

}  // namespace stereoisp
