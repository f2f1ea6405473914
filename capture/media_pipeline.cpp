#include "capture/media_pipeline.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <functional>
#include <map>

#include <fcntl.h>
#include <linux/media.h>
#include <linux/v4l2-subdev.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>

#include "capture/camera_stream.h"
#include "capture/v4l2_formats.h"

namespace stereoisp {
namespace {

// The graph as MEDIA_IOC_G_TOPOLOGY reports it.
struct MediaGraph {
    std::vector<media_v2_entity> entities;
    std::vector<media_v2_interface> interfaces;
    std::vector<media_v2_pad> pads;
    std::vector<media_v2_link> links;

    const media_v2_entity* entity(uint32_t id) const {
        for (const auto& e : entities)
            if (e.id == id) return &e;
        return nullptr;
    }
    const media_v2_pad* pad(uint32_t id) const {
        for (const auto& p : pads)
            if (p.id == id) return &p;
        return nullptr;
    }
    // The entity an interface of this type and device number controls.
    std::optional<uint32_t> entityOfDevnode(uint32_t type, dev_t number) const {
        for (const auto& i : interfaces) {
            if (i.intf_type != type || makedev(i.devnode.major, i.devnode.minor) != number) continue;
            for (const auto& l : links)
                if ((l.flags & MEDIA_LNK_FL_LINK_TYPE) == MEDIA_LNK_FL_INTERFACE_LINK && l.source_id == i.id) return l.sink_id;
        }
        return std::nullopt;
    }
    // The device number of the sub-device interface of an entity.
    std::optional<dev_t> subdeviceOf(uint32_t entityId) const {
        for (const auto& l : links) {
            if ((l.flags & MEDIA_LNK_FL_LINK_TYPE) != MEDIA_LNK_FL_INTERFACE_LINK || l.sink_id != entityId) continue;
            for (const auto& i : interfaces)
                if (i.id == l.source_id && i.intf_type == MEDIA_INTF_T_V4L_SUBDEV) return makedev(i.devnode.major, i.devnode.minor);
        }
        return std::nullopt;
    }
};

std::optional<MediaGraph> readMediaGraph(VideoDevices& devices, int fd) {
    // Counts first, then the arrays; the graph may change in between (hotplug): then again.
    for (int attempt = 0; attempt < 3; ++attempt) {
        media_v2_topology counts {};
        if (devices.ioctl(fd, MEDIA_IOC_G_TOPOLOGY, &counts) < 0) return std::nullopt;
        MediaGraph graph;
        graph.entities.resize(counts.num_entities);
        graph.interfaces.resize(counts.num_interfaces);
        graph.pads.resize(counts.num_pads);
        graph.links.resize(counts.num_links);
        media_v2_topology full = counts;
        full.ptr_entities = reinterpret_cast<uintptr_t>(graph.entities.data());
        full.ptr_interfaces = reinterpret_cast<uintptr_t>(graph.interfaces.data());
        full.ptr_pads = reinterpret_cast<uintptr_t>(graph.pads.data());
        full.ptr_links = reinterpret_cast<uintptr_t>(graph.links.data());
        if (devices.ioctl(fd, MEDIA_IOC_G_TOPOLOGY, &full) < 0) {
            if (errno == ENOSPC) continue;  // grew since the count
            return std::nullopt;
        }
        if (full.topology_version != counts.topology_version) continue;
        graph.entities.resize(full.num_entities);
        graph.interfaces.resize(full.num_interfaces);
        graph.pads.resize(full.num_pads);
        graph.links.resize(full.num_links);
        return graph;
    }
    return std::nullopt;
}

// The first node whose device number is `number`.
std::string nodeWithNumber(VideoDevices& devices, const std::vector<std::string>& nodes, dev_t number) {
    for (const std::string& node : nodes) {
        struct stat info {};
        if (devices.stat(node, &info) == 0 && S_ISCHR(info.st_mode) && info.st_rdev == number) return node;
    }
    return {};
}

class OpenNode {
public:
    OpenNode(VideoDevices& devices, const std::string& path, int flags) : devices_(devices), fd_(devices.open(path, flags)) {}
    ~OpenNode() {
        if (fd_ >= 0) devices_.close(fd_);
    }
    OpenNode(const OpenNode&) = delete;
    OpenNode& operator=(const OpenNode&) = delete;
    int fd() const { return fd_; }

private:
    VideoDevices& devices_;
    int fd_;
};

}  // namespace

std::string MediaPipeline::describe() const {
    std::string text;
    for (const MediaPipelineStage& stage : stages)
        text += (text.empty() ? "" : " -> ") + stage.name + (stage.subdevice.empty() ? "" : " (" + stage.subdevice + ")");
    return text + " on " + mediaDevice;
}

std::optional<MediaPipeline> findMediaPipeline(VideoDevices& devices, const std::string& videoNode) {
    struct stat video {};
    if (devices.stat(videoNode, &video) != 0 || !S_ISCHR(video.st_mode)) return std::nullopt;
    for (const std::string& mediaDevice : devices.listMediaDevices()) {
        OpenNode media(devices, mediaDevice, O_RDWR | O_CLOEXEC);
        if (media.fd() < 0) continue;
        const std::optional<MediaGraph> graph = readMediaGraph(devices, media.fd());
        if (!graph) continue;
        const std::optional<uint32_t> videoEntity = graph->entityOfDevnode(MEDIA_INTF_T_V4L_VIDEO, video.st_rdev);
        if (!videoEntity) continue;
        // Upstream from the video node: each data link into one of the entity's sink pads.
        // Depth-first, the enabled links before the others, until a camera sensor.
        std::vector<const media_v2_link*> path;  // from the video node upstream
        std::function<bool(uint32_t, int)> reachSensor = [&](uint32_t entityId, int depth) {
            const media_v2_entity* entity = graph->entity(entityId);
            if (!entity) return false;
            if (entity->function == MEDIA_ENT_F_CAM_SENSOR) return true;
            if (depth == 8) return false;  // no board has pipelines this long: a loop
            std::vector<const media_v2_link*> upstream;
            for (const auto& link : graph->links) {
                if ((link.flags & MEDIA_LNK_FL_LINK_TYPE) != MEDIA_LNK_FL_DATA_LINK) continue;
                const media_v2_pad* sink = graph->pad(link.sink_id);
                if (sink && sink->entity_id == entityId) upstream.push_back(&link);
            }
            std::stable_partition(upstream.begin(), upstream.end(),
                                  [](const media_v2_link* l) { return (l->flags & MEDIA_LNK_FL_ENABLED) != 0; });
            for (const media_v2_link* link : upstream) {
                const media_v2_pad* source = graph->pad(link->source_id);
                if (!source) continue;
                path.push_back(link);
                if (reachSensor(source->entity_id, depth + 1)) return true;
                path.pop_back();
            }
            return false;
        };
        if (!reachSensor(*videoEntity, 0)) return std::nullopt;
        MediaPipeline pipeline;
        pipeline.mediaDevice = mediaDevice;
        const std::vector<std::string> subdevices = devices.listSubdevices();
        auto stageFor = [&](uint32_t entityId) {
            MediaPipelineStage stage;
            stage.entity = entityId;
            const media_v2_entity& entity = *graph->entity(entityId);
            stage.name.assign(entity.name, strnlen(entity.name, sizeof entity.name));
            if (const auto number = graph->subdeviceOf(entityId)) stage.subdevice = nodeWithNumber(devices, subdevices, *number);
            return stage;
        };
        // path runs from the video node upstream: walk it backwards, sensor first.
        for (auto it = path.rbegin(); it != path.rend(); ++it) {
            const media_v2_pad* source = graph->pad((*it)->source_id);
            const media_v2_pad* sink = graph->pad((*it)->sink_id);
            if (pipeline.stages.empty()) pipeline.stages.push_back(stageFor(source->entity_id));
            pipeline.stages.back().sourcePad = source->index;
            MediaPipelineStage next = stageFor(sink->entity_id);
            next.sinkPad = sink->index;
            pipeline.stages.push_back(next);
            pipeline.links.push_back({source->entity_id, source->index, sink->entity_id, sink->index,
                                      ((*it)->flags & MEDIA_LNK_FL_ENABLED) != 0, ((*it)->flags & MEDIA_LNK_FL_IMMUTABLE) != 0});
        }
        return pipeline;
    }
    return std::nullopt;
}

void configureMediaPipeline(VideoDevices& devices, const MediaPipeline& pipeline, uint32_t code, const cv::Size& size) {
    auto stageName = [&](uint32_t entity) {
        for (const auto& stage : pipeline.stages)
            if (stage.entity == entity) return stage.name;
        return std::string("entity ") + std::to_string(entity);
    };
    {
        OpenNode media(devices, pipeline.mediaDevice, O_RDWR | O_CLOEXEC);
        if (media.fd() < 0)
            throw CaptureError(pipeline.mediaDevice + ": cannot open (" + std::strerror(errno) + ")");
        for (const MediaPipelineLink& link : pipeline.links) {
            if (link.enabled || link.immutable) continue;
            media_link_desc desc {};
            desc.source.entity = link.sourceEntity;
            desc.source.index = static_cast<uint16_t>(link.sourcePad);
            desc.source.flags = MEDIA_PAD_FL_SOURCE;
            desc.sink.entity = link.sinkEntity;
            desc.sink.index = static_cast<uint16_t>(link.sinkPad);
            desc.sink.flags = MEDIA_PAD_FL_SINK;
            desc.flags = MEDIA_LNK_FL_ENABLED;
            if (devices.ioctl(media.fd(), MEDIA_IOC_SETUP_LINK, &desc) < 0)
                throw CaptureError(pipeline.mediaDevice + ": cannot enable the link " + stageName(link.sourceEntity) + ":" +
                                   std::to_string(link.sourcePad) + " -> " + stageName(link.sinkEntity) + ":" +
                                   std::to_string(link.sinkPad) + " (" + std::strerror(errno) + ")");
        }
    }
    const auto bayer = bayerFormatForMediaBus(code);
    const std::string wanted = std::to_string(size.width) + "x" + std::to_string(size.height) + " " +
                               (bayer ? bayer->toString() : std::string("code ") + std::to_string(code));
    // Between the sensor and the video node: the receivers and bridges.
    for (std::size_t i = 1; i + 1 < pipeline.stages.size(); ++i) {
        const MediaPipelineStage& stage = pipeline.stages[i];
        if (stage.subdevice.empty())
            throw CaptureError(pipeline.mediaDevice + ": " + stage.name + " lies between the sensor and the video node but "
                               "has no sub-device node to set its format on");
        OpenNode node(devices, stage.subdevice, O_RDWR | O_CLOEXEC);
        if (node.fd() < 0) throw CaptureError(stage.subdevice + ": cannot open (" + std::strerror(errno) + ")");
        for (const uint32_t pad : {stage.sinkPad, stage.sourcePad}) {
            v4l2_subdev_format fmt {};
            fmt.which = V4L2_SUBDEV_FORMAT_ACTIVE;
            fmt.pad = pad;
            fmt.format.width = static_cast<uint32_t>(size.width);
            fmt.format.height = static_cast<uint32_t>(size.height);
            fmt.format.code = code;
            fmt.format.field = V4L2_FIELD_NONE;
            const std::string where = stage.subdevice + " (" + stage.name + ") pad " + std::to_string(pad);
            if (devices.ioctl(node.fd(), VIDIOC_SUBDEV_S_FMT, &fmt) < 0) {
                const int error = errno;
                // A source pad whose format follows the sink (routing drivers refuse to set it): as it is.
                fmt.format = {};
                if (pad != stage.sourcePad || devices.ioctl(node.fd(), VIDIOC_SUBDEV_G_FMT, &fmt) < 0)
                    throw CaptureError(where + ": cannot set " + wanted + " (" + std::strerror(error) + ")");
            }
            if (fmt.format.width != static_cast<uint32_t>(size.width) || fmt.format.height != static_cast<uint32_t>(size.height) ||
                fmt.format.code != code) {
                const auto got = bayerFormatForMediaBus(fmt.format.code);
                throw CaptureError(where + ": asked for the sensor's " + wanted + ", it took " +
                                   std::to_string(fmt.format.width) + "x" + std::to_string(fmt.format.height) + " " +
                                   (got ? got->toString() : "code " + std::to_string(fmt.format.code)) +
                                   " (a pipeline that scales or converts is media-ctl's to set: --v4l2-pipeline off)");
            }
        }
    }
}

}  // namespace stereoisp
