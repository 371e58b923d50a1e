add_library(radiosity STATIC
  patch_set.cpp ray_caster.cpp form_factor.cpp solver.cpp shading.cpp render.cpp scene_solver.cpp
  reference.cpp bench.cpp image_io.cpp hierarchical.cpp hierarchy_refine.cpp
  hierarchy_transport.cpp hierarchy_gather.cpp leaf_mesh.cpp adaptive.cpp coverage.cpp)
add_library(rad::radiosity ALIAS radiosity)
target_include_directories(radiosity PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(radiosity PUBLIC rad::mesh rad::parallel
  PRIVATE embree Eigen3::Eigen PkgConfig::OIIO)
