// Results never depend on the thread count: the same input and seed give
// bitwise-identical PLY and PNG output with 1, 2 or 16 threads, repeatedly.
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <fstream>
#include <sstream>

#include "support/test_scenes.h"

namespace rad {
namespace {

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

class ThreadCountIndependence : public ::testing::TestWithParam<const char*> {};

TEST_P(ThreadCountIndependence, SolveAndRenderAreBitwiseIdentical) {
  test::TempDir dir;
  std::string reference_ply, reference_png;
  for (int threads : {1, 2, 16, 2, 16}) {
    const std::string ply = dir.file("t" + std::to_string(threads) + ".ply");
    const std::string png = dir.file("t" + std::to_string(threads) + ".png");
    const auto r = test::run_cli(std::string("solve cornell --max-edge 90 --quiet --solver ") +
                                 GetParam() + " --threads " + std::to_string(threads) + " -o " +
                                 ply + " --image " + png + " --width 96 --height 96");
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const std::string ply_bytes = read_bytes(ply), png_bytes = read_bytes(png);
    ASSERT_GT(ply_bytes.size(), 1000u);
    if (reference_ply.empty()) {
      reference_ply = ply_bytes;
      reference_png = png_bytes;
      continue;
    }
    EXPECT_TRUE(ply_bytes == reference_ply)
        << GetParam() << ", " << threads << " threads: PLY differs";
    EXPECT_TRUE(png_bytes == reference_png)
        << GetParam() << ", " << threads << " threads: PNG differs";
  }
}

INSTANTIATE_TEST_SUITE_P(
    Solvers, ThreadCountIndependence,
    ::testing::Values("gauss-seidel", "block-gauss-seidel", "jacobi", "hierarchical",
                      // Variation passes: the marking and the refinement
                      // they drive, too.
                      "hierarchical --adaptive --max-passes 2 --epsilon 1e-4 --min-area 1e-4"),
    [](const auto& info) {
      std::string n = info.param;
      n.erase(std::remove_if(n.begin(), n.end(), [](char c) { return !std::isalnum(c); }), n.end());
      return n;
    });

}  // namespace
}  // namespace rad
