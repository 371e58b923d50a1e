#include "parallel/threading.h"

#include <algorithm>

namespace rad::parallel {

void for_each_index(std::size_t n, std::size_t grain,
                    const std::function<void(std::size_t)>& body) {
  for_chunks(n, grain, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) body(i);
  });
}

double ordered_sum(std::size_t n, std::size_t grain,
                   const std::function<double(std::size_t)>& term) {
  if (n == 0) return 0.0;
  const std::vector<double> partial =
      per_chunk<double>(n, grain, [&](std::size_t begin, std::size_t end) {
        double sum = 0.0;
        for (std::size_t i = begin; i < end; ++i) sum += term(i);
        return sum;
      });
  double total = 0.0;
  for (double p : partial) total += p;
  return total;
}

std::vector<std::size_t> chunk_offsets(
    std::size_t n, std::size_t grain,
    const std::function<std::size_t(std::size_t begin, std::size_t end)>& count) {
  grain = std::max<std::size_t>(grain, 1);
  const std::size_t chunks = (n + grain - 1) / grain;
  std::vector<std::size_t> offsets(chunks + 1, 0);
  for_chunks(n, grain, [&](std::size_t begin, std::size_t end) {
    offsets[begin / grain + 1] = count(begin, end);
  });
  for (std::size_t c = 0; c < chunks; ++c) offsets[c + 1] += offsets[c];
  return offsets;
}

std::vector<std::size_t> flag_offsets(std::span<const std::uint8_t> flags, std::size_t grain) {
  return chunk_offsets(flags.size(), grain, [&](std::size_t begin, std::size_t end) {
    std::size_t n = 0;
    for (std::size_t i = begin; i < end; ++i) n += flags[i] != 0 ? 1 : 0;
    return n;
  });
}

std::vector<std::uint32_t> flagged_indices(std::span<const std::uint8_t> flags, std::size_t grain) {
  const std::vector<std::size_t> before = flag_offsets(flags, grain);
  std::vector<std::uint32_t> out(before.back());
  for_chunks(flags.size(), grain, [&](std::size_t begin, std::size_t end) {
    std::size_t next = before[begin / grain];
    for (std::size_t i = begin; i < end; ++i)
      if (flags[i]) out[next++] = static_cast<std::uint32_t>(i);
  });
  return out;
}

}  // namespace rad::parallel
