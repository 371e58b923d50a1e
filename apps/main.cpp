// The `radiosity` executable.
#include "apps/command_line.h"

int main(int argc, char** argv) {
  return rad::app::run_command_line(argc, argv);
}
