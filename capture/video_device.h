#pragma once
// The seam between the V4L2 capture code and the kernel: the handful of system calls a V4L2
// client makes. Production passes them straight to the kernel (SystemVideoDevices); tests run
// the same capture code against an in-process emulated device (tests/emulated_v4l2.h).
//
// Every call follows the system call's contract: -1 (MAP_FAILED for mmap) with errno set on
// failure. Implementations must be safe to call from several threads at once (one camera
// thread per device).

#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include <poll.h>
#include <sys/stat.h>
#include <sys/types.h>

namespace stereoisp {

class VideoDevices {
public:
    virtual ~VideoDevices() = default;
    virtual int stat(const std::string& path, struct stat* info) = 0;
    virtual int open(const std::string& path, int flags) = 0;
    virtual int close(int fd) = 0;
    // Retries on EINTR, as every V4L2 client must.
    virtual int ioctl(int fd, unsigned long request, void* arg) = 0;
    virtual void* mmap(std::size_t length, int prot, int flags, int fd, off_t offset) = 0;
    virtual int munmap(void* address, std::size_t length) = 0;
    virtual int poll(pollfd* fds, nfds_t count, int timeoutMs) = 0;
    // The video device nodes present, sorted (/dev/video0, /dev/video1, ...).
    virtual std::vector<std::string> listNodes() = 0;
    // The V4L2 sub-device nodes present, sorted (/dev/v4l-subdev0, ...): sensors, receivers.
    virtual std::vector<std::string> listSubdevices() = 0;
    // The media controller nodes present, sorted (/dev/media0, ...): one per board pipeline's graph.
    virtual std::vector<std::string> listMediaDevices() = 0;
    // The kernel's name for a node's entity (sysfs `name`: "imx219 10-0010" for a sensor's
    // sub-device, "unicam-image" for a receiver's video node); empty when unknown.
    virtual std::string entityName(const std::string& path) = 0;
};

// The kernel's V4L2 devices.
std::shared_ptr<VideoDevices> systemVideoDevices();

}  // namespace stereoisp
