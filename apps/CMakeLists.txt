# The command line as a library (the fuzz targets drive it in-process) and
# the executable around it.
add_library(radiosity_app STATIC command_line.cpp commands.cpp progress_bar.cpp)
target_include_directories(radiosity_app PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(radiosity_app PRIVATE rad::radiosity rad::mesh rad::parallel fmt::fmt nlohmann_json::nlohmann_json)
if(TARGET CLI11::CLI11)
  target_link_libraries(radiosity_app PRIVATE CLI11::CLI11)
endif()
add_executable(radiosity_cli main.cpp)
set_target_properties(radiosity_cli PROPERTIES OUTPUT_NAME radiosity RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
target_link_libraries(radiosity_cli PRIVATE radiosity_app)
