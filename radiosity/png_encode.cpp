#include "radiosity/png_encode.h"

#include <png.h>
#include <zlib.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "parallel/threading.h"

namespace rad {

namespace {

constexpr std::size_t kChannels = 3;
// Raw bytes per deflate piece: pieces start with an empty window, so a
// piece well over deflate's 32 KB window loses little to the cut (the
// Cornell box's image: 13 pieces).
constexpr std::size_t kPieceBytes = 64 * 1024;
// libpng's defaults for filtered rows.
constexpr int kLevel = 6;
constexpr int kMemLevel = 8;

int paeth_predictor(int a, int b, int c) {
  const int p = a + b - c;
  const int pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
  if (pa <= pb && pa <= pc) return a;
  return pb <= pc ? b : c;
}

// Row filtered by PNG filter `type` (PNG 2nd ed. section 9.2; `prior` is
// the row above, zeros for the first) into out[1..], type in out[0].
void filter_row(int type, const unsigned char* row, const unsigned char* prior, std::size_t n,
                unsigned char* out) {
  out[0] = static_cast<unsigned char>(type);
  for (std::size_t i = 0; i < n; ++i) {
    const int a = i >= kChannels ? row[i - kChannels] : 0;
    const int b = prior[i];
    const int c = i >= kChannels ? prior[i - kChannels] : 0;
    const int predicted = type == 1   ? a
                          : type == 2 ? b
                          : type == 3 ? (a + b) / 2
                          : type == 4 ? paeth_predictor(a, b, c)
                                      : 0;
    out[i + 1] = static_cast<unsigned char>(row[i] - predicted);
  }
}

// The filter with the least sum of the filtered bytes taken as signed, the
// heuristic libpng uses (PNG 2nd ed. section 12.8).
void filter_best(const unsigned char* row, const unsigned char* prior, std::size_t n,
                 unsigned char* out, std::vector<unsigned char>& trial) {
  std::uint64_t best = UINT64_MAX;
  for (int type = 0; type < 5; ++type) {
    filter_row(type, row, prior, n, trial.data());
    std::uint64_t sum = 0;
    for (std::size_t i = 1; i <= n; ++i) sum += std::abs(static_cast<signed char>(trial[i]));
    if (sum < best) {
      best = sum;
      std::copy(trial.begin(), trial.begin() + static_cast<std::ptrdiff_t>(n + 1), out);
    }
  }
}

struct Piece {
  std::vector<unsigned char> deflated;
  uLong adler = 1;
  std::size_t raw_bytes = 0;
  bool ok = false;
};

// Rows [first, last) filtered and deflated as a raw stream ended by a sync
// flush, or finished where `final`. No exception leaves (a TBB task).
Piece deflate_rows(const unsigned char* rgb, std::size_t row_bytes, std::size_t first,
                   std::size_t last, bool final) noexcept {
  Piece piece;
  try {
    const std::vector<unsigned char> zeros(row_bytes, 0);
    std::vector<unsigned char> raw((last - first) * (row_bytes + 1)), trial(row_bytes + 1);
    for (std::size_t y = first; y < last; ++y)
      filter_best(rgb + y * row_bytes, y > 0 ? rgb + (y - 1) * row_bytes : zeros.data(), row_bytes,
                  raw.data() + (y - first) * (row_bytes + 1), trial);
    piece.raw_bytes = raw.size();
    piece.adler = adler32(adler32(0, nullptr, 0), raw.data(), static_cast<uInt>(raw.size()));
    z_stream z{};
    if (deflateInit2(&z, kLevel, Z_DEFLATED, -MAX_WBITS, kMemLevel, Z_FILTERED) != Z_OK)
      return piece;
    // The bound covers a finished stream; a sync flush adds an empty
    // stored block of 5 bytes at most.
    piece.deflated.resize(deflateBound(&z, static_cast<uLong>(raw.size())) + 16);
    z.next_in = raw.data();
    z.avail_in = static_cast<uInt>(raw.size());
    z.next_out = piece.deflated.data();
    z.avail_out = static_cast<uInt>(piece.deflated.size());
    const int result = deflate(&z, final ? Z_FINISH : Z_SYNC_FLUSH);
    piece.ok = (final ? result == Z_STREAM_END : result == Z_OK) && z.avail_in == 0;
    piece.deflated.resize(piece.deflated.size() - z.avail_out);
    deflateEnd(&z);
  } catch (...) {
    piece.ok = false;
  }
  return piece;
}

// The image's zlib stream, as IDAT pieces: the header before the first
// piece, the Adler-32 of the whole (combined from the pieces') after the
// last.
bool deflate_image(int width, int height, const unsigned char* rgb, std::vector<Piece>& pieces) {
  const std::size_t row_bytes = kChannels * static_cast<std::size_t>(width);
  const std::size_t rows = static_cast<std::size_t>(height);
  const std::size_t rows_per_piece = std::max<std::size_t>(1, kPieceBytes / (row_bytes + 1));
  pieces.resize((rows + rows_per_piece - 1) / rows_per_piece);
  parallel::for_each_index(pieces.size(), 1, [&](std::size_t k) {
    const std::size_t first = k * rows_per_piece;
    pieces[k] = deflate_rows(rgb, row_bytes, first, std::min(rows, first + rows_per_piece),
                             k + 1 == pieces.size());
  });
  uLong adler = adler32(0, nullptr, 0);
  for (const Piece& p : pieces) {
    if (!p.ok) return false;
    adler = adler32_combine(adler, p.adler, static_cast<z_off_t>(p.raw_bytes));
  }
  // CMF: deflate, 32 KB window; FLG: the default level, a check that makes
  // CMF * 256 + FLG a multiple of 31 (RFC 1950 section 2.2).
  const std::array<unsigned char, 2> header{0x78, 0x9c};
  pieces.front().deflated.insert(pieces.front().deflated.begin(), header.begin(), header.end());
  for (int shift = 24; shift >= 0; shift -= 8)
    pieces.back().deflated.push_back(static_cast<unsigned char>(adler >> shift));
  return true;
}

struct PngError {
  std::array<char, 256> message{};
};

// libpng reports errors by longjmp: nothing with a destructor is made
// after the setjmp.
[[noreturn]] void on_png_error(png_structp png, png_const_charp message) {
  auto* error = static_cast<PngError*>(png_get_error_ptr(png));
  std::snprintf(error->message.data(), error->message.size(), "%s", message);
  png_longjmp(png, 1);
}

void on_png_warning(png_structp, png_const_charp) {}

// The signature, IHDR and the sRGB chunks by libpng, then the pieces as
// IDAT chunks and IEND.
bool write_chunks(std::FILE* file, int width, int height, const std::vector<Piece>& pieces,
                  PngError& error) {
  png_structp png =
      png_create_write_struct(PNG_LIBPNG_VER_STRING, &error, on_png_error, on_png_warning);
  if (!png) return false;
  png_infop info = png_create_info_struct(png);
  if (!info || setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return false;
  }
  png_init_io(png, file);
  png_set_IHDR(png, info, static_cast<png_uint_32>(width), static_cast<png_uint_32>(height), 8,
               PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  png_set_sRGB_gAMA_and_cHRM(png, info, PNG_sRGB_INTENT_PERCEPTUAL);
  png_write_info(png, info);
  static constexpr png_byte kIdat[5] = "IDAT", kIend[5] = "IEND";
  for (const Piece& p : pieces) png_write_chunk(png, kIdat, p.deflated.data(), p.deflated.size());
  png_write_chunk(png, kIend, nullptr, 0);
  png_destroy_write_struct(&png, &info);
  return true;
}

}  // namespace

bool encode_png(std::FILE* file, int width, int height, const unsigned char* rgb,
                std::string& error) {
  std::vector<Piece> pieces;
  if (width <= 0 || height <= 0 || !deflate_image(width, height, rgb, pieces)) {
    error = "zlib could not deflate the rows";
    return false;
  }
  PngError png_error;
  if (!write_chunks(file, width, height, pieces, png_error)) {
    error = png_error.message.data();
    return false;
  }
  return true;
}

}  // namespace rad
