# ctest driver: meso/shading_math.h must compile as GLSL 4.50 (a fragment shader that includes it and
# calls every shared function), checked by glslangValidator.
# -DVALIDATOR=<glslangValidator> -DHEADER=<shading_math.h> -DMAIN=<shading_math_main.frag> -DOUT=<.frag>
file(READ "${HEADER}" header)
file(READ "${MAIN}" main)
file(WRITE "${OUT}" "#version 450 core\n${header}\n${main}")
execute_process(COMMAND "${VALIDATOR}" -S frag "${OUT}" RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "meso/shading_math.h does not compile as GLSL 4.50:\n${out}\n${err}")
endif()
message(STATUS "meso/shading_math.h compiles as GLSL 4.50 (${OUT})")
