// Output files appear whole or not at all: everything is written to a
// temporary beside the target and renamed over it on commit().
#pragma once

#include <fstream>
#include <string>

namespace rad::mesh {

class AtomicFile {
 public:
  explicit AtomicFile(std::string path);
  ~AtomicFile();  // removes the temporary unless committed
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  // Path to write to (same folder and extension as the target, so that
  // libraries choosing a format by extension still work).
  const std::string& temp_path() const { return temp_path_; }
  const std::string& path() const { return path_; }
  // An ofstream on the temporary, opened on first use.
  std::ofstream& stream(std::ios::openmode mode = std::ios::binary);
  // Closes the stream (if any), checks it, renames. Throws InputError on failure.
  void commit();

 private:
  std::string path_, temp_path_;
  std::ofstream out_;
  bool committed_ = false;
};

}  // namespace rad::mesh
