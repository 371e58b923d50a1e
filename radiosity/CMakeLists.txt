add_library(radiosity STATIC
  patch_set.cpp ray_caster.cpp form_factor.cpp solver.cpp shading.cpp render.cpp scene_solver.cpp
  reference.cpp bench.cpp image_io.cpp hierarchical.cpp leaf_mesh.cpp adaptive.cpp coverage.cpp
  stage_memory.cpp scaling.cpp snapped_index.cpp png_encode.cpp
  # The hierarchy's internals (hierarchy/hierarchy.h): refinement, links, sweeps, final gather.
  hierarchy/refine.cpp hierarchy/transport.cpp hierarchy/gather.cpp hierarchy/final_gather.cpp
  hierarchy/leaf_output.cpp hierarchy/occluders.cpp hierarchy/near_clusters.cpp
  hierarchy/link_storage.cpp hierarchy/smooth_links.cpp hierarchy/shaft.cpp)
add_library(rad::radiosity ALIAS radiosity)
target_include_directories(radiosity PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(radiosity PUBLIC rad::mesh rad::parallel ${CMAKE_DL_LIBS}
  PRIVATE embree Eigen3::Eigen PNG::PNG ZLIB::ZLIB)

# OpenImageIO behind a module that image_io.cpp loads on demand (image_codec.h):
# linked into the program, its ~250 libraries cost every run 0.4 s.
add_library(radiosity_oiio MODULE image_codec_oiio.cpp)
target_include_directories(radiosity_oiio PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(radiosity_oiio PRIVATE PkgConfig::OIIO)
set_target_properties(radiosity_oiio PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin
  CXX_VISIBILITY_PRESET hidden)
target_compile_definitions(radiosity PRIVATE
  RADIOSITY_CODEC_NAME="$<TARGET_FILE_NAME:radiosity_oiio>"
  RADIOSITY_CODEC_DIR="${PROJECT_BINARY_DIR}/bin")
add_dependencies(radiosity radiosity_oiio)
