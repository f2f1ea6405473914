#pragma once

namespace stereoisp {

// Keeps freed frame-sized buffers inside the process. With glibc's defaults every buffer
// over 128 KiB is an mmap that is returned to the kernel on free, so each frame re-faults
// all its pages: measured here, a 640x480 bilinear demosaic took 80 ms instead of 2.5 ms.
// Call once at the start of main, before any thread is started.
void keepFreedFrameBuffers();

}  // namespace stereoisp
