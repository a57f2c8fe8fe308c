# The interface firmware: a portable C99 core, the layout tables generated from autocal_core's
# layout files, and one port per target (host: simulation and unit tests; beaglebone: the board).
cmake_minimum_required(VERSION 3.20)
project(autocal_firmware C)

set(FW_PORT host CACHE STRING "host or beaglebone")
set_property(CACHE FW_PORT PROPERTY STRINGS host beaglebone)
set(FW_PYTHON python3 CACHE FILEPATH "Python that runs the generators (the workspace's .venv)")
set(FW_CAL_DIR ${CMAKE_CURRENT_SOURCE_DIR}/cal CACHE PATH "where calConsts.h/.c (written by calib_solver) are")

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(FW_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wdouble-promotion -Werror)

get_filename_component(FW_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/.. ABSOLUTE)
set(FW_LAYOUTS_DIR ${FW_ROOT}/src/autocal_core/layouts)
file(GLOB FW_BOARDS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/boards/*.yaml)
file(GLOB FW_LAYOUT_FILES CONFIGURE_DEPENDS ${FW_LAYOUTS_DIR}/*.yaml)
set(FW_GENERATED ${CMAKE_CURRENT_BINARY_DIR}/generated/fw_layouts.c)
add_custom_command(
  OUTPUT ${FW_GENERATED}
  COMMAND ${FW_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/tools/gen_layout.py --output ${FW_GENERATED} ${FW_BOARDS}
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tools/gen_layout.py ${FW_BOARDS} ${FW_LAYOUT_FILES}
          ${FW_ROOT}/src/autocal_core/autocal_core/layout.py
  COMMENT "layout tables from the layout files (src/autocal_core/layouts)"
  VERBATIM)

set(FW_CORE_SOURCES
  core/src/scc1300.c core/src/lpf2.c core/src/decimator.c core/src/compensation.c
  core/src/frame.c core/src/unit.c ${FW_GENERATED})

# The core with one calConsts pair (the header's shape is the contract; docs/contracts.md).
function(fw_core_library name cal_dir)
  add_library(${name} STATIC ${FW_CORE_SOURCES} ${cal_dir}/calConsts.c)
  target_include_directories(${name} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/core/include ${cal_dir})
  target_compile_options(${name} PRIVATE ${FW_WARNINGS})
  target_link_libraries(${name} PUBLIC m)
endfunction()

fw_core_library(fw_core ${FW_CAL_DIR})

if(FW_PORT STREQUAL "host")
  add_library(fw_sim STATIC sim/scc1300_sim.c)
  target_include_directories(fw_sim PUBLIC sim)
  target_link_libraries(fw_sim PUBLIC fw_core)
  target_compile_options(fw_sim PRIVATE ${FW_WARNINGS} -Wno-double-promotion)

  add_executable(fw_host ports/host/main.c)
  target_link_libraries(fw_host PRIVATE fw_sim fw_core)
  target_compile_options(fw_host PRIVATE ${FW_WARNINGS})
  target_compile_definitions(fw_host PRIVATE _POSIX_C_SOURCE=200809L _DEFAULT_SOURCE)

  # The same host program with the test vectors' calibration (a pair written by calib_solver).
  set(FW_VECTORS ${CMAKE_CURRENT_SOURCE_DIR}/test/vectors)
  fw_core_library(fw_core_vectors ${FW_VECTORS}/cal)
  add_library(fw_sim_vectors STATIC sim/scc1300_sim.c)
  target_include_directories(fw_sim_vectors PUBLIC sim)
  target_link_libraries(fw_sim_vectors PUBLIC fw_core_vectors)
  add_executable(fw_host_vectors ports/host/main.c)
  target_link_libraries(fw_host_vectors PRIVATE fw_sim_vectors fw_core_vectors)
  target_compile_options(fw_host_vectors PRIVATE ${FW_WARNINGS})
  target_compile_definitions(fw_host_vectors PRIVATE _POSIX_C_SOURCE=200809L _DEFAULT_SOURCE)

  find_path(CMOCKA_INCLUDE_DIR cmocka.h REQUIRED)
  find_library(CMOCKA_LIBRARY cmocka REQUIRED)
  enable_testing()
  foreach(t scc1300 lpf2 decimator compensation frame unit)
    add_executable(test_${t} test/test_${t}.c)
    target_include_directories(test_${t} PRIVATE ${CMOCKA_INCLUDE_DIR})
    target_link_libraries(test_${t} PRIVATE fw_sim fw_core ${CMOCKA_LIBRARY})
    target_compile_options(test_${t} PRIVATE ${FW_WARNINGS} -Wno-double-promotion)
    target_compile_definitions(test_${t} PRIVATE _DEFAULT_SOURCE)
    add_test(NAME firmware_${t} COMMAND test_${t})
  endforeach()
  add_executable(test_vectors test/test_vectors.c)
  target_include_directories(test_vectors PRIVATE ${CMOCKA_INCLUDE_DIR})
  target_link_libraries(test_vectors PRIVATE fw_core_vectors ${CMOCKA_LIBRARY})
  target_compile_options(test_vectors PRIVATE ${FW_WARNINGS} -Wno-double-promotion)
  target_compile_definitions(test_vectors PRIVATE FW_VECTORS_DIR="${FW_VECTORS}" _POSIX_C_SOURCE=200809L)
  add_test(NAME firmware_vectors COMMAND test_vectors)
  # The core under memcheck: no invalid access or uninitialised value on the driver and main loop paths.
  find_program(VALGRIND valgrind)
  if(VALGRIND)
    foreach(t scc1300 unit vectors)
      add_test(NAME firmware_memcheck_${t}
               COMMAND ${VALGRIND} -q --error-exitcode=1 --leak-check=full $<TARGET_FILE:test_${t}>)
    endforeach()
    add_test(NAME firmware_memcheck_host
             COMMAND ${VALGRIND} -q --error-exitcode=1 --leak-check=full $<TARGET_FILE:fw_host>
                     --frames 20 --sim-fail 1 --output /dev/null)
  endif()
elseif(FW_PORT STREQUAL "beaglebone")
  add_executable(fw_beaglebone ports/beaglebone/main.c)
  target_link_libraries(fw_beaglebone PRIVATE fw_core)
  target_compile_options(fw_beaglebone PRIVATE ${FW_WARNINGS})
  target_compile_definitions(fw_beaglebone PRIVATE _POSIX_C_SOURCE=200809L _DEFAULT_SOURCE)
else()
  message(FATAL_ERROR "FW_PORT=${FW_PORT}: allowed host, beaglebone")
endif()
