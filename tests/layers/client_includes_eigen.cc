// The client library's include path (tests/CMakeLists.txt, layers.ClientLibraryHasNoEigen)
// holds the client and the protos but no Eigen: client.h compiles there, Eigen does not.
#include "Eigen/Core"
#include "client/client.h"

int main() { return 0; }
