find_package(GTest REQUIRED)
include(GoogleTest)

# Test-support library (fakes, synthetic scenes) shared by the test files.
file(GLOB DEPTRACK_TEST_SUPPORT CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/support/*.cpp)
add_library(deptrack_test_support STATIC ${DEPTRACK_TEST_SUPPORT})
target_include_directories(deptrack_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(deptrack_test_support PRIVATE ${DEPTRACK_WARNINGS})
target_link_libraries(deptrack_test_support PUBLIC deptrack_lib GTest::gtest)

# One test executable per component: tests/<component>_test.cpp.
file(GLOB DEPTRACK_TEST_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
foreach(test_file ${DEPTRACK_TEST_FILES})
  get_filename_component(test_name ${test_file} NAME_WE)
  add_executable(${test_name} ${test_file})
  target_compile_options(${test_name} PRIVATE ${DEPTRACK_WARNINGS})
  target_link_libraries(${test_name} PRIVATE deptrack_test_support GTest::gtest_main GTest::gmock)
  target_compile_definitions(${test_name} PRIVATE DEPTRACK_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
                                                  DEPTRACK_BINARY="$<TARGET_FILE:deptrack>")
  add_dependencies(${test_name} deptrack)
  gtest_discover_tests(${test_name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endforeach()

# The health endpoint's tests ask it over HTTP with cpp-httplib's client.
target_link_libraries(service_test PRIVATE PkgConfig::HTTPLIB)

# The fuzz targets' bodies (fuzz/*.cpp) compiled without libFuzzer into the
# regression test, which replays fuzz/corpus/<target>/ and fuzz/crashes/<target>/.
file(GLOB DEPTRACK_FUZZ_TARGET_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/fuzz/*.cpp)
target_sources(fuzz_regression_test PRIVATE ${DEPTRACK_FUZZ_TARGET_SOURCES})
target_include_directories(fuzz_regression_test PRIVATE ${CMAKE_SOURCE_DIR}/fuzz)
target_compile_definitions(fuzz_regression_test PRIVATE DEPTRACK_FUZZ_DIR="${CMAKE_SOURCE_DIR}/fuzz")

# The V4L2 source's tests drive its capture logic (src/video/v4l2_link.hpp,
# internal) over a fake device.
target_include_directories(v4l2_source_test PRIVATE ${CMAKE_SOURCE_DIR}/src)
