#include "mesh/ply_io.h"

#include <gtest/gtest.h>

#include <sys/resource.h>

#include <csignal>
#include <fstream>
#include <sstream>

#include "mesh/cornell.h"
#include "mesh/input_error.h"
#include "mesh/mesher.h"
#include "support/test_scenes.h"

namespace rad::mesh {
namespace {

PatchMesh solved_looking_mesh() {
  PatchMesh m = mesh_scene(cornell_box(), {.max_edge = 150});
  for (std::uint32_t p = 0; p < m.patch_count(); ++p) m.set_radiosity({p}, {{0.1 * p, 0.2, 0.3}});
  for (std::uint32_t v = 0; v < m.vertex_count(); ++v)
    m.set_vertex_radiosity({v}, {{0.5, 0.01 * v, 0.25}});
  return m;
}

class PlyRoundTrip : public ::testing::TestWithParam<bool> {};

TEST_P(PlyRoundTrip, KeepsGeometryAndRadiosity) {
  test::TempDir dir;
  const PatchMesh m = solved_looking_mesh();
  write_ply(m, dir.file("m.ply"), {.ascii = GetParam(), .exposure = 2.5});
  const PlyContents back = read_ply(dir.file("m.ply"));
  EXPECT_DOUBLE_EQ(back.exposure, 2.5);
  EXPECT_TRUE(back.has_radiosity);
  ASSERT_EQ(back.mesh.patch_count(), m.patch_count());
  ASSERT_EQ(back.mesh.vertex_count(), m.vertex_count());
  for (std::uint32_t v = 0; v < m.vertex_count(); ++v) {
    EXPECT_NEAR(length(back.mesh.position({v}) - m.position({v})), 0.0, 1e-4);
    EXPECT_NEAR(back.mesh.vertex_radiosity({v})[1], m.vertex_radiosity({v})[1], 1e-6 * (1 + v));
  }
  for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
    EXPECT_NEAR(back.mesh.radiosity({p})[0], m.radiosity({p})[0], 1e-5 * (1 + p));
    EXPECT_EQ(back.mesh.surface({p}), m.surface({p}));
  }
  EXPECT_EQ(dir.entries(), 1u);  // no temporary left behind
}
INSTANTIATE_TEST_SUITE_P(BinaryAndAscii, PlyRoundTrip, ::testing::Values(false, true));

TEST(Ply, HeaderNamesTheDocumentedProperties) {
  test::TempDir dir;
  write_ply(solved_looking_mesh(), dir.file("m.ply"), {});
  std::ifstream in(dir.file("m.ply"), std::ios::binary);
  std::string header, line;
  while (std::getline(in, line) && line != "end_header") header += line + "\n";
  for (const char* p :
       {"format binary_little_endian 1.0", "property uchar red", "property float radiosity_r",
        "property list uchar int vertex_indices", "element face"})
    EXPECT_NE(header.find(p), std::string::npos) << p;
}

TEST(Off, WritesColouredOff) {
  test::TempDir dir;
  const PatchMesh m = solved_looking_mesh();
  write_off(m, dir.file("m.off"), {.exposure = 1});
  std::ifstream in(dir.file("m.off"));
  std::string magic;
  std::size_t nv, nf, ne;
  in >> magic >> nv >> nf >> ne;
  EXPECT_EQ(magic, "COFF");
  EXPECT_EQ(nv, m.vertex_count());
  EXPECT_EQ(nf, m.patch_count());
}

TEST(Ply, UnwritablePathIsAnErrorAndLeavesNothing) {
  test::TempDir dir;
  EXPECT_THROW(write_ply(solved_looking_mesh(), dir.file("no/such/folder/m.ply"), {}), InputError);
  EXPECT_EQ(dir.entries(), 0u);
}

// A file the system refuses part of the way (here over the size limit, as
// on a full disk) is an InputError, and no temporary is left behind; a
// smaller one is still written.
TEST(Ply, AFileTheSystemRefusesIsAnErrorAndLeavesNothing) {
  test::TempDir dir;
  const PatchMesh m = solved_looking_mesh();
  rlimit before{};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &before), 0);
  const auto old_handler = std::signal(SIGXFSZ, SIG_IGN);  // EFBIG, not the signal
  rlimit small = before;
  small.rlim_cur = 4096;
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &small), 0);
  EXPECT_THROW(write_ply(m, dir.file("m.ply"), {}), InputError);
  const std::size_t left = dir.entries();
  PatchMesh tiny;
  tiny.add_patch(tiny.add_vertex({0, 0, 0}), tiny.add_vertex({1, 0, 0}), tiny.add_vertex({0, 1, 0}),
                 {});
  EXPECT_NO_THROW(write_ply(tiny, dir.file("t.ply"), {}));
  setrlimit(RLIMIT_FSIZE, &before);
  std::signal(SIGXFSZ, old_handler);
  EXPECT_EQ(left, 0u);
  EXPECT_EQ(read_ply(dir.file("t.ply")).mesh.patch_count(), 1u);
  EXPECT_EQ(dir.entries(), 1u);
}

TEST(Ply, MalformedFilesAreErrors) {
  test::TempDir dir;
  dir.write("bad.ply", "not a ply\n");
  EXPECT_THROW(read_ply(dir.file("bad.ply")), InputError);
  dir.write("short.ply",
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty "
            "float z\n"
            "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n");
  EXPECT_THROW(read_ply(dir.file("short.ply")), InputError);
  dir.write("index.ply",
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty "
            "float z\n"
            "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 "
            "0\n3 0 1 9\n");
  EXPECT_THROW(read_ply(dir.file("index.ply")), InputError);
}

}  // namespace
}  // namespace rad::mesh
