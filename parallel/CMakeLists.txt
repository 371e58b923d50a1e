# Under ThreadSanitizer the loops run on std::thread teams (see
# backend_std_threads.cpp); otherwise on TBB.
if(RADIOSITY_TSAN)
  set(RADIOSITY_THREAD_BACKEND backend_std_threads.cpp)
else()
  set(RADIOSITY_THREAD_BACKEND backend_tbb.cpp)
endif()
find_package(Threads REQUIRED)
add_library(parallel STATIC threading.cpp block_partition.cpp trace.cpp schedule.cpp ${RADIOSITY_THREAD_BACKEND})
add_library(rad::parallel ALIAS parallel)
target_include_directories(parallel PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(parallel PUBLIC TBB::tbb Threads::Threads)
