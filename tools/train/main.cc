// mixmatch-train: the offline tools (tools/train/command.h lists the commands).
#include <iostream>
#include <string>
#include <vector>

#include "tools/train/command.h"

int main(int argc, char** argv) {
  return mixmatch::tools::RunMixmatchTrain({argv + 1, argv + argc}, std::cout, std::cerr);
}
