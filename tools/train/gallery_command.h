// `mixmatch-train gallery ...`: pictures of a model's followers on validation leaders.
//
//   mixmatch-train gallery --checkpoint FILE --sbu DIR --out DIR [--subject K] [--size WxH]
//
// For each class of the model, the first sequence (by id) with subject K (default 1, the
// validation subject of the shipped models): an animated GIF and a PNG strip of the leader
// with its recorded follower (green) beside the follower generated with the class's own
// label (orange). Then three label studies on such leaders: a mix (shaking hands, shaking
// hands + hugging, hugging), a negative (pushing = 1 and -1) and other classes on one leader
// (punching leader: punching, kicking, exchanging). Writes DIR/README.md, a table of them
// with the command that made it. The gallery of the default model is docs/gallery/
// (scripts/make-gallery.sh).
#ifndef MIXMATCH_TOOLS_TRAIN_GALLERY_COMMAND_H_
#define MIXMATCH_TOOLS_TRAIN_GALLERY_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

namespace mixmatch::tools {

// argv excludes "gallery". Returns the exit code (0 ok, 1 failure, 2 usage).
int RunGalleryCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_GALLERY_COMMAND_H_
