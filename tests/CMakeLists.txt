find_package(GTest REQUIRED)
include(GoogleTest)

# Test-support library (fakes, synthetic scenes) shared by the test files.
# Child processes and loopback ports (support/process.cpp) stand alone, so
# the real-server harnesses below build without the library.
add_library(deptrack_test_process STATIC ${CMAKE_CURRENT_SOURCE_DIR}/support/process.cpp)
target_include_directories(deptrack_test_process PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(deptrack_test_process PRIVATE ${DEPTRACK_WARNINGS})
target_link_libraries(deptrack_test_process PUBLIC Threads::Threads)

# The real file servers the outbox's tests upload to (vsftpd for FTP and
# FTPS, OpenSSH's sshd for SFTP), started on loopback by the tests.
file(GLOB DEPTRACK_TEST_SERVERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/servers/*.cpp)
list(FILTER DEPTRACK_TEST_SERVERS EXCLUDE REGEX ".*_test\\.cpp$")
add_library(deptrack_test_servers STATIC ${DEPTRACK_TEST_SERVERS})
target_include_directories(deptrack_test_servers PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(deptrack_test_servers PRIVATE ${DEPTRACK_WARNINGS})
target_link_libraries(deptrack_test_servers PUBLIC deptrack_test_process)

# The power-cut layer: an LD_PRELOAD shim that records what each fsync made
# durable, and the code that rebuilds a folder as a power cut would leave it.
add_library(deptrack_powercut MODULE ${CMAKE_CURRENT_SOURCE_DIR}/powercut/shim.cpp)
target_compile_options(deptrack_powercut PRIVATE ${DEPTRACK_WARNINGS})
target_link_libraries(deptrack_powercut PRIVATE ${CMAKE_DL_LIBS})
# Preloaded into processes of either build: never instrumented itself.
target_compile_options(deptrack_powercut PRIVATE -fno-sanitize=all)
target_link_options(deptrack_powercut PRIVATE -fno-sanitize=all)
add_library(deptrack_powercut_image STATIC ${CMAKE_CURRENT_SOURCE_DIR}/powercut/image.cpp)
target_include_directories(deptrack_powercut_image PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(deptrack_powercut_image PRIVATE ${DEPTRACK_WARNINGS})

file(GLOB DEPTRACK_TEST_SUPPORT CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/support/*.cpp)
list(FILTER DEPTRACK_TEST_SUPPORT EXCLUDE REGEX ".*/support/process\\.cpp$")
add_library(deptrack_test_support STATIC ${DEPTRACK_TEST_SUPPORT})
target_include_directories(deptrack_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(deptrack_test_support PRIVATE ${DEPTRACK_WARNINGS})
target_link_libraries(deptrack_test_support PUBLIC deptrack_lib GTest::gtest deptrack_test_process
                                                   deptrack_test_servers deptrack_powercut_image)

# ctest -j starts the tests of highest COST first. On a clean checkout it
# has no timings of a previous run and would go in number order, leaving
# the longest tests (the crash, power-cut and outage tests: up to two
# minutes each under ASan) for the end with one core idle. These are the
# executables' summed test times in seconds under ASan (a measured run of
# ctest; a run's own timings replace them once there are some).
set(DEPTRACK_TEST_COST_outbox_test 330)
set(DEPTRACK_TEST_COST_replay_test 170)
set(DEPTRACK_TEST_COST_service_test 165)
set(DEPTRACK_TEST_COST_landing_test 110)
set(DEPTRACK_TEST_COST_archive_test 85)
set(DEPTRACK_TEST_COST_calib_test 75)
set(DEPTRACK_TEST_COST_pipeline_test 60)
set(DEPTRACK_TEST_COST_tracker_silhouette_test 50)
set(DEPTRACK_TEST_COST_cli_test 45)
set(DEPTRACK_TEST_COST_landing_image_test 45)
set(DEPTRACK_TEST_COST_live_source_test 45)

# One test executable per component: tests/<component>_test.cpp.
file(GLOB DEPTRACK_TEST_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
foreach(test_file ${DEPTRACK_TEST_FILES})
  get_filename_component(test_name ${test_file} NAME_WE)
  add_executable(${test_name} ${test_file})
  target_compile_options(${test_name} PRIVATE ${DEPTRACK_WARNINGS})
  target_link_libraries(${test_name} PRIVATE deptrack_test_support GTest::gtest_main GTest::gmock)
  target_compile_definitions(${test_name} PRIVATE DEPTRACK_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
                                                  DEPTRACK_BINARY="$<TARGET_FILE:deptrack>"
                                                  DEPTRACK_POWERCUT_SHIM="$<TARGET_FILE:deptrack_powercut>")
  add_dependencies(${test_name} deptrack deptrack_powercut)
  set(cost 0)
  if(DEFINED DEPTRACK_TEST_COST_${test_name})
    set(cost ${DEPTRACK_TEST_COST_${test_name}})
  endif()
  # The outbox's crash tests start deptrack a hundred times (slower under
  # ASan on a loaded machine): a wider bound, still a bound.
  if(test_name STREQUAL "outbox_test")
    # lsan_outbox.supp: libcurl's leak of an SFTP connection it tears down
    # after an abandoned transfer (named there).
    gtest_discover_tests(${test_name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900 COST ${cost}
      ENVIRONMENT "LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan_outbox.supp")
  elseif(test_name STREQUAL "report_test")
    # lsan_report.supp: fontconfig's font cache, which PLplot's cairo devices
    # fill and nothing frees before a `deptrack report` process exits.
    gtest_discover_tests(${test_name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300 COST ${cost}
      ENVIRONMENT "LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan_report.supp")
  elseif(test_name STREQUAL "service_test")
    # A camera killed mid-departure must be killed while the departure is
    # in view, and the departure is seen only as fast as the service
    # tracks it in real time: beside another test's service, cameras and
    # sanitizer on a 2-core machine it could not keep up (frames dropped
    # until the clip was nearly over). These two run alone.
    set(alone "*CameraLostMidDeparture*:*RecoveredFromItsJournal*")
    gtest_discover_tests(${test_name} DISCOVERY_TIMEOUT 60 TEST_FILTER "-${alone}"
      PROPERTIES TIMEOUT 300 COST ${cost})
    gtest_discover_tests(${test_name} DISCOVERY_TIMEOUT 60 TEST_FILTER "${alone}"
      PROPERTIES TIMEOUT 300 COST ${cost} RUN_SERIAL TRUE)
  else()
    gtest_discover_tests(${test_name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300 COST ${cost})
  endif()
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

# Self-tests of the harnesses above, without the library: the servers
# against the curl command line, the power-cut layer against small writers.
foreach(harness_test servers/file_servers_test powercut/powercut_test)
  get_filename_component(test_name ${harness_test} NAME)
  add_executable(${test_name} ${CMAKE_CURRENT_SOURCE_DIR}/${harness_test}.cpp)
  target_compile_options(${test_name} PRIVATE ${DEPTRACK_WARNINGS})
  target_link_libraries(${test_name} PRIVATE deptrack_test_servers deptrack_powercut_image
                                             GTest::gtest_main)
  target_compile_definitions(${test_name} PRIVATE
                             DEPTRACK_POWERCUT_SHIM="$<TARGET_FILE:deptrack_powercut>")
  add_dependencies(${test_name} deptrack_powercut)
  gtest_discover_tests(${test_name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endforeach()
