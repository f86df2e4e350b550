# Offline tools: mixmatch-train (data, train, generate, evaluate, export, reproduce, pictures).
# The top layer of the model side: it may use every model layer and viz.
mixmatch_add_layer(mixmatch_tools STATIC
  HEADERS tools/train/*.h SOURCES tools/train/*.cc
  DEPS mixmatch_eval mixmatch_serving mixmatch_viz)
add_executable(mixmatch-train train/main.cc)
target_link_libraries(mixmatch-train PRIVATE mixmatch_tools)
