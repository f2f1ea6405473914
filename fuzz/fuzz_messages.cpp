// What a subscriber decodes from the wire: the first byte picks the topic, the rest is the
// payload; images inside are decoded as a client would.
#include <stdexcept>
#include <string>

#include "clients/subscriber.h"
#include "proto/image_message.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    if (size == 0) return 0;
    static const char* const kTopics[] = {"rgb", "disparity", "stats", "depth"};
    const std::string topic = kTopics[data[0] % 4];
    try {
        const auto message = stereoisp::decodeStreamMessage(topic, data + 1, size - 1);
        if (!message) return 0;
        if (const auto* rgb = std::get_if<stereoisp::v1::RgbFrame>(&*message)) (void)stereoisp::decodeImage(rgb->image());
        if (const auto* d = std::get_if<stereoisp::v1::DisparityFrame>(&*message)) {
            (void)stereoisp::decodeImage(d->disparity());
            (void)stereoisp::decodeImage(d->validity());
        }
    } catch (const std::exception&) {
    }
    return 0;
}
