#include "mesh/atomic_file.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <stdexcept>

#include "mesh/input_error.h"

namespace rad::mesh {

namespace {
std::string make_temp_path(const std::string& path) {
  static std::atomic<int> counter{0};
  const std::filesystem::path p(path);
  const std::string stem = p.stem().string(), ext = p.extension().string();
  const std::string name =
      "." + stem + ".tmp" + std::to_string(::getpid()) + "_" + std::to_string(counter++) + ext;
  return (p.parent_path() / name).string();
}
}  // namespace

AtomicFile::AtomicFile(std::string path)
    : path_(std::move(path)), temp_path_(make_temp_path(path_)) {}

AtomicFile::~AtomicFile() {
  unmap();
  if (!committed_) {
    if (out_.is_open()) out_.close();
    std::error_code ec;
    std::filesystem::remove(temp_path_, ec);
  }
}

std::ofstream& AtomicFile::stream(std::ios::openmode mode) {
  if (!out_.is_open()) {
    out_.open(temp_path_, mode | std::ios::out | std::ios::trunc);
    if (!out_) throw InputError(path_, "cannot write file (is the folder there and writable?)");
  }
  return out_;
}

char* AtomicFile::map(std::size_t bytes) {
  if (out_.is_open() || fd_ >= 0 || bytes == 0)
    throw std::logic_error("AtomicFile::map: once, non-empty, without stream()");
  fd_ = ::open(temp_path_.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
  if (fd_ < 0) throw InputError(path_, "cannot write file (is the folder there and writable?)");
  // posix_fallocate, not ftruncate: a sparse file's pages would be given
  // blocks as they are written, and a full disk would then kill the
  // process with SIGBUS.
  const int reserved = ::posix_fallocate(fd_, 0, static_cast<off_t>(bytes));
  if (reserved != 0)
    throw InputError(path_, reserved == ENOSPC
                                ? std::string("write failed (disk full?)")
                                : "cannot write file: " + std::string(std::strerror(reserved)));
  void* at = ::mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, 0);
  if (at == MAP_FAILED)
    throw InputError(path_, "cannot write file: " + std::string(std::strerror(errno)));
  mapped_ = at;
  mapped_bytes_ = bytes;
  return static_cast<char*>(at);
}

bool AtomicFile::unmap() {
  if (mapped_) ::munmap(mapped_, mapped_bytes_);
  mapped_ = nullptr;
  const bool closed = fd_ < 0 || ::close(fd_) == 0;
  fd_ = -1;
  return closed;
}

void AtomicFile::commit() {
  if (!unmap()) throw InputError(path_, "write failed (disk full?)");
  if (out_.is_open()) {
    out_.flush();
    const bool good = static_cast<bool>(out_);
    out_.close();
    if (!good) throw InputError(path_, "write failed (disk full?)");
  }
  std::error_code ec;
  std::filesystem::rename(temp_path_, path_, ec);
  if (ec) throw InputError(path_, "cannot write file: " + ec.message());
  committed_ = true;
}

}  // namespace rad::mesh
