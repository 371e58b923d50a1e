# Benchmarks: never part of the test suite; speed targets live here.
find_package(benchmark QUIET)
if(benchmark_FOUND)
  add_executable(kernels_bench kernels_bench.cpp)
  target_link_libraries(kernels_bench PRIVATE rad::radiosity benchmark::benchmark)
  set_target_properties(kernels_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
endif()

# Thread scaling without OpenImageIO, so that it can be carried to a bare
# many-core machine with only Embree, TBB and OpenMesh beside it.
add_executable(scaling_probe scaling_probe.cpp)
target_link_libraries(scaling_probe PRIVATE rad::radiosity)
target_link_options(scaling_probe PRIVATE -Wl,--as-needed)
set_target_properties(scaling_probe PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
