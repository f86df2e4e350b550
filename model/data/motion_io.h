// Writing two-person motion as CSV or JSON (for export, inspection and other tools).
//
// CSV: a header line "frame,person,joint,x,y,z", then one line per frame, person and joint;
// person is "leader" or "follower", joint is the skeleton's joint name.
// JSON: {"id", "class_id", "fps", "units", "joints": [names], "parents": [...],
//        "leader": [[x, y, z, ...] per frame], "follower": [...]}  (3J numbers per frame).
#ifndef MIXMATCH_MODEL_DATA_MOTION_IO_H_
#define MIXMATCH_MODEL_DATA_MOTION_IO_H_

#include <string>

#include "model/data/motion.h"
#include "model/util/json.h"

namespace mixmatch {

std::string MotionToCsv(const MotionSequence& seq);
Json MotionToJson(const MotionSequence& seq);

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_MOTION_IO_H_
