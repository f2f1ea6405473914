#pragma once
// `stereoisp ctl` (talk to a running daemon's control endpoint) and `stereoisp keygen`
// (CURVE key pairs for the daemon and its clients).

namespace stereoisp {

int ctlCommand(int argc, char** argv);
int keygenCommand(int argc, char** argv);

}  // namespace stereoisp
