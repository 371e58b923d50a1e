add_library(parallel STATIC threading.cpp block_partition.cpp)
add_library(rad::parallel ALIAS parallel)
target_include_directories(parallel PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(parallel PUBLIC TBB::tbb)
