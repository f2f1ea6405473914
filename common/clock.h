#pragma once
// The two clocks frames are stamped with: CLOCK_MONOTONIC (V4L2 and libcamera timestamps,
// pairing, latency) and CLOCK_REALTIME (wall time for subscribers), in nanoseconds.

#include <cstdint>
#include <time.h>

namespace stereoisp {

inline int64_t clockNs(clockid_t clock) {
    timespec ts;
    clock_gettime(clock, &ts);
    return static_cast<int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

inline int64_t monotonicNs() { return clockNs(CLOCK_MONOTONIC); }

// The wall time of a monotonic instant in the recent past.
inline int64_t wallNsOf(int64_t monotonic) { return clockNs(CLOCK_REALTIME) - (monotonicNs() - monotonic); }

}  // namespace stereoisp
