// PNG encoding in parallel. libpng filters and deflates the rows on one
// thread: 41 ms of the Cornell box's 512 x 512 image, a sixth of its whole
// predicted time at 16 workers (issue 17). Here the rows are filtered and
// deflated in fixed pieces in parallel, each piece a raw deflate stream
// ended on a byte boundary (a sync flush; the last one finished), so that
// the pieces laid end to end are one zlib stream (RFC 1950/1951, as pigz
// makes it), and libpng writes the chunks around them. The pieces depend on
// the image's size only: the file is the same bytes on any thread count.
#pragma once

#include <cstdio>
#include <string>

namespace rad {

// 8-bit RGB rows (3 * width bytes each, top row first) as an sRGB PNG to
// `file`. False, with the reason in `error`, where libpng or zlib fails.
bool encode_png(std::FILE* file, int width, int height, const unsigned char* rgb,
                std::string& error);

}  // namespace rad
