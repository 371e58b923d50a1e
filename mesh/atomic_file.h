// Output files appear whole or not at all: everything is written to a
// temporary beside the target and renamed over it on commit().
#pragma once

#include <cstddef>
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
  // The temporary sized `bytes` and mapped for writing, for an encoder
  // that fills it in parallel: its page-cache pages are then first written
  // by many threads (the Cornell box's 1.8 MB PLY: 4 ms of write system
  // calls on one, issue 17). Its blocks are reserved first, so a full disk
  // is an InputError here, not a SIGBUS in the encoder. Not with stream().
  char* map(std::size_t bytes);
  // Closes the stream or the mapping (if any), checks it, renames. Throws
  // InputError on failure.
  void commit();

 private:
  bool unmap();  // false where closing the file failed

  std::string path_, temp_path_;
  std::ofstream out_;
  int fd_ = -1;
  void* mapped_ = nullptr;
  std::size_t mapped_bytes_ = 0;
  bool committed_ = false;
};

}  // namespace rad::mesh
