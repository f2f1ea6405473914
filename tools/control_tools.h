#pragma once
// `stereoisp ctl` (talk to a running daemon's control endpoint) and `stereoisp keygen`
// (CURVE key pairs for the daemon and its clients).

#include "clients/subscriber.h"
#include "common/cli.h"

namespace stereoisp {

// --curve-server-key FILE and --curve-key FILE of sub, view and ctl (both or neither).
CurveClientKeys curveClientKeys(const CommandLine& cli);

int ctlCommand(int argc, char** argv);
int keygenCommand(int argc, char** argv);

}  // namespace stereoisp
