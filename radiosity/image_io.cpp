#include "radiosity/image_io.h"

#include <dlfcn.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <stdexcept>

#include "mesh/atomic_file.h"
#include "mesh/display.h"
#include "mesh/input_error.h"
#include "parallel/threading.h"
#include "radiosity/image_codec.h"
#include "radiosity/png_encode.h"

namespace rad {

namespace {

struct Codec {
  RadImageWriteFn write = nullptr;
  RadImageReadFn read = nullptr;
};

// The module beside the running program, else where the build put it.
std::vector<std::filesystem::path> codec_candidates() {
  std::vector<std::filesystem::path> out;
  std::array<char, 4096> self{};
  const ssize_t n = readlink("/proc/self/exe", self.data(), self.size() - 1);
  if (n > 0)
    out.push_back(
        std::filesystem::path(std::string(self.data(), static_cast<std::size_t>(n))).parent_path() /
        RADIOSITY_CODEC_NAME);
  out.push_back(std::filesystem::path(RADIOSITY_CODEC_DIR) / RADIOSITY_CODEC_NAME);
  return out;
}

const Codec& codec() {
  static Codec codec;
  static std::string failure;
  static std::once_flag once;
  std::call_once(once, [] {
    for (const auto& path : codec_candidates()) {
      void* handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
      if (!handle) {
        if (failure.empty()) failure = dlerror();
        continue;
      }
      codec.write = reinterpret_cast<RadImageWriteFn>(dlsym(handle, "rad_image_write"));
      codec.read = reinterpret_cast<RadImageReadFn>(dlsym(handle, "rad_image_read"));
      if (codec.write && codec.read) return;
      failure = path.string() + ": not the image codec module";
    }
  });
  if (!codec.write || !codec.read)
    throw std::runtime_error(
        "cannot load the OpenImageIO codec module (" RADIOSITY_CODEC_NAME "): " + failure);
  return codec;
}

// PNG through libpng and zlib (png_encode.h), not OpenImageIO: loading the
// OpenImageIO module, with its ~260 libraries, took 0.3 s and left 120 MB
// resident, three times what the Cornell box's solve holds.
void write_png(const Image& image, const std::string& path, double exposure) {
  std::vector<unsigned char> bytes(image.pixels.size());
  parallel::for_chunks(bytes.size(), 1 << 14, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i)
      bytes[i] = static_cast<unsigned char>(
          std::lround(255.0 * mesh::srgb_encode(image.pixels[i] * exposure)));
  });
  mesh::AtomicFile file(path);
  std::FILE* f = std::fopen(file.temp_path().c_str(), "wb");
  if (!f) throw InputError(path, std::string("cannot write image: ") + std::strerror(errno));
  std::string error;
  const bool encoded = encode_png(f, image.width, image.height, bytes.data(), error);
  const bool flushed = std::fflush(f) == 0 && !std::ferror(f);
  const int saved_errno = errno;
  const bool closed = std::fclose(f) == 0;
  if (!encoded) throw InputError(path, "cannot write image: " + error);
  if (!flushed || !closed)
    throw InputError(path, std::string("cannot write image: ") + std::strerror(saved_errno));
  file.commit();
}

}  // namespace

void write_image(const Image& image, const std::string& path, double exposure) {
  std::string ext = std::filesystem::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext != ".png" && ext != ".exr")
    throw InputError(path, "unknown image format '" + ext + "' (expected .png or .exr)");
  if (ext == ".png") return write_png(image, path, exposure);
  const Codec& c = codec();
  mesh::AtomicFile file(path);
  std::array<char, 1024> error{};
  if (c.write(file.temp_path().c_str(), path.c_str(), image.width, image.height, nullptr,
              image.pixels.data(), error.data(), error.size()) != 0)
    throw InputError(path, error.data());
  file.commit();
}

Image read_image(const std::string& path) {
  const Codec& c = codec();
  std::array<char, 1024> error{};
  Image image;
  if (c.read(path.c_str(), &image.width, &image.height, nullptr, error.data(), error.size()) != 0)
    throw InputError(path, error.data());
  image.pixels.resize(3 * static_cast<std::size_t>(image.width) * image.height);
  if (c.read(path.c_str(), &image.width, &image.height, image.pixels.data(), error.data(),
             error.size()) != 0)
    throw InputError(path, error.data());
  return image;
}

}  // namespace rad
