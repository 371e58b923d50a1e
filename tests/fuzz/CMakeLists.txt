# libFuzzer targets, one per parser and one for the command line, built with
# AddressSanitizer and UndefinedBehaviorSanitizer (RADIOSITY_FUZZ, clang only;
# see .ci/fuzz). Each replays its seed corpus as a CTest (label "fuzz"), so
# every reproducer of a past finding runs under the sanitizers in CI.
set(RADIOSITY_FUZZ_CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus)
function(radiosity_fuzz_target name)
  add_executable(${name} ${name}.cpp)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE ${ARGN})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  string(REPLACE "fuzz_" "" corpus ${name})
  # -runs=0: run every file of the corpus once, then stop.
  add_test(NAME ${name}_corpus
           COMMAND ${name} -runs=0 -timeout=60 -rss_limit_mb=4096 ${RADIOSITY_FUZZ_CORPUS}/${corpus})
  set_tests_properties(${name}_corpus PROPERTIES LABELS "fuzz"
    ENVIRONMENT "ASAN_OPTIONS=detect_leaks=1;UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
endfunction()

radiosity_fuzz_target(fuzz_obj rad::mesh)
radiosity_fuzz_target(fuzz_mgf rad::mesh)
radiosity_fuzz_target(fuzz_ply rad::mesh)
radiosity_fuzz_target(fuzz_gltf rad::mesh)
radiosity_fuzz_target(fuzz_points rad::radiosity rad::mesh)
radiosity_fuzz_target(fuzz_options radiosity_app)
