#pragma once
// `stereoisp view`: a live web page of what stereoispd publishes. One more subscriber of the
// stream (it never slows the daemon: a slow viewer loses frames at its high-water mark) and a
// small HTTP server on loopback serving the page (clients/viewer/index.html, embedded), the
// latest RGB and single-view images (PNG) and colour-mapped disparity (JPEG), and the state as JSON.
//
// ZeroMQ reconnects by itself, so a daemon that restarts is picked up again; without a
// message for `staleS` the page says "no stream".
//
// Thread rules: one thread receives, the HTTP server's threads read; the state between them
// is guarded by one mutex.

#include <iosfwd>
#include <string>

#include "clients/subscriber.h"

namespace stereoisp {

struct ViewerOptions {
    std::string endpoint;                // the daemon's publish endpoint
    std::string http = "127.0.0.1:8080";  // where the page is served; port 0 = any free one
    CurveClientKeys curve;
    double staleS = 2.0;                 // "no stream" after this long without a message
    int jpegQuality = 90;  // of the disparity colour map
};

// The page's camera line: what the restorer's colour stages used for the last frame (light,
// white balance and whether it was estimated; nothing for the paper's sRGB mosaics) and the
// rig's auto exposure from the last stats (exposure, gain, level against target); "" without
// either.
std::string cameraSummary(const v1::ColourInfo* colour, const v1::AutoExposure* exposure);
// The noise models the restorer used for the last frame (variance = a x + b of the normalised
// signal): the primary's, and the secondary's where the fusion weighed its view by its own; ""
// where the source gave none. Shown after the camera line.
std::string noiseSummary(const v1::FrameInfo& info);

// Serves until SIGINT / SIGTERM; prints the page's address to `log` first. Returns the exit
// status (0 stopped, 2 the address could not be bound).
int runViewer(const ViewerOptions& options, std::ostream& log);

}  // namespace stereoisp
