# Offline tools: mixmatch-train (data, train, generate, evaluate).
file(GLOB MIXMATCH_TRAIN_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/train/*.cc)
list(FILTER MIXMATCH_TRAIN_SOURCES EXCLUDE REGEX ".*/main\\.cc$")
add_library(mixmatch_tools STATIC ${MIXMATCH_TRAIN_SOURCES})
target_link_libraries(mixmatch_tools PUBLIC mixmatch_model mixmatch_viz)
add_executable(mixmatch-train train/main.cc)
target_link_libraries(mixmatch-train PRIVATE mixmatch_tools)
