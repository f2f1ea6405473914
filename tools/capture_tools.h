#pragma once
// `stereoisp record` and `stereoisp devices`: the commands that talk to cameras.

namespace stereoisp {

int recordCommand(int argc, char** argv);
int devicesCommand(int argc, char** argv);
int rigCommand(int argc, char** argv);

}  // namespace stereoisp
