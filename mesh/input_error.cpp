#include "mesh/input_error.h"

namespace rad {

namespace {
std::string format_input_error(const std::string& file, int line, const std::string& message) {
  std::string where = file;
  if (line > 0) where += ":" + std::to_string(line);
  return where.empty() ? message : where + ": " + message;
}
}  // namespace

InputError::InputError(std::string file, int line, const std::string& message)
    : std::runtime_error(format_input_error(file, line, message)),
      file_(std::move(file)),
      line_(line),
      message_(message) {}

}  // namespace rad
