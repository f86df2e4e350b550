# Compiles SOURCE (-fsyntax-only) with the include directories DENIED (a |-separated list): it
# must fail on a missing header; then with ALLOWED: it must compile, so the failure above came
# from the wall and not from the file.
function(compile dirs out_rc out_text)
  string(REPLACE "|" ";" dirs "${dirs}")
  set(flags)
  foreach(d ${dirs})
    list(APPEND flags -I${d})
  endforeach()
  execute_process(COMMAND ${CXX} -std=c++17 -fsyntax-only ${flags} ${SOURCE}
    RESULT_VARIABLE rc OUTPUT_VARIABLE text ERROR_VARIABLE text)
  set(${out_rc} ${rc} PARENT_SCOPE)
  set(${out_text} "${text}" PARENT_SCOPE)
endfunction()

compile("${DENIED}" rc text)
if(rc EQUAL 0)
  message(FATAL_ERROR "${SOURCE} compiled with the lower layer's include path: the wall is open")
endif()
if(NOT text MATCHES "No such file or directory|file not found")
  message(FATAL_ERROR "${SOURCE} failed for another reason than a missing header:\n${text}")
endif()
compile("${ALLOWED}" rc text)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "${SOURCE} does not compile with the upper layer's include path:\n${text}")
endif()
message(STATUS "the wall holds: ${SOURCE}")
