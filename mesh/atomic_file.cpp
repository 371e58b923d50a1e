#include "mesh/atomic_file.h"

#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <filesystem>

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

void AtomicFile::commit() {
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
