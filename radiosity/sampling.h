// Counter-based random numbers: every sample is a pure function of (seed,
// patch, partner, sample index), never of which thread draws it, so results
// are identical for any thread count.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>

#include "mesh/geometry.h"

namespace rad {

// SplitMix64 finaliser (Steele, Lea & Flood 2014), a strong 64-bit mixer.
constexpr std::uint64_t mix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

class SampleStream {
 public:
  constexpr SampleStream(std::uint64_t seed, std::uint64_t a, std::uint64_t b = 0)
      : state_(mix64(mix64(mix64(seed) ^ a) ^ (b * 0xd1b54a32d192ed03ULL))) {}
  // Uniform in [0, 1) with 53 random bits.
  double next() {
    state_ = mix64(state_);
    return static_cast<double>(state_ >> 11) * 0x1.0p-53;
  }

 private:
  std::uint64_t state_;
};

// Uniform point on a triangle from (u1, u2) in the unit square (the standard
// square-root warp: Shirley & Chiu / Turk 1990), area-preserving, so
// stratified squares give stratified triangle samples.
// Its barycentrics of corners 1 and 2.
inline std::array<double, 2> triangle_sample_barycentrics(double u1, double u2) {
  const double s = std::sqrt(u1);
  return {u2 * s, 1.0 - (1.0 - s) - u2 * s};
}
inline Vec3 sample_triangle(const std::array<Vec3, 3>& t, double u1, double u2) {
  const double s = std::sqrt(u1);
  const double b0 = 1.0 - s, b1 = u2 * s;
  return t[0] * b0 + t[1] * b1 + t[2] * (1.0 - b0 - b1);
}

// Orthonormal basis (t, b) around a unit n (Duff et al. 2017, branchless).
inline void orthonormal_basis(Vec3 n, Vec3& t, Vec3& b) {
  const double sign = std::copysign(1.0, n.z);
  const double a = -1.0 / (sign + n.z);
  const double c = n.x * n.y * a;
  t = {1 + sign * n.x * n.x * a, sign * c, -sign * n.x};
  b = {c, sign + n.y * n.y * a, -n.y};
}

// Cosine-weighted direction about a unit n from (u1, u2) in the unit square
// (Malley's method: a uniform point on the disk lifted to the hemisphere,
// pdf cos / pi); stratified squares give stratified directions.
inline Vec3 cosine_direction(Vec3 n, double u1, double u2) {
  const double radius = std::sqrt(u1), phi = 2 * std::numbers::pi * u2;
  Vec3 t, b;
  orthonormal_basis(n, t, b);
  return t * (radius * std::cos(phi)) + b * (radius * std::sin(phi)) +
         n * std::sqrt(std::max(0.0, 1 - u1));
}

// A uniform offset in [0, n) for pairing two stratifications: sample k
// of one with sample (a k + b + offset) mod n of the other (a prime to n)
// meets each of its strata with probability 1/n, so that the pairs are
// uniform on average. A fixed pairing is a biased sample of the pairs.
inline int pairing_offset(int n, SampleStream& rng) {
  return static_cast<int>(rng.next() * n) % n;
}

// The ceil(sqrt(n)) x ceil(sqrt(n)) grid of n strata (n a square number or
// not), and sample k jittered in its stratum.
struct StrataGrid {
  int side = 1;
  explicit StrataGrid(int n) {
    while (side * side < n) ++side;
  }
  std::array<double, 2> sample(int k, SampleStream& rng) const {
    const int sx = k % side, sy = (k / side) % side;
    const double x = (sx + rng.next()) / side;
    return {x, (sy + rng.next()) / side};
  }
};
inline std::array<double, 2> stratified_2d(int k, int n, SampleStream& rng) {
  return StrataGrid(n).sample(k, rng);
}

}  // namespace rad
