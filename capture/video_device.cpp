#include "capture/video_device.h"

#include <algorithm>
#include <cerrno>
#include <filesystem>

#include <fcntl.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

namespace stereoisp {
namespace {

class SystemVideoDevices final : public VideoDevices {
public:
    int stat(const std::string& path, struct stat* info) override { return ::stat(path.c_str(), info); }
    int open(const std::string& path, int flags) override { return ::open(path.c_str(), flags); }
    int close(int fd) override { return ::close(fd); }
    int ioctl(int fd, unsigned long request, void* arg) override {
        int result;
        do result = ::ioctl(fd, request, arg);
        while (result == -1 && errno == EINTR);
        return result;
    }
    void* mmap(std::size_t length, int prot, int flags, int fd, off_t offset) override {
        return ::mmap(nullptr, length, prot, flags, fd, offset);
    }
    int munmap(void* address, std::size_t length) override { return ::munmap(address, length); }
    int poll(pollfd* fds, nfds_t count, int timeoutMs) override { return ::poll(fds, count, timeoutMs); }
    std::vector<std::string> listNodes() override {
        std::vector<std::string> nodes;
        std::error_code ec;
        for (const auto& entry : std::filesystem::directory_iterator("/dev", ec)) {
            const std::string name = entry.path().filename().string();
            if (name.rfind("video", 0) == 0) nodes.push_back(entry.path().string());
        }
        // video2 before video10
        std::sort(nodes.begin(), nodes.end(), [](const std::string& a, const std::string& b) {
            return a.size() != b.size() ? a.size() < b.size() : a < b;
        });
        return nodes;
    }
};

}  // namespace

std::shared_ptr<VideoDevices> systemVideoDevices() { return std::make_shared<SystemVideoDevices>(); }

}  // namespace stereoisp
