find_package(benchmark REQUIRED)
# Accuracy benchmarks: programs that print tables (no timing assertions).
file(GLOB DEPTRACK_ACCURACY_BENCH CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_accuracy.cpp)
foreach(src ${DEPTRACK_ACCURACY_BENCH})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_compile_options(${name} PRIVATE ${DEPTRACK_WARNINGS})
  target_link_libraries(${name} PRIVATE deptrack_lib)
endforeach()
# Speed benchmarks: Google Benchmark.
file(GLOB DEPTRACK_SPEED_BENCH CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_speed.cpp)
foreach(src ${DEPTRACK_SPEED_BENCH})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_compile_options(${name} PRIVATE ${DEPTRACK_WARNINGS})
  target_link_libraries(${name} PRIVATE deptrack_lib benchmark::benchmark benchmark::benchmark_main)
endforeach()
# Memory over an accelerated day of departures (a program that prints a
# table); it renders its departure with the tests' clip.
if(TARGET deptrack_test_support)
  add_executable(day_memory ${CMAKE_CURRENT_SOURCE_DIR}/day_memory.cpp)
  target_compile_options(day_memory PRIVATE ${DEPTRACK_WARNINGS})
  target_link_libraries(day_memory PRIVATE deptrack_lib deptrack_test_support)
endif()
# The outbox's throughput, CPU and disk writes against real servers on
# loopback, beside curl's own upload of the same archive (a program that
# prints a table).
if(TARGET deptrack_test_servers)
  add_executable(outbox_throughput ${CMAKE_CURRENT_SOURCE_DIR}/outbox_throughput.cpp)
  target_compile_options(outbox_throughput PRIVATE ${DEPTRACK_WARNINGS})
  target_link_libraries(outbox_throughput PRIVATE deptrack_lib deptrack_test_servers)
endif()
