// The `radiosity` command line as a function, so that main stays one line
// and the option parser can be driven in-process (tests/fuzz).
#pragma once

namespace rad::app {

// Parses the arguments, runs the subcommand and returns the exit code:
// 0 done, 2 a bad input or option (one line "radiosity: error: ..." on
// stderr), 3 an internal error. Never throws.
int run_command_line(int argc, const char* const* argv);

}  // namespace rad::app
