#pragma once
// Cameras through libcamera (the camera stack of Raspberry Pi and many embedded boards), for
// the libcamera 0.0.3 API of Debian 12. No libcamera type leaks out of this header.
//
// Ownership: LibcameraCameras owns the process's one CameraManager (libcamera aborts on a
// second); start() hands out the running one while anybody holds it. Every stream it opens holds a reference to it, so the manager outlives its cameras.
// Thread rules: libcamera completes requests on its own thread; a stream hands the frames to
// its consumer through a small queue, the consumer calls next() from one thread.

#include <memory>
#include <string>
#include <vector>

#include "capture/camera_stream.h"

namespace stereoisp {

class LibcameraCameras : public std::enable_shared_from_this<LibcameraCameras> {
public:
    // Starts the camera manager, or returns the running one (libcamera allows one per process);
    // throws CaptureError when libcamera cannot start.
    static std::shared_ptr<LibcameraCameras> start();
    ~LibcameraCameras();

    // The ids of the cameras present, as `cam -l` lists them.
    std::vector<std::string> ids() const;
    // A camera by id or by index into ids(); throws CaptureError
    // "no camera 'X' (available: ...)" when there is none.
    std::string resolve(const std::string& spec) const;
    // Acquires, configures the raw stream and starts the camera.
    std::unique_ptr<CameraStream> open(const std::string& spec, const CameraRequest& request);

    struct Impl;

private:
    LibcameraCameras();
    std::unique_ptr<Impl> impl_;
};

}  // namespace stereoisp
