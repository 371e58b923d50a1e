#include "mesh/cornell.h"

#include <cmath>
#include <numbers>

namespace rad::mesh {

namespace {
struct Quad {
  const char* group;
  std::uint32_t material;
  int v[4];  // 1-based, into kCornellVertices
};

// Cornell Box Data page, Program of Computer Graphics, Cornell University.
constexpr Vec3 kCornellVertices[] = {
    {552.8, 0.0, 0.0},     {0.0, 0.0, 0.0},       {0.0, 0.0, 559.2},     {549.6, 0.0, 559.2},
    {556.0, 548.8, 0.0},   {556.0, 548.8, 559.2}, {0.0, 548.8, 559.2},   {0.0, 548.8, 0.0},
    {130.0, 165.0, 65.0},  {82.0, 165.0, 225.0},  {240.0, 165.0, 272.0}, {290.0, 165.0, 114.0},
    {290.0, 0.0, 114.0},   {240.0, 0.0, 272.0},   {130.0, 0.0, 65.0},    {82.0, 0.0, 225.0},
    {423.0, 330.0, 247.0}, {265.0, 330.0, 296.0}, {314.0, 330.0, 456.0}, {472.0, 330.0, 406.0},
    {423.0, 0.0, 247.0},   {472.0, 0.0, 406.0},   {314.0, 0.0, 456.0},   {265.0, 0.0, 296.0},
    {343.0, 548.7, 227.0}, {343.0, 548.7, 332.0}, {213.0, 548.7, 332.0}, {213.0, 548.7, 227.0},
};

enum : std::uint32_t { kWhite, kRed, kGreen, kLight };

constexpr Quad kCornellQuads[] = {
    {"floor", kWhite, {1, 2, 3, 4}},
    {"ceiling", kWhite, {5, 6, 7, 8}},
    {"back", kWhite, {4, 3, 7, 6}},
    {"left", kRed, {1, 4, 6, 5}},
    {"right", kGreen, {3, 2, 8, 7}},
    {"short_block", kWhite, {9, 10, 11, 12}},
    {"short_block", kWhite, {13, 12, 11, 14}},
    {"short_block", kWhite, {15, 9, 12, 13}},
    {"short_block", kWhite, {16, 10, 9, 15}},
    {"short_block", kWhite, {14, 11, 10, 16}},
    {"tall_block", kWhite, {17, 18, 19, 20}},
    {"tall_block", kWhite, {21, 17, 20, 22}},
    {"tall_block", kWhite, {22, 20, 19, 23}},
    {"tall_block", kWhite, {23, 19, 18, 24}},
    {"tall_block", kWhite, {24, 18, 17, 21}},
    {"light", kLight, {25, 26, 27, 28}},
};
}  // namespace

Scene cornell_box() {
  Scene scene;
  scene.source = "cornell";
  scene.materials = {
      {"white", {{0.725, 0.71, 0.68}}, {{0, 0, 0}}, "cornell", 0},
      {"red", {{0.63, 0.065, 0.05}}, {{0, 0, 0}}, "cornell", 0},
      {"green", {{0.14, 0.45, 0.091}}, {{0, 0, 0}}, "cornell", 0},
      {"light", {{0.78, 0.78, 0.78}}, {{17, 12, 4}}, "cornell", 0},
  };
  for (const Quad& quad : kCornellQuads) {
    Polygon polygon;
    polygon.group = quad.group;
    polygon.material = quad.material;
    for (int index : quad.v) polygon.vertices.push_back(kCornellVertices[index - 1]);
    scene.polygons.push_back(std::move(polygon));
  }
  return scene;
}

CameraSpec cornell_camera() {
  const double fov = 2.0 * std::atan(12.5 / 35.0) * 180.0 / std::numbers::pi;
  return {{278, 273, -800}, {278, 273, 0}, {0, 1, 0}, fov};
}

}  // namespace rad::mesh
