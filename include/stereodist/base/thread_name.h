// Names for the program's threads, as top -H, ps -L, gdb and perf show them.
#pragma once

namespace stereodist {

// Names the calling thread (the kernel keeps 15 characters: longer names are cut). Best
// effort: a name that cannot be set changes nothing else.
void SetThreadName(const char* name);

}  // namespace stereodist
