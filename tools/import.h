#pragma once
// `stereoisp import`: raw stills (DNG and other camera raw) into a recording that replays
// through the daemon, so two raw captures are enough to try it on a real camera.

namespace stereoisp {

int importCommand(int argc, char** argv);

}  // namespace stereoisp
