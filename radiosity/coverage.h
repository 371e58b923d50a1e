// The covered fraction of a receiver: the share of its cosine-weighted
// hemisphere in which the first surface seen is the front of a patch. It is
// what the receiver's form factors must add up to (Cohen & Wallace 1993,
// sec. 4.9: sum_j F_ij = 1 in an enclosure), estimated here by rays alone,
// independently of any form factor. A receiver none of whose rays escape
// or meet a back face is enclosed: its factors are normalised to 1 (full
// rows, form_factor.cpp; the hierarchy's leaves, hierarchy_gather.cpp), so
// that an error e in a row sum does not become e / (1 - rho) in B (a white
// room, rho = 0.9, amplifies it tenfold; the furnace at 0.999, a
// thousandfold). Elsewhere the rays' noise (about sqrt(c (1 - c) / n)) is
// larger than the factors' own error, and nothing is normalised.
#pragma once

#include <cstdint>
#include <vector>

#include "radiosity/patch_set.h"
#include "radiosity/ray_caster.h"

namespace rad {

struct CoverageOptions {
  // Rays per receiver, stratified over its area and its hemisphere. With
  // n rays a gap that covers a fraction p of the hemisphere goes unseen
  // with probability (1 - p)^n: 256 find a 1% opening 92 times in 100.
  int rays = 256;
  std::uint64_t seed = 1;
};

// For each patch, the fraction of its rays whose first hit is the front of
// a patch (`rays` is built over `patches`). Parallel over patches; each is
// a function of (seed, index) alone.
std::vector<float> covered_fractions(const PatchSet& patches, const RayCaster& rays,
                                     const CoverageOptions& options = {});

}  // namespace rad
