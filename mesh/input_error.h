// Input errors: bad scenes, files or options. They carry the file and, where
// there is one, the line, so the command line can print one clear line.
#pragma once

#include <stdexcept>
#include <string>

namespace rad {

class InputError : public std::runtime_error {
 public:
  InputError(std::string file, int line, const std::string& message);
  InputError(std::string file, const std::string& message)
      : InputError(std::move(file), 0, message) {}
  const std::string& file() const { return file_; }
  int line() const { return line_; }
  const std::string& message() const { return message_; }

 private:
  std::string file_;
  int line_;
  std::string message_;
};

}  // namespace rad
