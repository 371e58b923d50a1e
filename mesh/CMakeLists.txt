add_library(mesh STATIC
  input_error.cpp scene.cpp cornell.cpp obj_loader.cpp patch_mesh.cpp patch_soup.cpp mesher.cpp
  surfaces.cpp atomic_file.cpp ply_io.cpp mgf_loader.cpp gltf/loader.cpp gltf/accessors.cpp
  gltf/writer.cpp
  triangle_locator.cpp)
add_library(rad::mesh ALIAS mesh)
target_include_directories(mesh PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mesh PUBLIC rad::parallel PRIVATE OpenMeshCore CGAL::CGAL tinyobjloader::tinyobjloader_double
  TinyGLTF::TinyGLTF)
