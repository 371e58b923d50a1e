// Input errors: bad scenes, files or options. They carry the file and, where
// there is one, the line, so the command line can print one clear line
// (control characters in a file name are escaped, so it stays one line).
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

// "FILE:LINE", or "FILE" where the line is unknown (0), as the messages
// name a place.
std::string file_and_line(const std::string& file, int line);

// Throws the InputError a bad input file deserves before it is read: that
// it does not exist or cannot be read, or is not a regular file (a folder,
// a FIFO or a device such as /dev/zero would block or never end).
void require_input_file(const std::string& path);

// The whole of an input file (require_input_file first): throws InputError
// when it cannot be opened or read.
std::string read_input_file(const std::string& path);

// The file name's extension in lower case, with its dot (".glb"), as the
// formats are chosen by it.
std::string lowercase_extension(const std::string& path);

}  // namespace rad
