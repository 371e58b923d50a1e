// The covered fraction of a receiver: the share of its cosine-weighted
// hemisphere in which the first surface seen is the front of a patch. It is
// what the receiver's form factors must add up to (Cohen & Wallace 1993,
// sec. 4.9: sum_j F_ij = 1 in an enclosure), estimated here by rays alone,
// independently of any form factor. A receiver whose rays all meet a front,
// on a surface none of whose rays escape, is enclosed: its factors are
// normalised to 1 (full rows, form_factor.cpp; the hierarchy's leaves,
// hierarchy/gather.cpp), so that an error e in a row sum does not become
// e / (1 - rho) in B (a white room, rho = 0.9, amplifies it tenfold; the
// furnace at 0.999, a thousandfold). Elsewhere the rays' noise (about
// sqrt(c (1 - c) / n)) is larger than the factors' own error, and nothing
// is normalised.
#pragma once

#include <cstddef>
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
  // enclosed_patches(): at most this many rays in all (at least 16 per
  // patch), and a surface is enclosed only on at least min_surface_rays.
  std::size_t ray_budget = 4'000'000;
  int min_surface_rays = 256;
  std::uint64_t seed = 1;
};

// What a receiver's rays met first: the front of a patch, nothing (they
// escaped the scene), or else the back of a patch.
struct Coverage {
  std::uint32_t rays = 0, front = 0, escaped = 0;
  double covered_fraction() const { return rays > 0 ? static_cast<double>(front) / rays : 0.0; }
};

// Per patch (`rays` is built over `patches`). Parallel over patches; each
// is a function of (seed, index) alone.
std::vector<Coverage> coverage(const PatchSet& patches, const RayCaster& rays,
                               const CoverageOptions& options = {});

// Per patch, whether it is enclosed: its rays all met a front, and no ray
// of any patch of its surface (PatchSet::surface) escaped, on at least
// min_surface_rays in all. An opening is a property of the room a surface
// sees, so its patches pool their rays; a back face seen (a block's
// footprint, the inside of an object) only concerns the patch that sees
// it. Rays per patch: `rays`, fewer where the budget asks.
std::vector<std::uint8_t> enclosed_patches(const PatchSet& patches, const RayCaster& rays,
                                           const CoverageOptions& options = {});

}  // namespace rad
