#include "capture/video_device.h"

#include <algorithm>
#include <cerrno>
#include <filesystem>
#include <fstream>

#include <fcntl.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

namespace stereoisp {
namespace {

// /dev nodes whose name is `prefix` and a number, in numeric order (video2 before video10).
std::vector<std::string> nodesNamed(const std::string& prefix) {
    std::vector<std::string> nodes;
    std::error_code ec;
    for (const auto& entry : std::filesystem::directory_iterator("/dev", ec)) {
        const std::string name = entry.path().filename().string();
        if (name.rfind(prefix, 0) == 0 && name.size() > prefix.size() &&
            name.find_first_not_of("0123456789", prefix.size()) == std::string::npos)
            nodes.push_back(entry.path().string());
    }
    std::sort(nodes.begin(), nodes.end(), [](const std::string& a, const std::string& b) {
        return a.size() != b.size() ? a.size() < b.size() : a < b;
    });
    return nodes;
}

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
    std::vector<std::string> listNodes() override { return nodesNamed("video"); }
    std::vector<std::string> listSubdevices() override { return nodesNamed("v4l-subdev"); }
    std::vector<std::string> listMediaDevices() override { return nodesNamed("media"); }
    std::string entityName(const std::string& path) override {
        std::ifstream file("/sys/class/video4linux/" + std::filesystem::path(path).filename().string() + "/name");
        std::string name;
        std::getline(file, name);
        return name;
    }
};

}  // namespace

std::shared_ptr<VideoDevices> systemVideoDevices() { return std::make_shared<SystemVideoDevices>(); }

}  // namespace stereoisp
