#include "radiosity/render.h"
#include "radiosity/image_io.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <iterator>
#include <string>
#include <utility>

#include "mesh/cornell.h"
#include "mesh/display.h"
#include "mesh/input_error.h"
#include "parallel/threading.h"
#include "radiosity/patch_set.h"
#include "radiosity/ray_caster.h"
#include "radiosity/scene_solver.h"
#include "support/test_scenes.h"

namespace rad {
namespace {

TEST(Render, CornellCameraSeesRedLeftGreenRight) {
  const SceneSolution s = solve_scene(mesh::cornell_box(), {.mesh = {.max_edge = 100}});
  const Image img = render_image(s.mesh, mesh::cornell_camera(), {.width = 64, .height = 64});
  const Rgb left = img.at(3, 32), right = img.at(60, 32);
  EXPECT_GT(left[0], 2 * left[1]);    // red wall on the left, as published
  EXPECT_GT(right[1], 2 * right[0]);  // green wall on the right
  const Rgb light = img.at(32, 9);
  EXPECT_GT(light[0], 10.0);  // the emitter seen directly: E = 17
}

// Without a camera, a scene open on one side (the Cornell box's front) is
// seen from outside that side, as the published camera sees it; a closed
// room from inside.
TEST(Render, FramedCameraLooksInThroughAnOpenSide) {
  const SceneSolution box = solve_scene(mesh::cornell_box(), {.mesh = {.max_edge = 100}});
  const mesh::CameraSpec framed = frame_camera(box.mesh);
  EXPECT_LT(framed.eye.z, 0.0);  // in front of the opening at z = 0
  EXPECT_NEAR(framed.eye.x, 278, 5);
  const Image img = render_image(box.mesh, framed, {.width = 64, .height = 64});
  EXPECT_GT(img.at(6, 32)[0], 2 * img.at(6, 32)[1]);    // the red wall on the left
  EXPECT_GT(img.at(57, 32)[1], 2 * img.at(57, 32)[0]);  // the green one on the right
  const SceneSolution room = solve_scene(test::closed_cube(1.0, {{0.5, 0.5, 0.5}}, {{1, 1, 1}}),
                                         {.mesh = {.max_edge = 0.5}});
  const mesh::CameraSpec inside = frame_camera(room.mesh);
  for (int k = 0; k < 3; ++k) {
    EXPECT_GT(inside.eye[k], 0.0);
    EXPECT_LT(inside.eye[k], 1.0);
  }
}

// Closed all round, the view is from inside, where every ray meets a
// surface's front: a cabinet that holds the point the box's fixed camera
// took (5% from its wall along the long axis) is passed over, and the view
// it takes sees no back face (black) and looks further than the cabinet's
// depth.
TEST(Render, FramedCameraInsideAClosedRoomSeesOnlyFronts) {
  mesh::Scene room = test::closed_cube(4.0, {{0.5, 0.5, 0.5}}, {{1, 1, 1}});
  const auto wood = test::add_material(room, {{0.6, 0.4, 0.2}}, {});
  test::add_block(room, {0, 1.5, 1}, {1, 3.5, 3}, wood);  // holds (0.2, 2.4, 2)
  const SceneSolution s = solve_scene(room, {.mesh = {.max_edge = 0.5}});
  const mesh::CameraSpec view = frame_camera(s.mesh);
  const bool in_cabinet =
      view.eye.x < 1 && view.eye.y > 1.5 && view.eye.y < 3.5 && view.eye.z > 1 && view.eye.z < 3;
  EXPECT_FALSE(in_cabinet) << view.eye.x << " " << view.eye.y << " " << view.eye.z;
  for (int k = 0; k < 3; ++k) {
    EXPECT_GT(view.eye[k], 0.0);
    EXPECT_LT(view.eye[k], 4.0);
  }
  const Image img = render_image(s.mesh, view, {.width = 32, .height = 32});
  std::size_t black = 0;
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 32; ++x) black += img.at(x, y).max() <= 0 ? 1 : 0;
  EXPECT_EQ(black, 0u);
  const PatchSet patches = PatchSet::from_mesh(s.mesh);
  const RayCaster rays(patches);
  const RayHit ahead = rays.intersect(view.eye - patches.origin, view.target - view.eye);
  ASSERT_TRUE(ahead.hit);
  EXPECT_GT(ahead.distance, 1.5);
}

TEST(Render, SmoothAndFlatDifferButAgreeOnAverage) {
  const SceneSolution s = solve_scene(mesh::cornell_box(), {.mesh = {.max_edge = 100}});
  const Image smooth = render_image(s.mesh, mesh::cornell_camera(), {.width = 48, .height = 48});
  const Image flat = render_image(s.mesh, mesh::cornell_camera(),
                                  {.width = 48, .height = 48, .shading = Shading::Flat});
  double diff = 0, mean_s = 0, mean_f = 0;
  for (std::size_t i = 0; i < smooth.pixels.size(); ++i) {
    diff += std::fabs(smooth.pixels[i] - flat.pixels[i]);
    if (smooth.pixels[i] < 5) mean_s += smooth.pixels[i], mean_f += flat.pixels[i];
  }
  EXPECT_GT(diff, 0.0);
  EXPECT_NEAR(mean_s, mean_f, 0.1 * mean_f);
}

TEST(Render, PngAndExrAreWrittenAtomically) {
  test::TempDir dir;
  const SceneSolution s = solve_scene(mesh::cornell_box(), {.mesh = {.max_edge = 150}});
  const Image img = render_image(s.mesh, mesh::cornell_camera(), {.width = 32, .height = 24});
  write_image(img, dir.file("a.png"), 1.0);
  write_image(img, dir.file("a.exr"), 1.0);
  EXPECT_EQ(dir.entries(), 2u);
  const Image exr = read_image(dir.file("a.exr"));
  ASSERT_EQ(exr.width, 32);
  ASSERT_EQ(exr.height, 24);
  for (std::size_t i = 0; i < img.pixels.size(); ++i)
    EXPECT_NEAR(exr.pixels[i], img.pixels[i], 1e-6);
  // The PNG (libpng) read back through OpenImageIO: each byte the sRGB
  // encoding of its pixel, rounded.
  const Image png = read_image(dir.file("a.png"));
  ASSERT_EQ(png.width, 32);
  ASSERT_EQ(png.height, 24);
  for (std::size_t i = 0; i < img.pixels.size(); ++i)
    EXPECT_NEAR(png.pixels[i] * 255.0, std::lround(255.0 * mesh::srgb_encode(img.pixels[i])), 1e-3);
  EXPECT_THROW(write_image(img, dir.file("a.bmpx"), 1.0), InputError);
  EXPECT_THROW(write_image(img, dir.file("missing/a.png"), 1.0), InputError);
  EXPECT_EQ(dir.entries(), 2u);
}

// The PNG's rows are deflated in pieces of 64 KB in parallel (png_encode.h):
// images of one piece, of several with a short last one, and of rows each
// over a piece decode (libpng's CRCs, zlib's Adler-32) to the sRGB bytes
// of their pixels, and the file is the same bytes on 1 and 2 threads.
TEST(Render, PngInPiecesDecodesToItsPixelsOnAnyThreadCount) {
  test::TempDir dir;
  for (const auto& [width, height] : {std::pair{1, 1}, {300, 257}, {23000, 3}}) {
    Image img;
    img.width = width;
    img.height = height;
    img.pixels.resize(3 * static_cast<std::size_t>(width) * height);
    // Rows whose bytes each PNG filter predicts: a gradient (Sub), noise,
    // the same noise again (Up), the mean of the left and upper bytes
    // (Average) and a smooth field (Paeth), so that each is chosen.
    const std::size_t row = 3 * static_cast<std::size_t>(width);
    std::vector<int> byte(row * height);
    for (std::size_t i = 0; i < byte.size(); ++i) {
      const std::size_t x = i % row / 3, y = i / row;
      const int left = i % row >= 3 ? byte[i - 3] : 0;
      switch (y % 5) {
        case 0:
          byte[i] = int(7 * x + 50 * (i % 3)) % 256;
          break;
        case 1:
          byte[i] = int((std::uint32_t(i) * 2654435761u) >> 24);
          break;
        case 2:
          byte[i] = byte[i - row];
          break;
        case 3:
          byte[i] = (left + byte[i - row]) / 2;
          break;
        default:
          byte[i] = int(128 + 100 * std::sin(0.02 * x + 0.05 * y + double(i % 3)));
      }
      img.pixels[i] = float(mesh::srgb_decode(byte[i] / 255.0));
    }
    std::string bytes[2];
    for (int threads : {1, 2}) {
      const parallel::ThreadLimit limit(threads);
      const std::string path = dir.file(threads == 1 ? "p1.png" : "p2.png");
      write_image(img, path, 1.0);
      std::ifstream in(path, std::ios::binary);
      bytes[threads - 1].assign(std::istreambuf_iterator<char>(in), {});
    }
    EXPECT_EQ(bytes[0], bytes[1]) << width << " x " << height;
    const Image png = read_image(dir.file("p1.png"));
    ASSERT_EQ(png.width, width);
    ASSERT_EQ(png.height, height);
    std::size_t wrong = 0;
    for (std::size_t i = 0; i < img.pixels.size(); ++i)
      wrong += std::fabs(png.pixels[i] * 255.0 -
                         std::lround(255.0 * mesh::srgb_encode(img.pixels[i]))) > 1e-3;
    EXPECT_EQ(wrong, 0u) << width << " x " << height;
  }
}

// `radiosity render` of a solved PLY gives the image `solve --image` gave.
TEST(Render, RenderingASolvedPlyReproducesTheSolveImage) {
  test::TempDir dir;
  const auto solved = test::run_cli("solve cornell --max-edge 120 --quiet -o " + dir.file("c.ply") +
                                    " --image " + dir.file("a.png") + " --width 64 --height 64");
  ASSERT_EQ(solved.exit_code, 0) << solved.output;
  const auto rendered = test::run_cli(
      "render " + dir.file("c.ply") + " --quiet --camera 278 273 -800 278 273 0 0 1 0 " +
      std::to_string(2 * std::atan(12.5 / 35) * 180 / 3.14159265358979) +
      " --width 64 --height 64 -o " + dir.file("b.png"));
  ASSERT_EQ(rendered.exit_code, 0) << rendered.output;
  const Image a = read_image(dir.file("a.png")), b = read_image(dir.file("b.png"));
  ASSERT_EQ(a.pixels.size(), b.pixels.size());
  double worst = 0;
  for (std::size_t i = 0; i < a.pixels.size(); ++i)
    worst = std::max(worst, double(std::fabs(a.pixels[i] - b.pixels[i])));
  // Float vertex positions in the PLY may move an edge pixel by a sample.
  EXPECT_LT(worst, 0.5);
  double mean = 0;
  for (std::size_t i = 0; i < a.pixels.size(); ++i)
    mean += std::fabs(a.pixels[i] - b.pixels[i]) / a.pixels.size();
  EXPECT_LT(mean, 2.0 / 255);
}

}  // namespace
}  // namespace rad
