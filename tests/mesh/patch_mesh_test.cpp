// The patch mesh (mesh/patch_mesh.h): a batch of patches goes into its
// arrays without OpenMesh's half-edges where OpenMesh would take every face
// of it, and is then the mesh that adding them one by one gives.
#include "mesh/patch_mesh.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "parallel/threading.h"

namespace rad::mesh {
namespace {

const PatchAttributes kGrey{0, {{0.5, 0.5, 0.5}}, {}};
using Faces = std::vector<std::array<VertexId, 3>>;

PatchMesh with_vertices(std::size_t n) {
  PatchMesh m;
  for (std::size_t v = 0; v < n; ++v) {
    const double t = static_cast<double>(v);
    m.add_vertex({std::cos(t), std::sin(t), 0.1 * t});
  }
  return m;
}

// One at a time: OpenMesh's half-edges decide each face, and a face they
// refuse gets copies of its corners.
PatchMesh one_by_one(std::size_t vertices, const Faces& faces) {
  PatchMesh m = with_vertices(vertices);
  for (const auto& f : faces) m.add_patch(f[0], f[1], f[2], kGrey);
  return m;
}

PatchMesh as_batch(std::size_t vertices, const Faces& faces) {
  PatchMesh m = with_vertices(vertices);
  const std::vector<PatchAttributes> attributes(faces.size(), kGrey);
  const std::vector<std::uint8_t> discontinuities(faces.size(), 0);
  m.add_patches(faces, attributes, discontinuities);
  return m;
}

// The batch went into the arrays alone: no half-edge bytes yet.
bool without_half_edges(const PatchMesh& batch, const PatchMesh& single) {
  return batch.memory_bytes() < single.memory_bytes();
}

void expect_same_mesh(const PatchMesh& batch, const PatchMesh& single) {
  ASSERT_EQ(batch.vertex_count(), single.vertex_count());
  ASSERT_EQ(batch.patch_count(), single.patch_count());
  for (std::uint32_t p = 0; p < batch.patch_count(); ++p)
    for (int k = 0; k < 3; ++k) EXPECT_EQ(batch.corners({p})[k], single.corners({p})[k]) << p;
  for (std::uint32_t v = 0; v < batch.vertex_count(); ++v) {
    const std::vector<PatchId> a = batch.patches_around({v}), b = single.patches_around({v});
    ASSERT_EQ(a.size(), b.size()) << v;
    for (std::size_t k = 0; k < a.size(); ++k) EXPECT_EQ(a[k], b[k]) << v;
  }
  EXPECT_EQ(batch.boundary_edge_count(), single.boundary_edge_count());
}

TEST(PatchMesh, TwoFansAtOneVertexGoInWithoutHalfEdges) {
  // Two triangles that touch at vertex 0 only (the Cornell box's output has
  // three such vertices): OpenMesh takes both.
  const Faces faces{{{{0}, {1}, {2}}}, {{{0}, {3}, {4}}}};
  const PatchMesh batch = as_batch(5, faces), single = one_by_one(5, faces);
  EXPECT_TRUE(without_half_edges(batch, single));
  expect_same_mesh(batch, single);
  EXPECT_EQ(single.vertex_count(), 5u);  // no copies
}

TEST(PatchMesh, AClosedFanWithAnotherFaceAtItsCentreIsAddedFaceByFace) {
  // Four triangles round vertex 0, closed, then one more at 0: OpenMesh
  // refuses that one (a complex vertex), so the batch goes in face by face
  // and gets the same copies.
  const Faces faces{{{{0}, {1}, {2}}},
                    {{{0}, {2}, {3}}},
                    {{{0}, {3}, {4}}},
                    {{{0}, {4}, {1}}},
                    {{{0}, {5}, {6}}}};
  const PatchMesh batch = as_batch(7, faces), single = one_by_one(7, faces);
  EXPECT_EQ(single.vertex_count(), 10u);
  EXPECT_FALSE(without_half_edges(batch, single));
  expect_same_mesh(batch, single);
}

TEST(PatchMesh, ABatchIsTheMeshThatAddingItsFacesOneByOneGives) {
  // Random triangles on a few vertices: manifold or not, closed fans,
  // paths meeting at a vertex, edges used twice the same way. Every batch
  // gives the mesh that add_patch gives face by face (the same copies, the
  // same rings); those that go in without half-edges are counted.
  std::mt19937 random(7);
  int skipped_half_edges = 0, refused_somewhere = 0;
  for (const int threads : {1, 16}) {
    const parallel::ThreadLimit limit(threads);
    for (int trial = 0; trial < 3000; ++trial) {
      const std::size_t vertices = 4 + random() % 5, count = 1 + random() % 10;
      Faces faces;
      while (faces.size() < count) {
        const std::uint32_t a = random() % vertices, b = random() % vertices,
                            c = random() % vertices;
        if (a != b && b != c && a != c) faces.push_back({{{a}, {b}, {c}}});
      }
      const PatchMesh batch = as_batch(vertices, faces), single = one_by_one(vertices, faces);
      skipped_half_edges += without_half_edges(batch, single) ? 1 : 0;
      refused_somewhere += single.vertex_count() > vertices ? 1 : 0;
      expect_same_mesh(batch, single);
      if (testing::Test::HasFailure()) return;
    }
  }
  // Both kinds were met.
  EXPECT_GT(skipped_half_edges, 500);
  EXPECT_GT(refused_somewhere, 500);
}

TEST(PatchMesh, RingsAskedForInParallelBuildTheHalfEdgesOnce) {
  // A strip of 2,000 triangles in a batch: every vertex's ring asked for
  // by many tasks at once, the first of which builds the half-edges.
  Faces faces;
  for (std::uint32_t k = 0; k + 2 < 2002; ++k)
    faces.push_back(k % 2 == 0 ? std::array<VertexId, 3>{{{k}, {k + 1}, {k + 2}}}
                               : std::array<VertexId, 3>{{{k + 1}, {k}, {k + 2}}});
  const PatchMesh batch = as_batch(2002, faces), single = one_by_one(2002, faces);
  EXPECT_TRUE(without_half_edges(batch, single));
  std::vector<std::vector<PatchId>> rings(batch.vertex_count());
  parallel::for_each_index(rings.size(), 1, [&](std::size_t v) {
    rings[v] = batch.patches_around({static_cast<std::uint32_t>(v)});
  });
  for (std::uint32_t v = 0; v < rings.size(); ++v) {
    const std::vector<PatchId> b = single.patches_around({v});
    ASSERT_EQ(rings[v].size(), b.size()) << v;
    for (std::size_t k = 0; k < b.size(); ++k) EXPECT_EQ(rings[v][k], b[k]) << v;
  }
}

}  // namespace
}  // namespace rad::mesh
