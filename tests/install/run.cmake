# ctest driver: install the build to a temporary prefix, build the consumer against it, render the same
# scene with the command and with the consumer, and require the same image.
# -DBUILD=<build dir> -DSOURCE=<this folder> -DMESO=<meso executable> -DWORK=<scratch dir>
# [-DLINK_FLAGS=<flags the consumer links with, e.g. the sanitizers'>]
file(REMOVE_RECURSE "${WORK}")
file(MAKE_DIRECTORY "${WORK}")
function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (${rc}): ${ARGN}\n${out}\n${err}")
  endif()
  message(STATUS "${out}")
endfunction()
run(${CMAKE_COMMAND} --install "${BUILD}" --prefix "${WORK}/prefix")
run(${CMAKE_COMMAND} -S "${SOURCE}" -B "${WORK}/build" -G Ninja -DCMAKE_BUILD_TYPE=Release
    "-DCMAKE_PREFIX_PATH=${WORK}/prefix" "-DCMAKE_EXE_LINKER_FLAGS=${LINK_FLAGS}")
run(${CMAKE_COMMAND} --build "${WORK}/build")
run("${MESO}" render --mesh sphere:segments=16 --texture fur:res=16:depth=8 --width 64 --height 48
    -o "${WORK}/command.exr")
run("${WORK}/build/consumer" "${WORK}/command.exr")
file(REMOVE_RECURSE "${WORK}")
