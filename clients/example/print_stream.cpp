// print_stream ENDPOINT [N]: prints what stereoispd publishes (sequence, size, fps) for N
// messages. The smallest client of the installed library; see clients/subscriber.h.
#include <chrono>
#include <cstdio>
#include <string>

#include "clients/subscriber.h"

int main(int argc, char** argv) {
    if (argc < 2) {
        std::fprintf(stderr, "usage: print_stream ENDPOINT [N]\n");
        return 2;
    }
    const int count = argc > 2 ? std::stoi(argv[2]) : 10;
    stereoisp::FrameSubscriber subscriber(argv[1]);
    for (int received = 0; received < count;) {
        const auto message = subscriber.receive(std::chrono::seconds(10));
        if (!message) {
            std::fprintf(stderr, "no message from %s within 10 s\n", argv[1]);
            return 1;
        }
        ++received;
        if (const auto* rgb = std::get_if<stereoisp::v1::RgbFrame>(&*message))
            std::printf("rgb %llu: %ux%u\n", static_cast<unsigned long long>(rgb->info().sequence()), rgb->image().width(),
                        rgb->image().height());
        else if (const auto* disparity = std::get_if<stereoisp::v1::DisparityFrame>(&*message))
            std::printf("disparity %llu\n", static_cast<unsigned long long>(disparity->info().sequence()));
        else if (const auto* stats = std::get_if<stereoisp::v1::PipelineStats>(&*message))
            std::printf("stats: %.1f fps, %llu published\n", stats->fps(),
                        static_cast<unsigned long long>(stats->pairs_published()));
    }
    return 0;
}
