#!/usr/bin/python3
"""Example subscriber for stereoispd, in Python with Debian's python3-zmq and python3-protobuf.

    PYTHONPATH=build/python /usr/bin/python3 clients/python/subscribe.py ipc:///tmp/stereoispd.ipc --count 10

Prints one line per frame and, with --out DIR, writes each RGB image as a binary PPM
(no imaging library needed). The generated schema modules come from the build
(build/python/stereoisp/v1/*_pb2.py, made from proto/stereoisp/v1/*.proto).
"""
import argparse
import os
import struct
import sys

import zmq

from stereoisp.v1 import messages_pb2


def write_ppm(path, image):
    if image.encoding != "rgb8":
        return
    with open(path, "wb") as out:
        out.write(b"P6\n%d %d\n255\n" % (image.width, image.height))
        for row in range(image.height):
            start = row * image.step
            out.write(image.data[start:start + 3 * image.width])


def disparity_summary(frame):
    values = struct.unpack("<%df" % (frame.disparity.width * frame.disparity.height), frame.disparity.data)
    measured = [v for v, code in zip(values, frame.validity.data) if code == messages_pb2.DISPARITY_MEASURED]
    filled = sum(1 for code in frame.validity.data if code == messages_pb2.DISPARITY_FILLED)
    if not measured:
        return "no measured disparity"
    return "disparity %.1f..%.1f px, %.0f %% measured, %.0f %% filled" % (
        min(measured), max(measured), 100.0 * len(measured) / len(values), 100.0 * filled / len(values))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("endpoint")
    parser.add_argument("--count", type=int, default=0, help="stop after N frames (default: until end of stream)")
    parser.add_argument("--out", help="folder for rgb_NNNNNN.ppm files")
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds without a message before giving up")
    args = parser.parse_args()

    socket = zmq.Context.instance().socket(zmq.SUB)
    for topic in (b"rgb", b"disparity", b"stats"):
        socket.setsockopt(zmq.SUBSCRIBE, topic)
    socket.connect(args.endpoint)
    if args.out:
        os.makedirs(args.out, exist_ok=True)

    frames = 0
    while args.count == 0 or frames < args.count:
        if not socket.poll(int(args.timeout * 1000)):
            print("no message from %s for %g s" % (args.endpoint, args.timeout), file=sys.stderr)
            return 1
        topic, payload = socket.recv_multipart()[:2]
        if topic == b"rgb":
            frame = messages_pb2.RgbFrame.FromString(payload)
            info = frame.info
            print("rgb %6d  %dx%d %s  latency %.1f ms  skew %d ns  restorer %s"
                  % (info.sequence, frame.image.width, frame.image.height, frame.image.encoding,
                     info.latency_ns / 1e6, info.pair_skew_ns, info.restorer))
            if args.out:
                write_ppm(os.path.join(args.out, "rgb_%06d.ppm" % info.sequence), frame.image)
        elif topic == b"disparity":
            frame = messages_pb2.DisparityFrame.FromString(payload)
            print("disparity %6d  %s  matcher %s" % (frame.info.sequence, disparity_summary(frame), frame.info.matcher))
            frames += 1
        elif topic == b"stats":
            stats = messages_pb2.PipelineStats.FromString(payload)
            if stats.end_of_stream:
                print("end of stream after %d pairs%s" % (stats.pairs_published,
                                                          ", error: " + stats.error if stats.error else ""))
                return 1 if stats.error else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
