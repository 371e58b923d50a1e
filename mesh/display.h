// Display colours: linear radiosity times an exposure, clamped, through the
// sRGB transfer curve (IEC 61966-2-1), quantised to 8 bits.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>

#include "mesh/geometry.h"

namespace rad::mesh {

inline double srgb_encode(double linear) {
  linear = std::clamp(linear, 0.0, 1.0);
  return linear <= 0.0031308 ? 12.92 * linear : 1.055 * std::pow(linear, 1.0 / 2.4) - 0.055;
}

// The inverse: an sRGB-encoded value (a texture's texel) to linear.
inline double srgb_decode(double encoded) {
  return encoded <= 0.04045 ? encoded / 12.92 : std::pow((encoded + 0.055) / 1.055, 2.4);
}

inline std::array<std::uint8_t, 3> display_rgb8(Rgb radiosity, double exposure) {
  std::array<std::uint8_t, 3> out{};
  for (int k = 0; k < 3; ++k)
    out[k] = static_cast<std::uint8_t>(std::lround(255.0 * srgb_encode(radiosity[k] * exposure)));
  return out;
}

}  // namespace rad::mesh
