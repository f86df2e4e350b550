// A file of the gan layer that reaches up into the eval layer (tests/CMakeLists.txt,
// layers.GanCannotIncludeEval): it must not compile with the gan layer's include path.
#include "model/eval/pose_metrics.h"
#include "model/gan/generator.h"

int main() { return 0; }
