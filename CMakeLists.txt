cmake_minimum_required(VERSION 3.22)
project(deptrack VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

option(DEPTRACK_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(DEPTRACK_BUILD_TESTS "Build the unit tests" ON)
option(DEPTRACK_BUILD_BENCH "Build the benchmarks" ON)
# libFuzzer targets (fuzz/): needs clang (CC=clang CXX=clang++); tools/fuzz.sh
# configures build-fuzz with it. The library is then built with
# -fsanitize=fuzzer-no-link,address,undefined.
option(DEPTRACK_FUZZ "Build the libFuzzer targets in fuzz/ (clang only)" OFF)

list(APPEND CMAKE_MODULE_PATH /usr/share/cmake/geographiclib)  # Debian ships FindGeographicLib here
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres REQUIRED)
find_package(GeographicLib REQUIRED)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(CLI11 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
find_package(Threads REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
find_package(nlohmann_json 3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBAV REQUIRED IMPORTED_TARGET libavformat libavcodec libavutil libswscale)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)
# USB/CSI cameras (v4l2:///dev/videoN): libv4l2 also converts the formats
# some drivers alone offer (Bayer, vendor-specific) to the ones we ask for.
pkg_check_modules(LIBV4L2 REQUIRED IMPORTED_TARGET libv4l2)
# The outbox: archives (libzip), its state (SQLite), uploads (libcurl).
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)
# The report's plots (src/report/): PLplot's C API with its cairo devices.
pkg_check_modules(PLPLOT REQUIRED IMPORTED_TARGET plplot)
find_package(SQLite3 REQUIRED)
find_package(CURL REQUIRED)
# The departure archive's central catalogue: PostgreSQL (+ PostGIS on the server).
pkg_check_modules(LIBPQ REQUIRED IMPORTED_TARGET libpq)
# The health endpoint: cpp-httplib serves, prometheus-cpp writes the text format.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
find_package(prometheus-cpp CONFIG REQUIRED)
find_path(READERWRITERQUEUE_INCLUDE_DIR readerwriterqueue/readerwritercircularbuffer.h REQUIRED)

# Warnings are errors on our code only; third-party headers come in as SYSTEM.
set(DEPTRACK_WARNINGS -Wall -Wextra -Werror -Wshadow -Wnon-virtual-dtor -Wpedantic)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  # GCC 12 at -O3 warns falsely about std::string's operator+ (GCC PR 105651:
  # "-Wrestrict" on memcpy inside basic_string::_M_replace); fixed in GCC 13.
  list(APPEND DEPTRACK_WARNINGS -Wno-restrict)
endif()
if(DEPTRACK_SANITIZE)
  set(DEPTRACK_SAN_FLAGS -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_compile_options(${DEPTRACK_SAN_FLAGS})
  add_link_options(${DEPTRACK_SAN_FLAGS})
  # Under __SANITIZE_ADDRESS__ Eigen switches to its own aligned allocator,
  # but Debian's Ceres was built with plain malloc: a dynamic Eigen matrix
  # allocated by our copy of an inline function and freed by Ceres's (as in
  # ceres::Covariance::GetCovarianceMatrix) is then a bad free. glibc's
  # malloc is 16-byte aligned, all that Eigen needs here, so keep Eigen's
  # allocator the one Ceres uses.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
endif()

if(DEPTRACK_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "DEPTRACK_FUZZ needs clang: configure with CC=clang CXX=clang++")
  endif()
  # Not -Werror here: clang's warning set differs from g++'s, which is the
  # compiler the warnings are kept clean for.
  set(DEPTRACK_WARNINGS -Wall -Wextra)
  set(DEPTRACK_SAN_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=undefined
                         -fno-omit-frame-pointer)
  add_compile_options(-fsanitize=fuzzer-no-link ${DEPTRACK_SAN_FLAGS})
  add_link_options(${DEPTRACK_SAN_FLAGS})
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)  # see DEPTRACK_SANITIZE above
endif()

# The one library that holds all logic. Sources are globbed so that adding a
# module means adding files, not editing this list.
file(GLOB_RECURSE DEPTRACK_LIB_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/*.cpp)
list(FILTER DEPTRACK_LIB_SOURCES EXCLUDE REGEX ".*/src/app/.*")
add_library(deptrack_lib STATIC ${DEPTRACK_LIB_SOURCES})
# Unity build of the library (DEPTRACK_UNITY): its sources compiled a few
# to a translation unit, so the heavy headers (Eigen, Ceres, OpenCV, fmt,
# toml++, nlohmann) are parsed and their templates instantiated once per
# batch instead of once per file: what the sanitizer build of the tests
# spends most of its time on.
option(DEPTRACK_UNITY "Compile the library as a unity build" OFF)
if(DEPTRACK_UNITY)
  set_target_properties(deptrack_lib PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 8)
  # Its Impl holds types of the file's anonymous namespace, which GCC
  # refuses in a file included into another (-Wsubobject-linkage).
  set_source_files_properties(${CMAKE_SOURCE_DIR}/src/pipeline/pipeline.cpp
                              PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)
endif()
target_include_directories(deptrack_lib PUBLIC ${CMAKE_SOURCE_DIR}/include PRIVATE ${CMAKE_SOURCE_DIR}/src)
target_compile_options(deptrack_lib PRIVATE ${DEPTRACK_WARNINGS})
target_compile_definitions(deptrack_lib PUBLIC DEPTRACK_VERSION="${PROJECT_VERSION}"
                                               DEPTRACK_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
target_link_libraries(deptrack_lib PUBLIC Eigen3::Eigen Ceres::ceres ${GeographicLib_LIBRARIES}
                                          spdlog::spdlog fmt::fmt tomlplusplus::tomlplusplus
                                          ${OpenCV_LIBS} Threads::Threads PkgConfig::LIBAV
                                          OpenSSL::Crypto nlohmann_json::nlohmann_json PkgConfig::SYSTEMD
                                          PkgConfig::LIBV4L2 PkgConfig::LIBZIP SQLite::SQLite3
                                          CURL::libcurl PkgConfig::LIBPQ)
target_include_directories(deptrack_lib SYSTEM PUBLIC ${GeographicLib_INCLUDE_DIRS}
                                                      ${OpenCV_INCLUDE_DIRS}
                                                      ${READERWRITERQUEUE_INCLUDE_DIR})
target_link_libraries(deptrack_lib PRIVATE PkgConfig::HTTPLIB prometheus-cpp::core
                                           PkgConfig::PLPLOT)

# The executable: main only dispatches subcommands (src/app/).
file(GLOB DEPTRACK_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/app/*.cpp)
add_executable(deptrack ${DEPTRACK_APP_SOURCES})
target_compile_options(deptrack PRIVATE ${DEPTRACK_WARNINGS})
target_include_directories(deptrack PRIVATE ${CMAKE_SOURCE_DIR}/src)
target_link_libraries(deptrack PRIVATE deptrack_lib CLI11::CLI11)

if(DEPTRACK_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(DEPTRACK_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(DEPTRACK_FUZZ)
  add_subdirectory(fuzz)
endif()
