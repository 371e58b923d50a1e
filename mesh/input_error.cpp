#include "mesh/input_error.h"

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace rad {

namespace {
// Control characters as C escapes: a newline in a path must not split the
// one-line error.
std::string printable(const std::string& text) {
  std::string out;
  for (unsigned char c : text) {
    if (c == '\n') {
      out += "\\n";
    } else if (c < 0x20 || c == 0x7f) {
      char code[8];
      std::snprintf(code, sizeof code, "\\x%02x", c);
      out += code;
    } else {
      out += static_cast<char>(c);
    }
  }
  return out;
}

std::string format_input_error(const std::string& file, int line, const std::string& message) {
  const std::string where = file_and_line(printable(file), line);
  return where.empty() ? printable(message) : where + ": " + printable(message);
}
}  // namespace

std::string file_and_line(const std::string& file, int line) {
  std::string where = file;
  if (line > 0) {
    where += ':';
    where += std::to_string(line);
  }
  return where;
}

InputError::InputError(std::string file, int line, const std::string& message)
    : std::runtime_error(format_input_error(file, line, message)),
      file_(std::move(file)),
      line_(line),
      message_(message) {}

void require_input_file(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code error;
  const fs::file_status status = fs::status(path, error);
  if (error || !fs::exists(status)) throw InputError(path, "cannot open file (it does not exist)");
  if (fs::is_directory(status)) throw InputError(path, "is a folder, not a file");
  if (!fs::is_regular_file(status))
    throw InputError(path, "is not a regular file (a device or a FIFO cannot be read as input)");
  if (access(path.c_str(), R_OK) != 0) throw InputError(path, "cannot open file (not readable)");
}

std::string read_input_file(const std::string& path) {
  require_input_file(path);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "cannot open file");
  std::ostringstream buffer;
  buffer << in.rdbuf();
  if (in.bad()) throw InputError(path, "cannot read file");
  return buffer.str();
}

std::string lowercase_extension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

}  // namespace rad
