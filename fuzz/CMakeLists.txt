# One libFuzzer executable per target: fuzz/<target>.cpp → fuzz_<target>.
# Configured only with DEPTRACK_FUZZ=ON (clang); run them with tools/fuzz.sh.
#
# The targets link a library of just the parsers' sources (and what they
# need), built like everything in this configuration with
# -fsanitize=fuzzer-no-link,address,undefined: it compiles in a fraction of
# the time of the whole deptrack_lib.
set(DEPTRACK_FUZZ_LIB_SOURCES
    ${CMAKE_SOURCE_DIR}/src/analysis/evaluate.cpp
    ${CMAKE_SOURCE_DIR}/src/camera/calibration_file.cpp
    ${CMAKE_SOURCE_DIR}/src/camera/camera.cpp
    ${CMAKE_SOURCE_DIR}/src/geo/geodesy.cpp
    ${CMAKE_SOURCE_DIR}/src/io/tracks.cpp
    ${CMAKE_SOURCE_DIR}/src/site/site.cpp
    ${CMAKE_SOURCE_DIR}/src/track/options.cpp
    ${CMAKE_SOURCE_DIR}/src/video/stamps.cpp)
file(GLOB DEPTRACK_FUZZ_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/core/*.cpp)
add_library(deptrack_fuzz_parsers STATIC ${DEPTRACK_FUZZ_LIB_SOURCES} ${DEPTRACK_FUZZ_CORE_SOURCES})
target_include_directories(deptrack_fuzz_parsers PUBLIC ${CMAKE_SOURCE_DIR}/include
                                                 PRIVATE ${CMAKE_SOURCE_DIR}/src)
target_compile_options(deptrack_fuzz_parsers PRIVATE ${DEPTRACK_WARNINGS})
target_compile_definitions(deptrack_fuzz_parsers PUBLIC DEPTRACK_VERSION="${PROJECT_VERSION}"
                                                        DEPTRACK_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
target_link_libraries(deptrack_fuzz_parsers PUBLIC Eigen3::Eigen Ceres::ceres
                                                   ${GeographicLib_LIBRARIES} spdlog::spdlog
                                                   fmt::fmt tomlplusplus::tomlplusplus
                                                   ${OpenCV_LIBS} Threads::Threads)
target_include_directories(deptrack_fuzz_parsers SYSTEM PUBLIC ${GeographicLib_INCLUDE_DIRS}
                                                                ${OpenCV_INCLUDE_DIRS}
                                                                ${READERWRITERQUEUE_INCLUDE_DIR})

file(GLOB DEPTRACK_FUZZ_TARGETS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(target_file ${DEPTRACK_FUZZ_TARGETS})
  get_filename_component(target_name ${target_file} NAME_WE)
  add_executable(fuzz_${target_name} ${target_file})
  target_compile_definitions(fuzz_${target_name} PRIVATE DEPTRACK_FUZZ_LIBFUZZER=1)
  target_compile_options(fuzz_${target_name} PRIVATE ${DEPTRACK_WARNINGS})
  target_link_options(fuzz_${target_name} PRIVATE -fsanitize=fuzzer)
  target_include_directories(fuzz_${target_name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(fuzz_${target_name} PRIVATE deptrack_fuzz_parsers)
  set_target_properties(fuzz_${target_name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
endforeach()
