find_package(GTest REQUIRED)
include(GoogleTest)

add_library(test_support STATIC support/test_scenes.cpp support/gltf_builder.cpp)
target_include_directories(test_support PUBLIC ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(test_support PUBLIC rad::radiosity rad::mesh GTest::gtest
  nlohmann_json::nlohmann_json TinyGLTF::TinyGLTF)
target_compile_definitions(test_support PUBLIC
  RADIOSITY_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  RADIOSITY_BINARY="$<TARGET_FILE:radiosity_cli>")

# One executable per module, mirroring the libraries.
# Under ThreadSanitizer (RADIOSITY_TSAN) only the modules with parallel
# loops carry the "tsan" label; .ci/tsan builds and runs just those.
set(RADIOSITY_TSAN_TESTS threading_test mesher_test patch_mesh_test solver_test form_factor_test
  hierarchical_test reference_test)
function(radiosity_test name source)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE test_support GTest::gtest_main ${ARGN})
  set(labels "unit")
  if(RADIOSITY_TSAN AND name IN_LIST RADIOSITY_TSAN_TESTS)
    set(labels "tsan")
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 600 PROPERTIES LABELS ${labels}
    ENVIRONMENT "TSAN_OPTIONS=suppressions=${PROJECT_SOURCE_DIR}/.ci/tsan.supp second_deadlock_stack=1")
endfunction()

radiosity_test(threading_test parallel/threading_test.cpp rad::parallel)
radiosity_test(mesher_test mesh/mesher_test.cpp)
radiosity_test(patch_soup_test mesh/patch_soup_test.cpp)
radiosity_test(patch_mesh_test mesh/patch_mesh_test.cpp)
radiosity_test(obj_loader_test mesh/obj_loader_test.cpp)
radiosity_test(mgf_loader_test mesh/mgf_loader_test.cpp)
radiosity_test(ply_io_test mesh/ply_io_test.cpp)
radiosity_test(gltf_test mesh/gltf_test.cpp)
radiosity_test(triangle_locator_test mesh/triangle_locator_test.cpp)
radiosity_test(form_factor_test radiosity/form_factor_test.cpp)
radiosity_test(solver_test radiosity/solver_test.cpp)
radiosity_test(scene_solver_test radiosity/scene_solver_test.cpp)
radiosity_test(render_test radiosity/render_test.cpp)
radiosity_test(shading_test radiosity/shading_test.cpp)
radiosity_test(shaft_test radiosity/shaft_test.cpp)
radiosity_test(snapped_index_test radiosity/snapped_index_test.cpp)
radiosity_test(reference_test radiosity/reference_test.cpp)
radiosity_test(hard_cases_test radiosity/hard_cases_test.cpp)
radiosity_test(hierarchical_test radiosity/hierarchical_test.cpp)
radiosity_test(adaptive_test radiosity/adaptive_test.cpp)
radiosity_test(cli_test apps/cli_test.cpp)
add_dependencies(cli_test radiosity_cli)
radiosity_test(hostile_input_test apps/hostile_input_test.cpp)
add_dependencies(hostile_input_test radiosity_cli)

add_executable(determinism_test parallel/determinism_test.cpp)
target_link_libraries(determinism_test PRIVATE test_support GTest::gtest_main)
gtest_discover_tests(determinism_test DISCOVERY_TIMEOUT 120 PROPERTIES LABELS "scaling")
add_dependencies(determinism_test radiosity_cli)
add_dependencies(render_test radiosity_cli)
